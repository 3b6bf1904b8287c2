"""Footstep, jump, landing and door sound events from bodies' motion and door hinges."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from hpsp.platform.sim.events import Event
from hpsp.platform.world.compile import World

STRIDE_BASE_M = 0.45  # stride length = base + per-speed × speed: 0.8 m walking, 1.45 m running
STRIDE_PER_MPS = 0.25
MIN_STEP_SPEED_MPS = 0.3  # slower than this the feet shuffle silently
JUMP_SPEED_MPS = 1.0  # leaving the ground faster than this upwards is a jump
LAND_SPEED_MPS = 1.0  # touching down faster than this downwards is a landing
DOOR_SPEED_RADPS = 0.6  # a door that starts swinging faster than this creaks
DOOR_QUIET_S = 0.5  # a door makes one sound per swing: it must rest this long in between


def stride_m(speed_mps: float) -> float:
    """Length of one footstep at a speed: footsteps come at speed / stride per second."""
    return STRIDE_BASE_M + STRIDE_PER_MPS * speed_mps


class Footsteps:
    """A System that emits ``footstep``, ``jump``, ``land`` and ``door`` events each tick.

    Footsteps fall every stride walked on the ground (so their rate follows the speed) at the
    feet, with the speed as ``amount`` and the material under the feet; ``land`` carries the
    downward speed at touch-down. Doors make a ``door`` event when they start to swing.
    Register it after ``Locomotion`` (the ``Simulation`` puts that first) and before
    ``Acoustics``. Events are stamped with the tick that has just run and its last substep.
    """

    def __init__(self, world: World):
        self.world = world
        self.n = len(world.agents)
        model = world.model
        self._door_names = sorted(world.door_qpos)
        dofs, self._door_geom, self._door_material = [], [], []
        for name in self._door_names:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{name}/hinge")
            gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
            dofs.append(int(model.jnt_dofadr[jid]))
            self._door_geom.append(gid)
            self._door_material.append(world.materials.materials[world.geom_material[gid]].name)
        self._door_dof = np.array(dofs, dtype=np.int64)
        self._vel_adr = np.array([[a.dof[k] for k in "xyz"] for a in world.agents], dtype=int)
        self._pos_adr = np.array([[a.qpos[k] for k in "xyz"] for a in world.agents], dtype=int)
        names = [m.name for m in world.materials.materials]
        self._geom_material_name = [names[k] if k >= 0 else "" for k in world.geom_material]
        self._reset()

    def _reset(self) -> None:
        self._walked_m = np.zeros(self.n)
        self._was_grounded = np.ones(self.n, dtype=bool)
        self._fall_speed = np.zeros(self.n)
        self._door_moving = np.zeros(len(self._door_names), dtype=bool)
        self._door_rest_s = np.full(len(self._door_names), DOOR_QUIET_S)

    def init_episode(self, sim) -> None:
        self._reset()

    def after_tick(self, sim) -> None:
        data, world = sim.data, self.world
        tick = sim.tick - 1
        last = world.substeps - 1
        vel = data.qvel[self._vel_adr].tolist()  # (n, 3) for every body at once
        pos = data.qpos[self._pos_adr].tolist()
        loco = sim.locomotion
        grounded, ground_geom = loco.grounded.tolist(), loco.ground_geom.tolist()
        for i in range(self.n):
            if not sim.alive[i]:
                continue
            vx, vy, vz = vel[i]
            feet = tuple(pos[i])
            gid = ground_geom[i]
            material = self._geom_material_name[gid] if gid >= 0 else ""
            if grounded[i] and not self._was_grounded[i]:
                if self._fall_speed[i] >= LAND_SPEED_MPS:
                    sim.events.add(
                        Event(
                            tick,
                            "land",
                            feet,
                            source=i,
                            material=material,
                            amount=self._fall_speed[i],
                            substep=last,
                        )
                    )
                self._walked_m[i] = 0.0
            elif not grounded[i] and self._was_grounded[i] and vz > JUMP_SPEED_MPS:
                sim.events.add(
                    Event(tick, "jump", feet, source=i, material=material, amount=vz, substep=last)
                )
            if grounded[i]:
                self._fall_speed[i] = 0.0
                speed = math.hypot(vx, vy)
                if speed >= MIN_STEP_SPEED_MPS:
                    self._walked_m[i] += speed * world.tick_s
                    if self._walked_m[i] >= stride_m(speed):
                        self._walked_m[i] -= stride_m(speed)
                        sim.events.add(
                            Event(
                                tick,
                                "footstep",
                                feet,
                                source=i,
                                material=material,
                                amount=speed,
                                substep=last,
                            )
                        )
            else:
                self._fall_speed[i] = max(self._fall_speed[i], -vz)
            self._was_grounded[i] = grounded[i]
        if not self._door_names:
            return
        omega = np.abs(data.qvel[self._door_dof])
        moving = omega > DOOR_SPEED_RADPS
        starts = moving & ~self._door_moving & (self._door_rest_s >= DOOR_QUIET_S)
        for j in np.flatnonzero(starts):
            pos = tuple(float(v) for v in data.geom_xpos[self._door_geom[j]])
            sim.events.add(
                Event(
                    tick,
                    "door",
                    pos,
                    material=self._door_material[j],
                    amount=float(omega[j]),
                    substep=last,
                )
            )
        self._door_rest_s = np.where(moving, 0.0, self._door_rest_s + world.tick_s)
        self._door_moving = moving
