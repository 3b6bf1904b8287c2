"""The Policy protocol, the built-in policies, and finding policies by name.

A policy name is ``kind`` or ``kind:argument`` (``fsm:hard``, ``ckpt:runs/a3c/latest.pt``).
Built-ins are ``idle``, ``random``, ``scripted`` and ``strafe``, and ``held:KEY@FILE:POLICY``,
which plays POLICY with observation KEY held at every step at the value stored under KEY in
FILE (an ``.npz``; ``hpsp probe`` writes one); any installed package adds more through the
``hpsp.policies`` entry-point group, whose entries are factories
``factory(argument: str | None, context: PolicyContext) -> Policy``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from hpsp.platform.env.features import FEATURE_NAMES
from hpsp.platform.env.perception import Perception
from hpsp.platform.env.spaces import ACTION_NAMES, ACTION_SIZES, action_from_names
from hpsp.platform.sim.steering import (
    FACING_RAD,
    PathFollower,
    heading_error,
    step_towards,
)
from hpsp.platform.timebase import TICK_S

if TYPE_CHECKING:
    from hpsp.platform.env.scenario import Scenario

ENTRY_POINT_GROUP = "hpsp.policies"


@dataclass(frozen=True)
class PolicyContext:
    """What a policy factory is told about the slot it will drive.

    ``observation_space`` and ``action_space`` are the backend's (the same in every world);
    ``feature_names`` and ``action_names`` name the entries of ``features`` and of an action.
    """

    slot: str
    team: str
    scenario: str
    tick_s: float
    frame_skip: int
    observation_space: gym.spaces.Dict | None = None
    action_space: gym.spaces.MultiDiscrete | None = None
    feature_names: tuple[str, ...] = FEATURE_NAMES
    action_names: tuple[str, ...] = ACTION_NAMES


def policy_context(
    scenario: Scenario,
    slot: str,
    *,
    observation_space: gym.spaces.Dict | None = None,
    action_space: gym.spaces.MultiDiscrete | None = None,
) -> PolicyContext:
    """The context of ``slot`` in ``scenario``: its team, the scenario's name and timing, and
    the backend's spaces where they are known (a backend's own slots)."""
    team = dict(scenario.slot_specs())[slot].team
    return PolicyContext(slot=slot, team=team, scenario=scenario.name, tick_s=TICK_S,
                         frame_skip=scenario.frame_skip, observation_space=observation_space,
                         action_space=action_space)  # fmt: skip


@runtime_checkable
class Policy(Protocol):
    """Drives one slot. ``reads`` says whether ``act`` takes a ``Perception`` ("perception") or
    the slot's observation dict ("observation"); ``act`` returns a MultiDiscrete action.

    A policy may also have (the match calls them when present):

    - ``batch``: a ``BatchActor`` shared by several policies (slots of one match, or matches of
      one worker); policies with the same ``batch`` are asked together, once a step, through
      ``act_batch`` instead of one ``act`` each.
    - ``on_death()``: its slot has died this step (a memory policy forgets there).
    - ``on_respawn()``: its slot is back after a death.
    - ``on_episode_end(metrics)``: the episode is over; ``metrics`` are its slot's.

    ``reset(seed)`` starts every episode.
    """

    reads: str

    def reset(self, seed: int | None = None) -> None: ...

    def act(self, observation: Any) -> np.ndarray: ...


@runtime_checkable
class BatchActor(Protocol):
    """Acts for several policies at once (one network forward pass for a batch of slots)."""

    def act_batch(self, requests: Sequence[tuple[Policy, Any]]) -> Sequence[np.ndarray]:
        """One action per ``(policy, observation)`` request, in order."""
        ...


def act_all(requests: Sequence[tuple[Policy, Any]]) -> list[np.ndarray]:
    """Actions of ``(policy, observation)`` requests: one ``act_batch`` call per shared
    ``batch``, one ``act`` call for every other policy; results in request order."""
    out: list[Any] = [None] * len(requests)
    groups: dict[int, tuple[BatchActor, list[int]]] = {}
    for k, (policy, observation) in enumerate(requests):
        batch = getattr(policy, "batch", None)
        if batch is None:
            out[k] = policy.act(observation)
        else:
            groups.setdefault(id(batch), (batch, []))[1].append(k)
    for batch, members in groups.values():
        actions = batch.act_batch([requests[k] for k in members])
        if len(actions) != len(members):
            raise ValueError(
                f"{type(batch).__name__}.act_batch returned {len(actions)} actions for "
                f"{len(members)} requests"
            )
        for k, action in zip(members, actions, strict=True):
            out[k] = action
    return out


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
    # Turn and look values by ``step_towards``' answer: 0, +1 (left, up), -1 (right, down).
    TURNS = ("none", "left", "right")
    LOOKS = ("none", "up", "down")

    def __init__(self):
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
            turn = self.TURNS[step_towards(target.azimuth_rad, p.turn_step_rad)]
            look = self.LOOKS[step_towards(target.elevation_rad - p.pitch, p.look_step_rad)]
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
        look = self.LOOKS[step_towards(-p.pitch, p.look_step_rad)]
        w = self.follower.waypoint(p.pos)
        if w is None:
            return action_from_names(look=look)
        err = heading_error(p.pos, p.yaw, w)
        turn = self.TURNS[step_towards(err, p.turn_step_rad)]
        move = "forward" if abs(err) < FACING_RAD else "none"
        return action_from_names(move=move, turn=turn, look=look)


class HeldInputPolicy:
    """Plays ``inner`` (a policy that reads observations) with observation ``key`` replaced at
    every step by ``value``: what the policy makes of the world without that input (a probe).
    Every lifecycle call goes on to ``inner``; a shared ``batch`` stays shared."""

    reads = "observation"

    def __init__(self, inner: Policy, key: str, value: np.ndarray):
        self.inner, self.key, self.value = inner, key, value
        inner_batch = getattr(inner, "batch", None)
        if inner_batch is not None:
            self.batch = _HeldBatch(inner_batch)
        for hook in ("on_death", "on_respawn", "on_episode_end"):
            if hasattr(inner, hook):
                setattr(self, hook, getattr(inner, hook))

    def held(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return dict(observation, **{self.key: self.value})

    def reset(self, seed: int | None = None) -> None:
        self.inner.reset(seed)

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return self.inner.act(self.held(observation))


class _HeldBatch:
    """The inner policies' ``batch``, asked with their held observations."""

    def __init__(self, inner: BatchActor):
        self.inner = inner

    def act_batch(self, requests):
        return self.inner.act_batch([(p.inner, p.held(o)) for p, o in requests])


def _held(arg: str | None, ctx: PolicyContext) -> HeldInputPolicy:
    """``held:KEY@FILE:POLICY``: POLICY with observation KEY held at FILE's array KEY."""
    spec, _, inner = (arg or "").partition(":")
    key, _, path = spec.partition("@")
    if not (key and path and inner):
        raise ValueError(
            f"policy 'held' is held:KEY@FILE:POLICY (held:rgb@probe/held.npz:ckpt:m.pt), got "
            f"'held:{arg or ''}'"
        )
    space = ctx.observation_space
    if space is not None and key not in space.spaces:
        raise ValueError(f"policy 'held': the observation has no key '{key}'; keys: "
                         f"{list(space.spaces)}")  # fmt: skip
    try:
        with np.load(path) as stored:
            value = stored[key]
    except (OSError, KeyError, ValueError) as e:
        raise ValueError(f"policy 'held': no array '{key}' can be read from '{path}': {e}") from e
    if space is not None and value.shape != space[key].shape:
        raise ValueError(f"policy 'held': '{path}' holds {key} of shape {value.shape}, the "
                         f"observation's is {space[key].shape}")  # fmt: skip
    policy = make_policy(inner, ctx)
    if policy.reads != "observation":
        raise ValueError(f"policy 'held': '{inner}' reads no observation, so there is none to hold")
    return HeldInputPolicy(policy, key, value.astype(space[key].dtype if space else value.dtype))


def _builtin(kind: str, arg: str | None, ctx: PolicyContext) -> Policy | None:
    if kind == "held":
        return _held(arg, ctx)
    if kind == "idle":
        return IdlePolicy()
    if kind == "random":
        return RandomPolicy()
    if kind == "scripted":
        return ScriptedPolicy()
    if kind == "strafe":
        return StrafePolicy(ctx.frame_skip, ctx.tick_s)
    return None


BUILTIN_POLICIES = ("held", "idle", "random", "scripted", "strafe")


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
