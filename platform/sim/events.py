"""The per-tick event record that combat writes and sound, rewards, perception and video read."""

from __future__ import annotations

from dataclasses import dataclass

EVENT_KINDS = (
    "shot",
    "hit",
    "kill",
    "death",
    "reload_start",
    "reload_end",
    "empty_click",
    "impact",
    "footstep",
    "land",
    "jump",
    "door",
    "hurt",
)


@dataclass(frozen=True)
class Event:
    """Something that happened at a tick, at a place.

    Attributes:
        tick: control tick the event happened in.
        kind: one of EVENT_KINDS.
        pos: world position (m).
        source: index of the agent that caused it (shooter, walker), -1 for none.
        target: index of the agent it happened to (hit, kill, death, hurt), -1 for none.
        weapon: weapon name for shots, clicks, reloads and hits.
        material: material hit (impact), walked on (footstep, land), or of the door.
        amount: damage for hits, energy (J) for impacts, speed (m/s) for footsteps.
        normal: surface normal for impacts.
        substep: physics substep within the tick (0-based) for sample-accurate sound.
        zone: hit zone (head, torso, legs) for hits and the hurt they cause.
    """

    tick: int
    kind: str
    pos: tuple[float, float, float]
    source: int = -1
    target: int = -1
    weapon: str = ""
    material: str = ""
    amount: float = 0.0
    normal: tuple[float, float, float] = (0.0, 0.0, 0.0)
    substep: int = 0
    zone: str = ""

    def __post_init__(self):
        if self.kind not in EVENT_KINDS:
            raise ValueError(f"unknown event kind '{self.kind}'; known: {list(EVENT_KINDS)}")


class EventLog:
    """Events of the current tick (``tick_events``) and, optionally, of the whole episode."""

    def __init__(self, keep_history: bool = True):
        self.keep_history = keep_history
        self.tick_events: list[Event] = []
        self.history: list[Event] = []

    def clear(self) -> None:
        self.tick_events.clear()
        self.history.clear()

    def start_tick(self) -> None:
        self.tick_events = []

    def add(self, event: Event) -> None:
        self.tick_events.append(event)
        if self.keep_history:
            self.history.append(event)

    def of_kind(self, *kinds: str) -> list[Event]:
        return [e for e in self.tick_events if e.kind in kinds]
