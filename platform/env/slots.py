"""Slots of a match: names and teams, where each spawns, respawns, and leaving the world."""

from __future__ import annotations

import numpy as np

from hpsp.platform.env.scenario import Scenario, SlotSpec
from hpsp.platform.timebase import ticks
from hpsp.platform.world.body import AgentSpec
from hpsp.platform.world.plan import Plan, Spawn

TEAM_COLOURS = (
    (0.2, 0.35, 0.8, 1.0),
    (0.8, 0.2, 0.15, 1.0),
    (0.2, 0.7, 0.25, 1.0),
    (0.85, 0.75, 0.2, 1.0),
)
POOL_RULES = ("rooms", "ground-rooms", "outside", "any", "corridors")
# Feet this far below the lowest surface of the plan have left the world (walked off its edge).
FALL_OUT_DEPTH_M = 5.0


class Slots:
    """The scenario's slots, expanded: names, teams, spawn rules, and the respawn rule.

    The first slot's team is the one the scenario's goal is about (it clears rooms, it wins or
    loses the clearance); indices follow the order of the scenario's ``[[slots]]``.
    """

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.specs: list[tuple[str, SlotSpec]] = scenario.slot_specs()
        self.names = [n for n, _ in self.specs]
        self.index = {n: i for i, n in enumerate(self.names)}
        team_names = list(dict.fromkeys(s.team for _, s in self.specs))
        self.teams = [s.team for _, s in self.specs]
        self.team_ids = [team_names.index(t) for t in self.teams]
        self.learned = scenario.learned_slots
        self.first_team = self.teams[0]
        self.respawn_delay_ticks = ticks(scenario.respawn_delay_s)

    def __len__(self) -> int:
        return len(self.names)

    def enemies(self, i: int) -> list[int]:
        return [j for j in range(len(self.names)) if self.teams[j] != self.teams[i]]

    def team_of(self, i: int) -> list[int]:
        return [j for j in range(len(self.names)) if self.teams[j] == self.teams[i]]

    def layout_seed(self, episode: int) -> int:
        """The layout an episode plays on: it follows from the episode's index alone."""
        s = self.scenario
        return s.layout_seed + (episode // s.regenerate_every if s.regenerate_every else 0)

    # --- spawning -----------------------------------------------------------------------------

    def agent_specs(self, plan: Plan, rng: np.random.Generator) -> list[AgentSpec]:
        """The bodies to compile into a world of ``plan``, at their first spawn points."""
        return [
            AgentSpec(n, pos, yaw, TEAM_COLOURS[self.team_ids[i] % len(TEAM_COLOURS)])
            for i, (n, (pos, yaw)) in enumerate(
                zip(self.names, self.placements(plan, rng), strict=True)
            )
        ]

    def placements(self, plan: Plan, rng: np.random.Generator) -> list[tuple]:
        """A (pos, yaw) for every slot from its spawn rule; no two slots share a point."""
        taken: set[str] = set()
        out = []
        for name, spec in self.specs:
            rule = self._auto_rule(plan, name, spec) if spec.spawn == "auto" else spec.spawn
            if rule in POOL_RULES:
                pool = [s for s in plan.spawns if s.name not in taken and in_pool(s, rule)]
                if not pool:
                    raise ValueError(f"no free spawn point left for slot '{name}' ({rule})")
                choice = pool[int(rng.integers(len(pool)))]
            else:
                try:
                    choice = plan.spawn(rule)
                except KeyError as e:
                    raise ValueError(f"slot '{name}': {e.args[0]}") from None
            taken.add(choice.name)
            out.append((drawn_position(choice, rng), choice.yaw))
        return out

    def _auto_rule(self, plan: Plan, name: str, spec: SlotSpec) -> str:
        if plan.kind == "range":
            if spec.team == self.first_team:
                return "shooter" if name == self.names[0] else "any"
            k = [n for n, s in self.specs if s.team != self.first_team].index(name)
            return f"target{k}" if k < plan.params["targets"] else "any"
        if plan.kind == "building":
            if spec.team == self.first_team:
                return "entrance" if name == self.names[0] else "outside"
            return "rooms"
        return "any"

    def spawn(self, combat, sim, i: int, pos, yaw: float) -> None:
        """Brings slot ``i`` to life at ``pos`` with its scenario's health and armour."""
        combat.respawn(sim, i, pos, yaw)
        spec = self.specs[i][1]
        combat.health[i], combat.armour[i] = spec.health, spec.armour

    def respawn_due(self, combat, sim, plan_pool: list[Spawn], rng: np.random.Generator) -> list:
        """Respawns every dead slot whose delay has run out; returns their indices."""
        if not self.scenario.respawn or False not in sim.alive.tolist():
            return []
        back = []
        for i in np.flatnonzero(~sim.alive).tolist():
            if sim.tick - combat.death_tick[i] >= self.respawn_delay_ticks:
                spawn = plan_pool[int(rng.integers(len(plan_pool)))]
                self.spawn(combat, sim, i, spawn.pos, spawn.yaw)
                back.append(i)
        return back


def drawn_position(spawn: Spawn, rng: np.random.Generator) -> tuple[float, float, float]:
    """Where an agent starts at ``spawn``: its point, or a uniform draw over its extent."""
    ex, ey = spawn.extent
    if not (ex or ey):
        return spawn.pos
    x, y, z = spawn.pos
    return (x + float(rng.uniform(-ex, ex)), y + float(rng.uniform(-ey, ey)), z)


def in_pool(spawn: Spawn, rule: str) -> bool:
    """Whether a spawn point belongs to a pool rule (rooms, ground-rooms: those of the ground
    floor, outside, corridors, any)."""
    if rule == "ground-rooms":
        return in_pool(spawn, "rooms") and spawn.floor == 0
    if rule == "outside":
        return spawn.room == "outside"
    if rule == "rooms":
        return spawn.room != "outside" and "corridor" not in spawn.room
    if rule == "corridors":
        return "corridor" in spawn.room
    return spawn.room != "outside"


def fall_out_z(plan: Plan) -> float:
    """Feet below this height have left the world: nothing of the plan is down there."""
    lowest = min((s.center[2] - s.half_size[2] for s in plan.surfaces), default=0.0)
    return lowest - FALL_OUT_DEPTH_M
