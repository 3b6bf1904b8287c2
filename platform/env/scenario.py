"""Scenarios: TOML files that say which world, which slots and policies, weapons and rewards."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

from hpsp.platform.env.spaces import available_values
from hpsp.platform.sim.weapons import default_weapons
from hpsp.platform.timebase import AUDIO_RATES_HZ, DEFAULT_AUDIO_RATE_HZ, DEFAULT_FRAME_SKIP
from hpsp.platform.vizdoom.params import WORLD_KIND as VIZDOOM
from hpsp.platform.vizdoom.params import VizdoomParams
from hpsp.platform.world import PARAMS
from hpsp.platform.world.params import from_kwargs
from hpsp.platform.world.tables import asset_path, find_asset
from hpsp.platform.world.validation import Check, Where, build, read_toml

GOALS = ("none", "clear", "targets")
OBJECTIVE_TARGETS = ("nearest", "kept")  # how the route hint picks its room
# The parameters each world kind takes, checked when a scenario loads: the MuJoCo generators'
# and ViZDoom's (its params module imports no vizdoom, so loading never needs the extra).
WORLD_PARAMS = PARAMS | {VIZDOOM: VizdoomParams}


class ScenarioError(ValueError):
    """A scenario file or override has an unknown key or a bad value (the message names it)."""


@dataclass(frozen=True)
class SlotSpec:
    """One slot, or ``count`` slots named ``<name>_0 ..`` when count > 1 or the name ends in _."""

    name: str
    team: str
    policy: str = "idle"  # "learned", or a policy name: idle, random, scripted, fsm:hard, ...
    # A spawn point name, "auto", "rooms" (random room spawns), "ground-rooms" (those of the
    # ground floor), "outside", "corridors" or "any".
    spawn: str = "auto"
    count: Annotated[int, Check(1, 32)] = 1
    health: Annotated[float, Check(0, 100, low_open=True)] = 100.0
    armour: Annotated[float, Check(0, 100)] = 0.0

    def names(self) -> list[str]:
        if self.count == 1:
            return [self.name]
        return [f"{self.name}_{i}" for i in range(self.count)]


@dataclass(frozen=True)
class ObservationSpec:
    width: Annotated[int, Check(8, 1024)] = 84
    height: Annotated[int, Check(8, 1024)] = 84
    audio: bool = True
    audio_rate: int = DEFAULT_AUDIO_RATE_HZ
    depth: bool = False
    render: bool = True  # render the first-person rgb (zeros when off)
    reverb: bool = True  # rooms ring (Sabine tails) in the learners' audio
    # The route hint (platform/env/objective.py) in the observation's "objective": bearing and
    # path distance to the nearest room not yet cleared, as a real squad is given its route.
    # Off, the key is in the observation all the same, holding "no room left".
    objective: bool = False
    # Its target: "nearest", the nearest room left at every step; "kept", a room once chosen is
    # kept until it is cleared (the FSM clearer's rule), then the nearest left from there.
    objective_target: Annotated[str, Check(choices=OBJECTIVE_TARGETS)] = "nearest"


@dataclass(frozen=True)
class RewardWeights:
    """Weight of each reward term; ``info`` reports every term as ``reward_<name>``."""

    shots: float = 0.0  # per round fired
    hits_taken: float = 0.0  # per round that hits the agent
    advantage: float = 0.0  # per step seeing an enemy that does not see the agent
    ammo_low: float = 0.0  # per step with fewer than 10 rounds
    ammo_high: float = 0.0  # per step with 10 rounds or more
    kill: float = 0.0
    death: float = 0.0
    damage_dealt: float = 0.0  # per point of damage
    damage_taken: float = 0.0
    hit: float = 0.0  # per round of the agent's that hits an enemy
    room_cleared: float = 0.0
    time: float = 0.0  # per second
    success: float = 0.0
    failure: float = 0.0
    timeout: float = 0.0  # on the step the time runs out before the goal


@dataclass(frozen=True)
class Scenario:
    name: str
    world: Annotated[str, Check(choices=tuple(WORLD_PARAMS))]
    slots: Annotated[tuple[SlotSpec, ...], Check(min_items=1)]
    description: str = ""
    world_params: dict[str, Any] = field(default_factory=dict)
    layout_seed: Annotated[int, Check(low=0)] = 0  # seed of the world layout
    # Episodes between new layouts (0: keep one layout).
    regenerate_every: Annotated[int, Check(0, 100000)] = 0
    time_limit_s: Annotated[float, Check(0, 3600, low_open=True)] = 60.0
    frame_skip: Annotated[int, Check(1, 16)] = DEFAULT_FRAME_SKIP
    goal: Annotated[str, Check(choices=GOALS)] = "none"
    respawn: bool = False
    respawn_delay_s: Annotated[float, Check(0, 60)] = 1.0
    friendly_fire: bool = False
    weapons: Annotated[tuple[str, ...], Check(min_items=1)] = ("rifle",)
    observation: ObservationSpec = field(default_factory=ObservationSpec)
    rewards: RewardWeights = field(default_factory=RewardWeights)
    # The action values the agents have, {branch: [value, ...]} (ViZDoom's available buttons):
    # any other is played as "none", and a learner never picks it. Empty: every value. The
    # action space stays the same in every scenario.
    actions: dict[str, Any] = field(default_factory=dict)

    @property
    def slot_names(self) -> list[str]:
        return [n for s in self.slots for n in s.names()]

    def slot_specs(self) -> list[tuple[str, SlotSpec]]:
        return [(n, s) for s in self.slots for n in s.names()]

    @property
    def learned_slots(self) -> list[str]:
        return [n for n, s in self.slot_specs() if s.policy == "learned"]


def scenario_names() -> list[str]:
    """Stems of the scenario files shipped in ``assets/scenarios``."""
    return sorted(p.stem for p in asset_path("scenarios").glob("*.toml"))


def load_scenario(name_or_path: str | Path, **overrides: Any) -> Scenario:
    """Loads a shipped scenario by name or a user's TOML file by path, then applies overrides.

    Overrides name top-level keys (``time_limit_s=30``), observation keys (``width=64``),
    ``world_params={...}`` (merged), ``rewards={...}`` (merged) or ``policies={slot: policy}``
    (a slot spec name or an expanded slot name); they follow the file's rules.

    Raises:
        ScenarioError: an unknown scenario, an unreadable file, an unknown key or a bad value;
            the message names the file, the key, what it accepts and the value given.
    """
    try:
        path = find_asset("scenarios", name_or_path, "scenario", "shipped scenarios")
    except ValueError as e:
        raise ScenarioError(str(e)) from None
    return scenario_from_dict(_scenario_tables(path), source=str(path), **overrides)


# A scenario file's tables merged key by key with those of the scenario it extends; any other
# key (the slots among them) replaces the base's.
MERGED_TABLES = ("observation", "world_params", "rewards")
MAX_EXTENDS = 8


def _scenario_tables(path: Path, depth: int = 0) -> dict[str, Any]:
    """A scenario file's tables; with ``extends = "NAME"`` (a shipped scenario, or a .toml file,
    relative to this one), the base's tables with this file's over them (``MERGED_TABLES``
    merged key by key)."""
    raw = read_toml(path, "scenario file", ScenarioError)
    if "extends" not in raw:
        return raw
    base = raw.pop("extends")
    if not isinstance(base, str) or not base:
        raise ScenarioError(
            f"{path}: key 'extends' names a shipped scenario or a .toml file, got {base!r}"
        )
    if depth >= MAX_EXTENDS:
        raise ScenarioError(f"{path}: key 'extends' goes more than {MAX_EXTENDS} files deep")
    found = path.parent / base
    if not (base.endswith(".toml") and found.is_file()):
        try:
            found = Path(find_asset("scenarios", base, "scenario", "shipped scenarios"))
        except ValueError as e:
            raise ScenarioError(f"{path}: key 'extends': {e}") from None
    tables = _scenario_tables(found, depth + 1)
    for key, value in raw.items():
        tables[key] = _merged(tables.get(key, {}), value) if key in MERGED_TABLES else value
    return tables


def scenario_from_dict(raw: dict[str, Any], source: str = "scenario", **overrides: Any) -> Scenario:
    """A scenario from a TOML file's tables (``source`` names it in messages), with overrides."""
    raw = dict(raw)
    obs_keys = {f.name for f in dataclasses.fields(ObservationSpec)}
    top_keys = {f.name for f in dataclasses.fields(Scenario)}
    policies = overrides.pop("policies", None) or {}
    for key, value in overrides.items():
        if key in ("world_params", "rewards"):
            raw[key] = _merged(raw.get(key, {}), value)
        elif key in obs_keys:
            raw["observation"] = _merged(raw.get("observation", {}), {key: value})
        elif key in top_keys and key not in ("slots", "observation"):
            raw[key] = value
        else:
            raise ScenarioError(
                f"unknown override '{key}'; overridable: {sorted(top_keys - {'slots'})}, "
                f"observation keys {sorted(obs_keys)}, and policies={{slot: policy}}"
            )
    where = Where(source, "key", ScenarioError)
    scenario = build(Scenario, raw, where)
    _validate(scenario, where)
    if policies:
        scenario = with_policies(scenario, policies)
    return scenario


def _merged(base: Any, more: Any) -> Any:
    """``base`` updated with ``more`` when both are tables; otherwise the one that is not, for
    the checks to refuse."""
    if not isinstance(base, Mapping):
        return base
    return {**base, **more} if isinstance(more, Mapping) else more


def with_policies(scenario: Scenario, policies: dict[str, str]) -> Scenario:
    """The scenario with some slots driven by other policies (``{slot: policy}``).

    A key names a ``[[slots]]`` entry (every slot it expands to) or one expanded slot
    (``red_2``), which is split off its group.
    """
    if not isinstance(policies, Mapping):
        raise ScenarioError(f"policies must be a table of {{slot: policy}}, got {policies!r}")
    slots = list(scenario.slots)
    for key, policy in policies.items():
        if not isinstance(policy, str) or not policy:
            raise ScenarioError(f"policy for slot '{key}' must be a policy name, got {policy!r}")
        for i, s in enumerate(slots):
            if s.name == key:
                slots[i] = dataclasses.replace(s, policy=policy)
                break
            if key in s.names() and s.count > 1:
                k = s.names().index(key)
                single = [dataclasses.replace(s, name=n, count=1) for n in s.names()]
                single[k] = dataclasses.replace(single[k], policy=policy)
                slots[i : i + 1] = single
                break
        else:
            raise ScenarioError(
                f"unknown slot '{key}'; slots: {sorted({s.name for s in slots})} and "
                f"{scenario.slot_names}"
            )
    return dataclasses.replace(scenario, slots=tuple(slots))


def _validate(s: Scenario, where: Where) -> None:
    """What a field's own type and range cannot say: rates, names, weapons, world parameters."""
    o = s.observation
    if o.audio_rate not in AUDIO_RATES_HZ:
        where.within(" [observation]").bad(
            "audio_rate", f"one of the supported rates {list(AUDIO_RATES_HZ)}", o.audio_rate
        )
    names = s.slot_names
    if len(set(names)) != len(names):
        where.bad("slots", "uniquely named", names)
    if len(names) > 32:
        where.bad("slots", "at most 32 agents", len(names))
    try:
        available_values(s.actions)
    except ValueError as e:
        where.bad("actions", f"{{branch: [value, ...]}} of the action space ({e})",
                  s.actions)  # fmt: skip
    weapons = default_weapons()
    for weapon in s.weapons:
        if weapon not in weapons:
            where.bad("weapons", f"names from {sorted(weapons)}", weapon)
    params_where = Where(f"{where.place} [world_params]", "parameter", ScenarioError)
    from_kwargs(WORLD_PARAMS[s.world], params_where, **s.world_params)
