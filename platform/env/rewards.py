"""Reward terms of a learned slot: the paper's Table 6 and the rest, in one place.

Every term is a raw quantity of one agent step (a count, points, seconds, a flag); the scenario's
``[rewards]`` table weighs each, and ``info`` reports each weighted term as ``reward_<name>``.
"""

from __future__ import annotations

from dataclasses import fields

from hpsp.platform.env.scenario import RewardWeights

AMMO_THRESHOLD = 10  # rounds: below it the paper's ammo_low term applies, at or above ammo_high

# name -> what the raw term counts in one agent step (the weight multiplies it)
TERMS: dict[str, str] = {
    "shots": "rounds fired (Table 6)",
    "hits_taken": "rounds that hit the agent (Table 6)",
    "advantage": "1 while the agent sees an enemy that does not see it (Table 6)",
    "ammo_low": "1 while fewer than AMMO_THRESHOLD rounds are left (Table 6)",
    "ammo_high": "1 while AMMO_THRESHOLD rounds or more are left (Table 6)",
    "kill": "enemies killed",
    "death": "deaths",
    "damage_dealt": "points of damage dealt to enemies",
    "damage_taken": "points of damage taken",
    "hit": "rounds of the agent's that hit an enemy",
    "room_cleared": "rooms the agent's team cleared",
    "time": "seconds of the step",
    "success": "1 on the step the goal is reached",
    "failure": "1 on the step the episode is lost (or the agent is dead for good)",
    "timeout": "1 on the step the time limit ends the episode before its goal is reached",
}


class Rewards:
    """Computes and weighs the terms for the learned slots of a match."""

    def __init__(self, weights: RewardWeights, teams: list[str], step_s: float, respawn: bool):
        self.weights = {f.name: getattr(weights, f.name) for f in fields(weights)}
        if set(self.weights) != set(TERMS):
            raise AssertionError("every reward weight needs its term in rewards.TERMS")
        self.teams = teams
        self.step_s = step_s
        self.respawn = respawn
        self._before: dict[int, tuple[int, int, float]] = {}

    def before_step(self, combat, agents: list[int]) -> None:
        """Notes the counters the step's terms are differences of."""
        c = combat.counters
        self._before = {i: (c[i].kills, c[i].deaths, c[i].damage_taken) for i in agents}

    def terms(
        self,
        i: int,
        events: list,
        combat,
        alive: bool,
        advantage: bool,
        newly_cleared: int,
        outcome: str,
    ) -> dict[str, float]:
        """The raw terms of agent ``i`` for the step that produced ``events``."""
        c = combat.counters[i]
        kills, deaths, damage_taken = self._before[i]
        teams = self.teams
        enemy_hits = [
            e
            for e in events
            if e.kind == "hit" and e.source == i and e.target >= 0 and teams[e.target] != teams[i]
        ]
        ammo = combat.weapon(i).ammo_left
        won = outcome == "success"
        lost = outcome == "failure" or (not alive and not self.respawn)
        return {
            "shots": float(sum(e.kind == "shot" and e.source == i for e in events)),
            "hits_taken": float(sum(e.kind == "hit" and e.target == i for e in events)),
            "advantage": float(advantage),
            "ammo_low": float(ammo < AMMO_THRESHOLD),
            "ammo_high": float(ammo >= AMMO_THRESHOLD),
            "kill": float(c.kills - kills),
            "death": float(c.deaths - deaths),
            "damage_dealt": float(sum(e.amount for e in enemy_hits)),
            "damage_taken": float(c.damage_taken - damage_taken),
            "hit": float(len(enemy_hits)),
            "room_cleared": float(newly_cleared),
            "time": self.step_s,
            "success": float(won),
            "failure": float(lost and not won),
            "timeout": float(outcome == "timeout" and not lost),
        }

    def weigh(self, terms: dict[str, float]) -> tuple[float, dict[str, float]]:
        """The step's reward and its ``reward_<term>`` entries for ``info``."""
        w = self.weights
        info = {f"reward_{k}": w[k] * v for k, v in terms.items()}
        return float(sum(info.values())), info
