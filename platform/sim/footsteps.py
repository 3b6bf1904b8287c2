"""Footstep, jump, landing and door sound events from bodies' motion and door hinges."""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numba import njit

from hpsp.platform.sim.events import Event
from hpsp.platform.world.compile import World

STRIDE_BASE_M = 0.45  # stride length = base + per-speed × speed: 0.8 m walking, 1.45 m running
STRIDE_PER_MPS = 0.25
MIN_STEP_SPEED_MPS = 0.3  # slower than this the feet shuffle silently
JUMP_SPEED_MPS = 1.0  # leaving the ground faster than this upwards is a jump
LAND_SPEED_MPS = 1.0  # touching down faster than this downwards is a landing
DOOR_SPEED_RADPS = 0.6  # a door that starts swinging faster than this creaks
DOOR_QUIET_S = 0.5  # a door makes one sound per swing: it must rest this long in between


@njit(cache=True)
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
        n = len(world.agents)
        self._vel_adr = np.array([[a.dof[k] for k in "xyz"] for a in world.agents], int).reshape(
            n, 3
        )
        self._pos_adr = np.array([[a.qpos[k] for k in "xyz"] for a in world.agents], int).reshape(
            n, 3
        )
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
        loco = sim.locomotion
        found = _detect(
            data.qvel,
            self._vel_adr,
            sim.alive,
            loco.grounded,
            self._walked_m,
            self._was_grounded,
            self._fall_speed,
            self._door_dof,
            self._door_moving,
            self._door_rest_s,
            world.tick_s,
        )
        if not len(found):
            return
        for kind, i, amount in found.tolist():
            i = int(i)
            if kind == DOOR:
                pos = tuple(data.geom_xpos[self._door_geom[i]].tolist())
                event = Event(
                    tick,
                    "door",
                    pos,
                    material=self._door_material[i],
                    amount=amount,
                    substep=last,
                )
            else:
                gid = int(loco.ground_geom[i])
                event = Event(
                    tick,
                    KINDS[int(kind)],
                    tuple(data.qpos[self._pos_adr[i]].tolist()),
                    source=i,
                    material=self._geom_material_name[gid] if gid >= 0 else "",
                    amount=amount,
                    substep=last,
                )
            sim.events.add(event)


LAND, JUMP, FOOTSTEP, DOOR = range(4)
KINDS = ("land", "jump", "footstep", "door")


@njit(cache=True)
def _detect(
    qvel, vel_adr, alive, grounded, walked, was_grounded, fall_speed, door_dof, door_moving,
    door_rest, tick_s,
):  # fmt: skip
    """This tick's (kind, body or door, amount) rows, in body order then door order."""
    out = np.empty((2 * vel_adr.shape[0] + door_dof.shape[0], 3))
    n = 0
    for i in range(vel_adr.shape[0]):
        if not alive[i]:
            continue
        vx, vy, vz = qvel[vel_adr[i, 0]], qvel[vel_adr[i, 1]], qvel[vel_adr[i, 2]]
        if grounded[i] and not was_grounded[i]:
            if fall_speed[i] >= LAND_SPEED_MPS:
                out[n, 0], out[n, 1], out[n, 2] = LAND, i, fall_speed[i]
                n += 1
            walked[i] = 0.0
        elif not grounded[i] and was_grounded[i] and vz > JUMP_SPEED_MPS:
            out[n, 0], out[n, 1], out[n, 2] = JUMP, i, vz
            n += 1
        if grounded[i]:
            fall_speed[i] = 0.0
            speed = math.hypot(vx, vy)
            if speed >= MIN_STEP_SPEED_MPS:
                walked[i] += speed * tick_s
                stride = stride_m(speed)
                if walked[i] >= stride:
                    walked[i] -= stride
                    out[n, 0], out[n, 1], out[n, 2] = FOOTSTEP, i, speed
                    n += 1
        else:
            fall_speed[i] = max(fall_speed[i], -vz)
        was_grounded[i] = grounded[i]
    for j in range(door_dof.shape[0]):
        omega = abs(qvel[door_dof[j]])
        moving = omega > DOOR_SPEED_RADPS
        if moving and not door_moving[j] and door_rest[j] >= DOOR_QUIET_S:
            out[n, 0], out[n, 1], out[n, 2] = DOOR, j, omega
            n += 1
        door_rest[j] = 0.0 if moving else door_rest[j] + tick_s
        door_moving[j] = moving
    return out[:n]
