"""Who can see whom: field of view and line of sight through the world (glass is see-through)."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from hpsp.platform.world.body import STATIC_GROUPS
from hpsp.platform.world.compile import World

MAX_SIGHT_M = 80.0
AIM_POINTS = ("head", "torso")  # a body is seen when one of these is in view and unobstructed


class Sight:
    """Line-of-sight queries between agents' eyes and other agents' bodies.

    A target is visible when its head or torso centre lies within the observer's camera
    frustum (vertical fovy, horizontal from the image aspect) and the straight line from the
    eye to it crosses no opaque surface or door; glass panes (material alpha < 1) do not block.
    """

    def __init__(self, world: World, aspect: float = 1.0):
        self.world = world
        self.aspect = float(aspect)
        m = world.model
        self._groups = np.zeros(mujoco.mjNGROUP, dtype=np.uint8)
        self._groups[list(STATIC_GROUPS)] = 1
        self._geomid = np.zeros(1, dtype=np.int32)
        transparent = np.zeros(m.ngeom, dtype=bool)
        for g in range(m.ngeom):
            mat = world.geom_material[g]
            transparent[g] = mat >= 0 and world.materials.materials[mat].rgba[3] < 1.0
        self._transparent = transparent
        self._targets = [
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{a.name}/{z}") for z in AIM_POINTS]
            for a in world.agents
        ]

    def clear_line(self, data: mujoco.MjData, p0: np.ndarray, p1: np.ndarray) -> bool:
        """Whether nothing opaque lies on the segment p0-p1."""
        vec = np.asarray(p1, float) - np.asarray(p0, float)
        length = float(np.linalg.norm(vec))
        if length < 1e-9:
            return True
        direction = vec / length
        start = np.asarray(p0, float).copy()
        travelled = 0.0
        for _ in range(8):  # at most a few panes between two people
            dist = mujoco.mj_ray(
                self.world.model, data, start, direction, self._groups, 1, -1, self._geomid
            )
            if dist < 0 or travelled + dist >= length:
                return True
            if not self._transparent[self._geomid[0]]:
                return False
            step = dist + 0.03  # past the pane (2 cm thick)
            start = start + direction * step
            travelled += step
        return False

    def in_view(self, data: mujoco.MjData, observer: int, points: np.ndarray) -> np.ndarray:
        """Which of ``points`` (n, 3) lie inside the observer's camera frustum (walls aside)."""
        a = self.world.agents[observer]
        rot = data.cam_xmat[a.camera_id].reshape(3, 3)
        local = (np.atleast_2d(points) - data.cam_xpos[a.camera_id]) @ rot
        depth = -local[:, 2]  # cameras look along -z
        tan_v = math.tan(math.radians(self.world.model.cam_fovy[a.camera_id]) / 2)
        tan_h = tan_v * self.aspect
        return (
            (depth > 0.05)
            & (depth <= MAX_SIGHT_M)
            & (np.abs(local[:, 0]) <= depth * tan_h)
            & (np.abs(local[:, 1]) <= depth * tan_v)
        )

    def visible(
        self, data: mujoco.MjData, observer: int, targets: list[int]
    ) -> dict[int, np.ndarray]:
        """The first visible aim point (head, then torso) of each target that can be seen."""
        if not targets:
            return {}
        geoms = np.array([self._targets[t] for t in targets])  # (n, 2)
        points = data.geom_xpos[geoms.ravel()]
        inside = self.in_view(data, observer, points).reshape(geoms.shape)
        eye = data.cam_xpos[self.world.agents[observer].camera_id]
        out = {}
        for k, t in enumerate(targets):
            for z in range(geoms.shape[1]):
                p = points[k * geoms.shape[1] + z]
                if inside[k, z] and self.clear_line(data, eye, p):
                    out[t] = p.copy()
                    break
        return out

    def matrix(self, data: mujoco.MjData, alive: np.ndarray) -> np.ndarray:
        """Who sees whom among living agents: (n, n) index of the aim point seen, or -1.

        One vectorised frustum test for every pair, then rays only for pairs in view.
        """
        m, agents = self.world.model, self.world.agents
        n = len(agents)
        out = np.full((n, n), -1, dtype=np.int64)
        living = np.flatnonzero(alive)
        if len(living) < 2:
            return out
        cams = np.array([agents[i].camera_id for i in living])
        rot = data.cam_xmat[cams].reshape(-1, 3, 3)
        eyes = data.cam_xpos[cams]
        geoms = np.array([self._targets[t] for t in living])  # (k, zones)
        points = data.geom_xpos[geoms]  # (k, zones, 3)
        # local[o, t, z] = R_o^T (p_tz - eye_o)
        local = np.einsum("oji,otzj->otzi", rot, points[None] - eyes[:, None, None, :])
        depth = -local[..., 2]
        tan_v = np.tan(np.radians(m.cam_fovy[cams]) / 2)[:, None, None]
        inside = (
            (depth > 0.05)
            & (depth <= MAX_SIGHT_M)
            & (np.abs(local[..., 0]) <= depth * tan_v * self.aspect)
            & (np.abs(local[..., 1]) <= depth * tan_v)
        )
        inside[np.arange(len(living)), np.arange(len(living))] = False  # nobody sees themself
        for a, b in zip(*np.nonzero(inside.any(axis=2)), strict=True):
            for z in np.flatnonzero(inside[a, b]).tolist():
                if self.clear_line(data, eyes[a], points[b, z]):
                    out[living[a], living[b]] = z
                    break
        return out

    def aim_point(self, data: mujoco.MjData, target: int, zone_index: int) -> np.ndarray:
        """World position of a target's aim point (0 head, 1 torso)."""
        return data.geom_xpos[self._targets[target][zone_index]].copy()

    def sees(self, data: mujoco.MjData, observer: int, target: int) -> np.ndarray | None:
        """The first visible aim point (head, then torso) of ``target``, or None."""
        return self.visible(data, observer, [target]).get(target)
