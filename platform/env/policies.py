"""The Policy protocol, the built-in policies, and finding policies by name.

A policy name is ``kind`` or ``kind:argument`` (``fsm:hard``, ``ckpt:runs/a3c/latest.pt``).
Built-ins are ``idle``, ``random``, ``scripted`` and ``strafe``; any installed package adds
more through the ``hpsp.policies`` entry-point group, whose entries are factories
``factory(argument: str | None, context: PolicyContext) -> Policy``.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any, Protocol, runtime_checkable

import numpy as np

from hpsp.platform.env.perception import Perception
from hpsp.platform.env.spaces import ACTION_SIZES, action_from_names
from hpsp.platform.sim.steering import PathFollower, steer
from hpsp.platform.world import body as B

ENTRY_POINT_GROUP = "hpsp.policies"


@dataclass(frozen=True)
class PolicyContext:
    """What a policy factory is told about the slot it will drive."""

    slot: str
    team: str
    scenario: str
    tick_s: float
    frame_skip: int


@runtime_checkable
class Policy(Protocol):
    """Drives one slot. ``reads`` says whether ``act`` takes a ``Perception`` ("perception") or
    the slot's observation dict ("observation"); ``act`` returns a MultiDiscrete action."""

    reads: str

    def reset(self, seed: int | None = None) -> None: ...

    def act(self, observation: Any) -> np.ndarray: ...


class IdlePolicy:
    """Stands still and does nothing."""

    reads = "perception"

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, observation: Any) -> np.ndarray:
        return np.zeros(len(ACTION_SIZES), dtype=np.int64)


class RandomPolicy:
    """Uniformly random actions from its own generator."""

    reads = "perception"

    def __init__(self):
        self.rng = np.random.default_rng(0)

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, observation: Any) -> np.ndarray:
        return self.rng.integers(0, ACTION_SIZES).astype(np.int64)


class StrafePolicy:
    """A moving target: strafes back and forth, changing direction every 1-2 s."""

    reads = "perception"

    def __init__(self, frame_skip: int, tick_s: float):
        self.step_s = frame_skip * tick_s
        self.rng = np.random.default_rng(0)
        self._left = 0.0
        self._dir = "left"

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)
        self._left, self._dir = 0.0, str(self.rng.choice(["left", "right"]))

    def act(self, p: Perception) -> np.ndarray:
        self._left -= self.step_s
        if self._left <= 0:
            self._left = float(self.rng.uniform(1.0, 2.0))
            self._dir = "right" if self._dir == "left" else "left"
        return action_from_names(strafe=self._dir)


class ScriptedPolicy:
    """A simple hunter: roams the navigation graph; turns on and shoots enemies in view."""

    reads = "perception"

    def __init__(self, frame_skip: int, tick_s: float):
        self.frame_skip, self.tick_s = frame_skip, tick_s
        self.rng = np.random.default_rng(0)
        self.follower: PathFollower | None = None

    def reset(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)
        self.follower = None

    def act(self, p: Perception) -> np.ndarray:
        if not p.alive:
            return np.zeros(len(ACTION_SIZES), dtype=np.int64)
        enemies = p.enemies_in_view
        if enemies:
            self.follower = None
            target = min(enemies, key=lambda s: s.distance_m)
            turn_step = B.TURN_RATE_RADPS * self.tick_s * self.frame_skip
            turn = "none"
            if target.azimuth_rad > turn_step / 2:
                turn = "left"
            elif target.azimuth_rad < -turn_step / 2:
                turn = "right"
            pitch_err = target.elevation_rad - p.pitch
            look_step = B.LOOK_RATE_RADPS * self.tick_s * self.frame_skip
            look = (
                "up"
                if pitch_err > look_step / 2
                else "down"
                if pitch_err < -look_step / 2
                else "none"
            )
            aimed = abs(target.azimuth_rad) < 0.05
            weapon = (
                "attack" if aimed and p.magazine > 0 else "reload" if p.magazine == 0 else "none"
            )
            return action_from_names(turn=turn, look=look, weapon=weapon)
        if p.magazine < p.magazine_size // 3 and not p.reloading:
            return action_from_names(weapon="reload")
        if self.follower is None or self.follower.done:
            start = p.nav.nearest(p.pos, None)
            nodes = p.nav.component(start)
            goal = nodes[int(self.rng.integers(len(nodes)))]
            path = p.nav.shortest_path(start, goal)
            self.follower = PathFollower([p.nav.nodes[n].pos for n in path])
        look = "down" if p.pitch > 0.1 else "up" if p.pitch < -0.1 else "none"
        w = self.follower.waypoint(p.pos)
        if w is None:
            return action_from_names(look=look)
        forward, turn_rate = steer(p.pos, p.yaw, w, self.tick_s * self.frame_skip)
        turn = "left" if turn_rate > 0.3 else "right" if turn_rate < -0.3 else "none"
        return action_from_names(move="forward" if forward > 0 else "none", turn=turn, look=look)


def _builtin(kind: str, arg: str | None, ctx: PolicyContext) -> Policy | None:
    if kind == "idle":
        return IdlePolicy()
    if kind == "random":
        return RandomPolicy()
    if kind == "scripted":
        return ScriptedPolicy(ctx.frame_skip, ctx.tick_s)
    if kind == "strafe":
        return StrafePolicy(ctx.frame_skip, ctx.tick_s)
    return None


BUILTIN_POLICIES = ("idle", "random", "scripted", "strafe")


def available_policies() -> list[str]:
    """Names of every policy kind: the built-ins and those of installed entry points."""
    return sorted(set(BUILTIN_POLICIES) | {ep.name for ep in entry_points(group=ENTRY_POINT_GROUP)})


def make_policy(name: str, context: PolicyContext) -> Policy:
    """The policy a name stands for; ValueError lists the names that exist."""
    kind, _, arg = name.partition(":")
    policy = _builtin(kind, arg or None, context)
    if policy is None:
        eps = [ep for ep in entry_points(group=ENTRY_POINT_GROUP) if ep.name == kind]
        if not eps:
            raise ValueError(
                f"unknown policy '{name}' for slot '{context.slot}'; policies: "
                f"{available_policies()} (a learned slot is 'learned')"
            )
        policy = eps[0].load()(arg or None, context)
    if not isinstance(policy, Policy) or policy.reads not in ("perception", "observation"):
        raise ValueError(f"policy '{name}' does not follow the hpsp Policy protocol")
    return policy
