"""What lies between two points: the world's boxes crossed by segments, for sound and sight.

Every static surface and door leaf is a box (plan surfaces are axis-aligned; doors swing), so
segments are traced against them with the slab method in compiled kernels: all the boxes a
segment crosses (``mj_ray`` stops at the first), for every segment of a batch in one call.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numba import njit

from hpsp.platform.world.body import STATIC_GROUPS
from hpsp.platform.world.compile import World

MERGE_GAP_M = 0.05  # boxes closer than this along a path are one obstruction
MIN_OVERLAP_M = 1e-3  # a segment must run this far inside a box to cross it (not graze it)


class Occluders:
    """The collision boxes (static surfaces and door leaves) that segments are traced through.

    Static boxes are tested as fixed axis-aligned boxes; door leaves in their current pose, as
    they swing. A box row indexes ``loss_db``, ``inv_cutoff2``, ``names`` and ``transparent``
    (glass: material alpha below 1).
    """

    def __init__(self, world: World):
        model = world.model
        ids = np.flatnonzero(
            np.isin(model.geom_group, STATIC_GROUPS)
            & (model.geom_type == mujoco.mjtGeom.mjGEOM_BOX)
            & (world.geom_material >= 0)
        )
        # Static: on the world body, and not rotated (plan surfaces are axis-aligned boxes).
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        rot = data.geom_xmat[ids].reshape(-1, 3, 3)
        aligned = np.all(np.abs(np.abs(rot) - np.eye(3)[None]) < 1e-9, axis=(1, 2))
        static = (model.geom_bodyid[ids] == 0) & aligned
        self.static_ids = ids[static]
        self.moving_ids = ids[~static]
        self.geom_ids = np.concatenate([self.static_ids, self.moving_ids])
        half = np.abs(np.einsum("gij,gj->gi", rot[static], model.geom_size[self.static_ids]))
        centre = data.geom_xpos[self.static_ids]
        self.static_lo = np.ascontiguousarray(centre - half)
        self.static_hi = np.ascontiguousarray(centre + half)
        self.moving_half = np.ascontiguousarray(model.geom_size[self.moving_ids])
        mats = world.materials.materials
        material_index = world.geom_material[self.geom_ids]
        self.loss_db = np.array([mats[i].transmission_loss_db for i in material_index])
        self.inv_cutoff2 = np.array(
            [1.0 / mats[i].transmission_cutoff_hz ** 2 for i in material_index]
        )
        self.transparent = np.array([mats[i].rgba[3] < 1.0 for i in material_index], dtype=bool)
        self.names = [mats[i].name for i in material_index]

    def _moving(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        return data.geom_xpos[self.moving_ids], data.geom_xmat[self.moving_ids]

    def _boxes(self, data, starts, ends) -> tuple:
        """The kernels' leading arguments: segments, static boxes, door leaves as they stand."""
        centre, rot = self._moving(data)
        return (
            np.ascontiguousarray(starts, dtype=float),
            np.ascontiguousarray(ends, dtype=float),
            self.static_lo,
            self.static_hi,
            centre,
            rot,
            self.moving_half,
        )

    def crossings(
        self, data: mujoco.MjData, starts: np.ndarray, ends: np.ndarray
    ) -> tuple[list[list[int]], np.ndarray, np.ndarray]:
        """The boxes each segment start->end (P, 3) crosses, in order from its start.

        Boxes that touch or overlap along a path (a wall meeting a slab) count as one
        obstruction, represented by the one with the highest transmission loss. Returns the
        rows per segment and, per segment, the summed ``loss_db`` and ``inv_cutoff2`` of them.
        """
        offsets, rows, loss, inv2 = _crossings(
            *self._boxes(data, starts, ends), self.loss_db, self.inv_cutoff2
        )
        rows_list, offs = rows.tolist(), offsets.tolist()
        return [rows_list[offs[p] : offs[p + 1]] for p in range(len(offs) - 1)], loss, inv2

    def clear(self, data: mujoco.MjData, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Whether each segment (P, 3) -> (P, 3) crosses no opaque box (glass lets sight by)."""
        return _clear(*self._boxes(data, starts, ends), self.transparent)


@njit(cache=True)
def _span(o, d, lo, hi):
    """(t_in, t_out) of the line o + t d through the box [lo, hi]; t_in > t_out: it misses."""
    t0, t1 = -math.inf, math.inf
    for a in range(3):
        if abs(d[a]) < 1e-12:
            if o[a] < lo[a] or o[a] > hi[a]:
                return math.inf, -math.inf
            continue
        ta = (lo[a] - o[a]) / d[a]
        tb = (hi[a] - o[a]) / d[a]
        if ta > tb:
            ta, tb = tb, ta
        t0 = max(t0, ta)
        t1 = min(t1, tb)
    return t0, t1


@njit(cache=True)
def _box_spans(s, e, lo, hi, centre, rot, half, t_in, t_out):
    """Fills t_in/t_out (boxes,) for segment s->e, t in [0, 1] along it; static then moving."""
    d = e - s
    n_s = lo.shape[0]
    for b in range(n_s):
        t_in[b], t_out[b] = _span(s, d, lo[b], hi[b])
    o_l, d_l = np.empty(3), np.empty(3)
    for m in range(centre.shape[0]):
        r = rot[m]  # row-major 3x3: local = R^T (p - c)
        for a in range(3):
            o_l[a] = (
                r[a] * (s[0] - centre[m, 0])
                + r[3 + a] * (s[1] - centre[m, 1])
                + r[6 + a] * (s[2] - centre[m, 2])
            )
            d_l[a] = r[a] * d[0] + r[3 + a] * d[1] + r[6 + a] * d[2]
        t_in[n_s + m], t_out[n_s + m] = _span(o_l, d_l, -half[m], half[m])
    for b in range(t_in.shape[0]):
        t_in[b] = max(t_in[b], 0.0)
        t_out[b] = min(t_out[b], 1.0)


@njit(cache=True)
def _crossings(starts, ends, lo, hi, centre, rot, half, loss_db, inv_cutoff2):
    n_p, n_b = starts.shape[0], lo.shape[0] + centre.shape[0]
    offsets = np.zeros(n_p + 1, dtype=np.int64)
    rows = np.empty(max(16, 4 * n_p), dtype=np.int64)
    loss = np.zeros(n_p)
    inv2 = np.zeros(n_p)
    t_in, t_out = np.empty(n_b), np.empty(n_b)
    hits = np.empty(n_b, dtype=np.int64)
    n = 0
    for p in range(n_p):
        _box_spans(starts[p], ends[p], lo, hi, centre, rot, half, t_in, t_out)
        dx, dy, dz = ends[p, 0] - starts[p, 0], ends[p, 1] - starts[p, 1], ends[p, 2] - starts[p, 2]
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        k = 0
        for b in range(n_b):
            if (t_out[b] - t_in[b]) * length > MIN_OVERLAP_M:
                # Insertion by (t_in, row): paths cross a handful of boxes.
                j = k
                while j > 0 and t_in[hits[j - 1]] > t_in[b]:
                    hits[j] = hits[j - 1]
                    j -= 1
                hits[j] = b
                k += 1
        gap = MERGE_GAP_M / max(length, 1e-9)
        first = n
        end = -1.0
        for j in range(k):
            b = hits[j]
            if n > first and t_in[b] <= end + gap:
                if loss_db[b] > loss_db[rows[n - 1]]:
                    rows[n - 1] = b
                end = max(end, t_out[b])
            else:
                if n == rows.shape[0]:
                    grown = np.empty(2 * n, dtype=np.int64)
                    grown[:n] = rows[:n]
                    rows = grown
                rows[n] = b
                n += 1
                end = t_out[b]
        for j in range(first, n):
            loss[p] += loss_db[rows[j]]
            inv2[p] += inv_cutoff2[rows[j]]
        offsets[p + 1] = n
    return offsets, rows[:n], loss, inv2


@njit(cache=True)
def segment_clear(s, e, lo, hi, centre, rot, half, transparent, t_in, t_out):
    """Whether segment s->e crosses no opaque box (t_in, t_out: scratch of one per box)."""
    _box_spans(s, e, lo, hi, centre, rot, half, t_in, t_out)
    dx, dy, dz = e[0] - s[0], e[1] - s[1], e[2] - s[2]
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    for b in range(t_in.shape[0]):
        if not transparent[b] and (t_out[b] - t_in[b]) * length > MIN_OVERLAP_M:
            return False
    return True


@njit(cache=True)
def _clear(starts, ends, lo, hi, centre, rot, half, transparent):
    n_b = lo.shape[0] + centre.shape[0]
    out = np.ones(starts.shape[0], dtype=np.bool_)
    t_in, t_out = np.empty(n_b), np.empty(n_b)
    for p in range(starts.shape[0]):
        out[p] = segment_clear(
            starts[p], ends[p], lo, hi, centre, rot, half, transparent, t_in, t_out
        )
    return out


@njit(cache=True)
def containing_box(points, lo, hi):
    """Index of the first box [lo, hi] (rows) holding each point (n, 3), or -1."""
    out = np.full(points.shape[0], -1, dtype=np.int64)
    for p in range(points.shape[0]):
        for r in range(lo.shape[0]):
            if (
                lo[r, 0] <= points[p, 0] <= hi[r, 0]
                and lo[r, 1] <= points[p, 1] <= hi[r, 1]
                and lo[r, 2] <= points[p, 2] <= hi[r, 2]
            ):
                out[p] = r
                break
    return out
