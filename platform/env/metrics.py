"""End-of-episode metrics of a slot: the paper's figures (kills, task time, survival, ammo)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass
class SlotRecord:
    """What a slot's metrics need beyond the combat counters, kept through an episode."""

    survived_s: float = 0.0
    left_world: int = 0  # times the body walked off the world's edge and was removed
    # The scenario's rewards summed over the episode, for every slot that reads observations
    # (learned slots and learned policies in them: the return a probe or a comparison reports).
    episode_return: float = 0.0


def counted_task_time_s(outcome: str, time_s: float, time_limit_s: float) -> float:
    """An episode's task time as the figures count it: its time when it succeeded, else the
    time limit (DESIGN.md section 6: a failed clearance must not score better for dying early)."""
    return time_s if outcome == "success" else time_limit_s


def slot_metrics(
    outcome: str,
    counters,
    record: SlotRecord,
    alive: bool,
    time_s: float,
    rooms_cleared: int,
    rooms_total: int,
    enemies_left: int,
) -> dict[str, Any]:
    """One slot's metrics; a failed clearance's ``task_time_s`` is the time the episode ran."""
    c = counters
    shots = c.shots_fired
    return {
        "outcome": outcome,
        "kills": c.kills,
        "deaths": c.deaths,
        "task_time_s": time_s,
        "survival_s": record.survived_s,
        "survived": alive,
        "shots": shots,
        "hits": c.hits,
        "accuracy": c.hits / shots if shots else 0.0,
        "damage_dealt": c.damage_dealt,
        "damage_taken": c.damage_taken,
        "ammo_used": shots,
        "rooms_cleared": rooms_cleared,
        "rooms_total": rooms_total,
        "enemies_left": enemies_left,
        "left_world": record.left_world,
        "return": record.episode_return,
    }
