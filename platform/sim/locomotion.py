"""Locomotion: turns body commands into actuator controls, with legs as a ray-probed spring."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from hpsp.platform.sim.commands import AgentCommand
from hpsp.platform.world import body as B
from hpsp.platform.world.compile import World

GRAVITY = 9.81
PROBE_OFFSETS = ((0.0, 0.0), (0.2, 0.0), (-0.2, 0.0), (0.0, 0.2), (0.0, -0.2))
PROBE_REACH_M = 0.6  # below the feet: further than this the body is airborne
PROBE_TOP_M = B.MAX_STEP_M + 0.05  # the probes fan out from this high above the feet
FLAT_REUSE_M = 0.15  # on flat ground a probe serves until the body has moved this far
UPPER_MASS_KG = B.MASS_UPPER_KG + B.MASS_HEAD_KG


def _clamp(value: float, limit: float) -> float:
    return -limit if value < -limit else limit if value > limit else value


def _unit(value: float) -> float:
    """A command in [-1, 1] (plain floats: numpy's clip costs microseconds per call)."""
    return _clamp(float(value), 1.0)


@dataclass
class BodyState:
    grounded: bool = True
    ground_z: float = 0.0
    ground_geom: int = -1  # geom under the feet (its material: world.geom_material)
    probed_xy: tuple[float, float] | None = None  # where the ground was last probed
    flat: bool = False  # every probe ray met the same height there
    pitch_target: float = 0.0
    turn_goal: float | None = None


class Locomotion:
    """Per tick: probes the ground under each body and sets its actuators from its command.

    The legs are modelled as a spring strut: a position actuator on the vertical slide holds the
    feet on the highest ground found by a fan of five downward rays (the step-up assist of DESIGN.md
    section 3), pushing only, so bodies fall off ledges and land softly. The colliders start
    22 cm above the feet, so steps and thresholds pass under them while walls still stop them.
    """

    def __init__(self, world: World):
        self.world = world
        self.states = [BodyState() for _ in world.agents]
        self._groups = np.zeros(mujoco.mjNGROUP, dtype=np.uint8)
        self._groups[B.GROUP_WALKABLE] = 1
        # Five rays in one call, fanning down from above the feet so that they meet the floor
        # at the probe offsets (nearer in on higher ground: 12 cm out on a 17 cm step).
        fan = np.array([(dx, dy, -PROBE_TOP_M) for dx, dy in PROBE_OFFSETS])
        self._fan_dz = fan[:, 2] / np.linalg.norm(fan, axis=1)  # height lost per metre of ray
        self._fan_dz_list = self._fan_dz.tolist()
        self._fan = (fan / np.linalg.norm(fan, axis=1)[:, None]).ravel()
        self._geomid = np.zeros(len(PROBE_OFFSETS), dtype=np.int32)
        self._dist = np.zeros(len(PROBE_OFFSETS))
        self.last_flat = False
        self._origin = np.zeros(3)
        self._cutoff = (PROBE_TOP_M + PROBE_REACH_M) / float(np.min(-self._fan_dz))

    def init_episode(self, sim) -> None:
        for a, st in zip(self.world.agents, self.states, strict=True):
            st.grounded, st.ground_z, st.probed_xy, st.flat = True, a.spawn.pos[2], None, False
            st.pitch_target, st.turn_goal = 0.0, None

    def ground_height(
        self, data: mujoco.MjData, x: float, y: float, z: float
    ) -> tuple[float | None, int]:
        """Height and geom of the highest ground within reach under feet at (x, y, z)."""
        o = self._origin
        o[0], o[1], o[2] = x, y, z + PROBE_TOP_M
        mujoco.mj_multiRay(
            self.world.model,
            data,
            o,
            self._fan,
            self._groups,
            1,
            -1,
            self._geomid,
            self._dist,
            None,
            len(PROBE_OFFSETS),
            self._cutoff,
        )
        best, best_k, lowest = -math.inf, -1, math.inf
        top = o[2]
        for k, (dist, dz) in enumerate(zip(self._dist.tolist(), self._fan_dz_list, strict=True)):
            h = top + dist * dz if dist >= 0 else -math.inf
            lowest = min(lowest, h)
            if h > best:
                best, best_k = h, k
        self.last_flat = best - lowest < 1e-3
        if best_k < 0 or best < z - PROBE_REACH_M:
            return None, -1
        return best, int(self._geomid[best_k])

    def before_tick(self, sim) -> None:
        data, tick = sim.data, self.world.tick_s
        for a, st, cmd, alive in zip(
            self.world.agents, self.states, sim.commands, sim.alive, strict=True
        ):
            cmd = cmd if (cmd is not None and alive) else AgentCommand()
            q, v, u = a.qpos, a.dof, a.actuator
            x, y, z = data.qpos[q["x"]], data.qpos[q["y"]], data.qpos[q["z"]]
            yaw = data.qpos[q["yaw"]]
            reuse = False
            if st.grounded and st.probed_xy is not None and abs(data.qvel[v["z"]]) < 0.05:
                moved = math.hypot(x - st.probed_xy[0], y - st.probed_xy[1])
                # Standing still, or walking on ground that was flat all round the last probe.
                reuse = moved == 0.0 or (st.flat and moved < FLAT_REUSE_M)
            if reuse:
                ground = st.ground_z
            else:
                ground, st.ground_geom = self.ground_height(data, x, y, z)
                st.probed_xy, st.flat = (x, y), self.last_flat
            st.grounded = ground is not None and z - ground < 0.08
            st.ground_z = ground if ground is not None else -math.inf
            # Legs: hold the feet on the ground (plus the spring's static sag), or let go.
            data.ctrl[u["lift"]] = (
                ground + B.MASS_KG * GRAVITY / B.LIFT_KP if ground is not None else z - 10.0
            )
            crouched = bool(cmd.crouch)
            data.ctrl[u["crouch"]] = (
                -B.CROUCH_DROP_M if crouched else 0.0
            ) + UPPER_MASS_KG * GRAVITY / 6000.0
            data.ctrl[u["jump"]] = 1.0 if (cmd.jump and st.grounded and not crouched) else 0.0
            # Horizontal drive in the body frame, rotated to the world.
            if st.grounded:
                speed = (
                    B.CROUCH_SPEED_MPS
                    if crouched
                    else B.RUN_SPEED_MPS
                    if cmd.run
                    else B.WALK_SPEED_MPS
                )
                f = _unit(cmd.forward)
                s = _unit(cmd.strafe)
                f *= B.BACKWARD_FACTOR if f < 0 else 1.0
                norm = max(1.0, math.hypot(f, s))
                vf, vs = speed * f / norm, speed * s / norm
                c, sn = math.cos(yaw), math.sin(yaw)
                data.ctrl[u["vx"]] = c * vf - sn * vs
                data.ctrl[u["vy"]] = sn * vf + c * vs
            else:  # no grip in the air: keep the momentum
                data.ctrl[u["vx"]] = data.qvel[v["x"]]
                data.ctrl[u["vy"]] = data.qvel[v["y"]]
            # Turning, the quick 180, and looking.
            if cmd.turn180 and st.turn_goal is None:
                st.turn_goal = yaw + math.pi
            if st.turn_goal is not None:
                err = st.turn_goal - yaw
                if abs(err) < 0.01:
                    st.turn_goal = None
                    rate = _unit(cmd.turn) * B.TURN_RATE_RADPS
                else:
                    rate = _clamp(err / (2 * tick), B.QUICK_TURN_RATE_RADPS)
            else:
                rate = _unit(cmd.turn) * B.TURN_RATE_RADPS
            data.ctrl[u["turn"]] = rate
            st.pitch_target = _clamp(
                st.pitch_target + _unit(cmd.look) * B.LOOK_RATE_RADPS * tick, B.PITCH_LIMIT_RAD
            )
            data.ctrl[u["pitch"]] = st.pitch_target
