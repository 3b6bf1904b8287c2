"""A small, explicit finite-state machine: named states, guarded transitions, enter/exit actions.

A behaviour is written as states (each with an ``act`` that returns this step's action and
optional ``enter``/``exit`` hooks) and transitions (source state or ``"*"`` for any, target,
guard, label). Every step the machine checks the transitions out of the current state in the
order they were added, takes the first whose guard holds (exit old, enter new, record it), then
acts in the state it is in. ``state`` and ``history`` are there for debugging and videos.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

Obs = TypeVar("Obs")
ANY = "*"  # a transition's source that matches every state


@dataclass(frozen=True)
class State(Generic[Obs]):
    """One state: ``act(obs)`` gives the action while in it; ``enter``/``exit`` run on change."""

    name: str
    act: Callable[[Obs], np.ndarray]
    enter: Callable[[Obs], None] | None = None
    exit: Callable[[Obs], None] | None = None


@dataclass(frozen=True)
class Transition(Generic[Obs]):
    """From ``source`` (a state name or ``ANY``) to ``target`` when ``guard(obs)`` holds."""

    source: str
    target: str
    guard: Callable[[Obs], bool]
    label: str = ""


@dataclass(frozen=True)
class Change:
    """A transition taken: at which tick, from which state to which, and why."""

    tick: int
    source: str
    target: str
    label: str


class StateMachine(Generic[Obs]):
    """Runs states and guarded transitions; see the module docstring for the order of a step.

    Args:
        states: every state; names must be unique.
        transitions: checked in this order; an ``ANY`` transition never fires into the state the
            machine is already in.
        initial: the state after ``reset``.
        history_len: how many of the latest changes ``history`` keeps.
    """

    def __init__(
        self,
        states: list[State[Obs]],
        transitions: list[Transition[Obs]],
        initial: str,
        history_len: int = 64,
    ):
        self.states = {s.name: s for s in states}
        if len(self.states) != len(states):
            raise ValueError("state names must be unique")
        for t in transitions:
            for end in (t.source, t.target):
                if end != ANY and end not in self.states:
                    raise ValueError(
                        f"transition '{t.label}' names unknown state '{end}'; "
                        f"states: {sorted(self.states)}"
                    )
            if t.target == ANY:
                raise ValueError(f"transition '{t.label}' must name a target state")
        if initial not in self.states:
            raise ValueError(f"unknown initial state '{initial}'; states: {sorted(self.states)}")
        self.initial = initial
        self.history_len = int(history_len)
        # Per state, the transitions that may leave it, in their given order.
        self._out: dict[str, list[Transition[Obs]]] = {
            name: [t for t in transitions if t.source in (name, ANY) and t.target != name]
            for name in self.states
        }
        self.state = initial
        self.history: list[Change] = []
        self._entered = False

    def reset(self) -> None:
        """Back to the initial state, with an empty history; its ``enter`` runs on the next step."""
        self.state = self.initial
        self.history = []
        self._entered = False

    def go(self, target: str, obs: Obs, tick: int = -1, label: str = "forced") -> None:
        """Changes state now (exit, enter), as a transition would."""
        if target not in self.states:
            raise ValueError(f"unknown state '{target}'; states: {sorted(self.states)}")
        old = self.states[self.state]
        if old.exit is not None:
            old.exit(obs)
        self.history.append(Change(tick, self.state, target, label))
        del self.history[: -self.history_len]
        self.state = target
        new = self.states[target]
        if new.enter is not None:
            new.enter(obs)

    def step(self, obs: Obs, tick: int = -1) -> np.ndarray:
        """Takes at most one transition, then returns the current state's action."""
        if not self._entered:
            self._entered = True
            first = self.states[self.state]
            if first.enter is not None:
                first.enter(obs)
        for t in self._out[self.state]:
            if t.guard(obs):
                self.go(t.target, obs, tick, t.label)
                break
        return self.states[self.state].act(obs)
