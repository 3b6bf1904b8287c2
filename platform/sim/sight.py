"""Who can see whom: field of view and line of sight through the world (glass is see-through)."""

from __future__ import annotations

import mujoco
import numpy as np
from numba import njit

from hpsp.platform.sim.occlusion import Occluders, segment_clear
from hpsp.platform.world.compile import World

MAX_SIGHT_M = 80.0
MIN_DEPTH_M = 0.05  # nearer than this in front of the eye is not seen
AIM_POINTS = ("head", "torso")  # a body is seen when one of these is in view and unobstructed


class Sight:
    """Line-of-sight queries between agents' eyes and other agents' bodies.

    A target is visible when its head or torso centre lies within the observer's camera
    frustum (vertical fovy, horizontal from the image aspect) and the straight line from the
    eye to it crosses no opaque surface or door; glass panes (material alpha < 1) do not block.
    Lines are traced through the world's boxes (``Occluders``); the whole who-sees-whom matrix
    is one compiled call.
    """

    def __init__(self, world: World, aspect: float = 1.0, occluders: Occluders | None = None):
        self.world = world
        self.aspect = float(aspect)
        self.occluders = occluders or Occluders(world)
        m = world.model
        self._targets = np.array(
            [
                [
                    mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{a.name}/{z}")
                    for z in AIM_POINTS
                ]
                for a in world.agents
            ],
            dtype=np.int64,
        ).reshape(len(world.agents), len(AIM_POINTS))
        self._cams = np.array([a.camera_id for a in world.agents], dtype=np.int64)
        self._tan_v = np.tan(np.radians(m.cam_fovy[self._cams]) / 2)

    def visible(
        self, data: mujoco.MjData, observer: int, targets: list[int]
    ) -> dict[int, np.ndarray]:
        """The first visible aim point (head, then torso) of each target that can be seen."""
        if not targets:
            return {}
        among = np.zeros(len(self.world.agents), dtype=bool)
        among[[observer, *targets]] = True
        seen = self.matrix(data, among)[observer]
        return {t: self.aim_point(data, t, int(seen[t])) for t in targets if seen[t] >= 0}

    def matrix(self, data: mujoco.MjData, alive: np.ndarray) -> np.ndarray:
        """Who sees whom among living agents: (n, n) index of the aim point seen, or -1."""
        occ = self.occluders
        centre, rot = occ._moving(data)
        return _matrix(
            data.cam_xpos[self._cams],
            data.cam_xmat[self._cams],
            self._tan_v,
            self.aspect,
            data.geom_xpos[self._targets],
            np.asarray(alive, dtype=np.bool_),
            occ.static_lo,
            occ.static_hi,
            centre,
            rot,
            occ.moving_half,
            occ.transparent,
        )

    def aim_point(self, data: mujoco.MjData, target: int, zone_index: int) -> np.ndarray:
        """World position of a target's aim point (0 head, 1 torso)."""
        return data.geom_xpos[self._targets[target][zone_index]].copy()

    def sees(self, data: mujoco.MjData, observer: int, target: int) -> np.ndarray | None:
        """The first visible aim point (head, then torso) of ``target``, or None."""
        return self.visible(data, observer, [target]).get(target)


@njit(cache=True)
def _matrix(eyes, cam_rot, tan_v, aspect, points, alive, lo, hi, centre, rot, half, transparent):
    """(n, n) zone seen or -1: the frustum test, then a line of sight for each zone in view."""
    n, zones = points.shape[0], points.shape[1]
    out = np.full((n, n), -1, dtype=np.int64)
    n_b = lo.shape[0] + centre.shape[0]
    t_in, t_out = np.empty(n_b), np.empty(n_b)
    local = np.empty(3)
    for a in range(n):
        if not alive[a]:
            continue
        r = cam_rot[a]
        for b in range(n):
            if b == a or not alive[b]:
                continue
            for z in range(zones):
                p = points[b, z]
                for k in range(3):  # local = R^T (p - eye): cameras look along -z
                    local[k] = (
                        r[k] * (p[0] - eyes[a, 0])
                        + r[3 + k] * (p[1] - eyes[a, 1])
                        + r[6 + k] * (p[2] - eyes[a, 2])
                    )
                depth = -local[2]
                if not (
                    MIN_DEPTH_M < depth <= MAX_SIGHT_M
                    and abs(local[0]) <= depth * tan_v[a] * aspect
                    and abs(local[1]) <= depth * tan_v[a]
                ):
                    continue
                if segment_clear(eyes[a], p, lo, hi, centre, rot, half, transparent, t_in, t_out):
                    out[a, b] = z
                    break
    return out
