"""Curricula: a run's scenarios in stages, each played until the learner's kill rate earns the
next.

A curriculum file (``assets/curricula/<name>.toml``, or any ``.toml`` by path) names its stages
in order, each a scenario and the mean kills an episode, over the last ``window_episodes``
episodes played in that stage, that promote the learner to the next; the last stage is played
to the end of the run. Every stage shares the run's spaces and frame skip (one network acts in
all of them), so the opponents may start easy (fewer, weaker, slower to react) and harden.
``Promotion`` is the main process's account of it: it sees every finished episode, with the
stage it was played in, and says when to go on; the workers then build the new stage's
environments before their next rollout. The stage each episode played is a column of
episodes.csv, and a checkpoint keeps the stage a resumed run goes on in.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

from hpsp.platform.world.tables import find_asset
from hpsp.platform.world.validation import Check, Where, build, read_toml


class CurriculumError(ValueError):
    """A curriculum file that cannot be used, naming the file and the key."""


@dataclass(frozen=True)
class Stage:
    """One stage: the scenario it plays and the kills that end it (None: the last stage)."""

    scenario: str
    promote_kills: Annotated[float, Check(0.0, 1000.0)] | None = None


@dataclass(frozen=True)
class Curriculum:
    name: str
    stages: Annotated[tuple[Stage, ...], Check(min_items=1)]
    description: str = ""
    # Episodes of a stage whose mean kills are read against its promote_kills: no promotion
    # before that many were played there.
    window_episodes: Annotated[int, Check(1, 100_000)] = 100

    @property
    def scenarios(self) -> tuple[str, ...]:
        return tuple(s.scenario for s in self.stages)


def load_curriculum(name_or_path: str | Path) -> Curriculum:
    """A shipped curriculum by name or a file by path, checked whole.

    Raises:
        ValueError: an unknown name (listing the shipped ones) or a missing file.
        CurriculumError: a malformed file, naming the key; a stage before the last without
            promote_kills, or the last with one.
    """
    path = find_asset("curricula", name_or_path, "curriculum", "curricula")
    where = Where(f"curriculum file '{path}'", "key", CurriculumError)
    curriculum = build(Curriculum, read_toml(path, "curriculum file", CurriculumError), where)
    *before, last = curriculum.stages
    for k, stage in enumerate(before):
        if stage.promote_kills is None:
            where.fail(f"stages[{k}] ('{stage.scenario}') needs promote_kills: only the last "
                       "stage is played to the end")  # fmt: skip
    if last.promote_kills is not None:
        where.fail(f"stages[{len(before)}] ('{last.scenario}') is the last: it has no stage to "
                   "promote to, so no promote_kills")  # fmt: skip
    return curriculum


class Promotion:
    """When a run goes on to its next stage: the kills of the episodes played in the current
    stage, the last ``window_episodes`` of them, against its ``promote_kills``."""

    def __init__(self, curriculum: Curriculum, stage: int = 0):
        self.curriculum, self.stage = curriculum, stage
        self.kills: deque[float] = deque(maxlen=curriculum.window_episodes)

    def episode(self, stage: int, kills: float) -> bool:
        """Counts an episode played in ``stage``; True when it promotes the run (``stage``
        then names the new one). An episode of an earlier stage (in flight when the run went
        on) counts for nothing."""
        if stage != self.stage:
            return False
        self.kills.append(kills)
        bar = self.curriculum.stages[self.stage].promote_kills
        full = len(self.kills) == self.kills.maxlen
        if bar is None or not full or sum(self.kills) / len(self.kills) < bar:
            return False
        self.stage += 1
        self.kills.clear()
        return True

    def mean_kills(self) -> float:
        """The current stage's mean kills so far (NaN before its first episode)."""
        return sum(self.kills) / len(self.kills) if self.kills else float("nan")
