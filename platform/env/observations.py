"""Observation assembly: first-person frame, depth, the step's audio, game features, objective."""

from __future__ import annotations

import math

import numpy as np

from hpsp.platform.env import spaces
from hpsp.platform.env.objective import Objective
from hpsp.platform.env.rooms import RoomTracker
from hpsp.platform.env.scenario import ObservationSpec
from hpsp.platform.env.snapshot import CROUCHED_BELOW, Snapshots
from hpsp.platform.sim.rendering import FAST, Camera, overview_camera
from hpsp.platform.sim.steering import wrap_angle


class Observer:
    """Makes the observations of one world's slots; cameras are made on first use.

    Args:
        world, sim, combat, acoustics: the running systems of one layout.
        snapshots: the shared per-state read of the bodies.
        spec: the scenario's observation table.
        audio_samples: N of the (2, N) audio buffer.
        rooms: the match's room tracker, which the route hint reads (needed when it is on).
    """

    def __init__(
        self,
        world,
        sim,
        combat,
        acoustics,
        snapshots: Snapshots,
        spec: ObservationSpec,
        audio_samples: int,
        rooms: RoomTracker | None = None,
    ):
        self.world, self.sim, self.combat, self.acoustics = world, sim, combat, acoustics
        self.snapshots = snapshots
        self.spec = spec
        self.audio_samples = audio_samples
        self._camera: Camera | None = None
        self._view: Camera | None = None
        self._view_size = (0, 0)
        self.objective: Objective | None = None
        if spec.objective:
            if rooms is None:
                raise ValueError("[observation] objective = true needs the match's room tracker")
            self.objective = Objective(world.plan, rooms, keep=spec.objective_target == "kept")

    def features(self, i: int) -> np.ndarray:
        """The game features of ``features.FEATURES``, in that order."""
        f = self.snapshots.frame()
        c, w = self.combat.counters[i], self.combat.weapon(i)
        (x, y, z), (vx, vy, vz), (yaw, pitch, crouch) = f.pos[i], f.vel[i], f.pose[i]
        command = self.sim.commands[i]
        return np.array(
            [
                c.kills, c.hits, self.combat.health[i], self.combat.armour[i], w.ammo_left,
                x, y, z, wrap_angle(yaw), pitch, 0.0, vx, vy, vz,
                w.magazine, float(w.reloading), float(bool(command and command.zoom)),
                float(crouch < CROUCHED_BELOW), c.deaths, f.time_left_s,
            ],
            dtype=np.float32,
        )  # fmt: skip

    def observation(self, i: int) -> dict[str, np.ndarray]:
        o = self.spec
        out = {"features": self.features(i)}
        if o.render:
            if self._camera is None:
                self._camera = Camera(self.world, o.width, o.height, FAST)
            out["rgb"] = self._camera.first_person(self.sim.data, i)
            if o.depth:
                depth = self._camera.depth(self.sim.data, i)
                out["depth"] = np.minimum(depth, spaces.MAX_DEPTH_M)
        else:
            out["rgb"] = np.zeros((o.height, o.width, 3), np.uint8)
            if o.depth:
                out["depth"] = np.zeros((o.height, o.width), np.float32)
        if o.audio:
            out["audio"] = self.acoustics.audio(i)
        else:
            out["audio"] = np.zeros((2, self.audio_samples), np.float32)
        if self.objective is None:
            out["objective"] = spaces.NO_ROOM_LEFT.copy()
        else:
            f = self.snapshots.frame()
            out["objective"] = self.objective.vector(f.pos[i], f.pose[i][0], i)
        return dict(sorted(out.items()))

    def render_view(self, i: int, width: int = 320, height: int = 240) -> np.ndarray:
        """A third-person view from behind and above agent ``i``."""
        if self._view is None or self._view_size != (width, height):
            if self._view is not None:
                self._view.close()
            self._view = Camera(self.world, width, height, FAST)
            self._view_size = (width, height)
        x, y, z = self.snapshots.frame().pos[i]
        yaw = math.degrees(float(self.sim.data.qpos[self.world.agents[i].qpos["yaw"]]))
        cam = overview_camera(
            self.world, lookat=(x, y, z + 1.2), distance=4.0, azimuth=yaw + 180.0, elevation=-25.0
        )
        return self._view.view(self.sim.data, cam)

    def close(self) -> None:
        for cam in (self._camera, self._view):
            if cam is not None:
                cam.close()
        self._camera = self._view = None
