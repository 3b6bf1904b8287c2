"""A run's folder, as its main process writes it and a resumed run reads it back.

``config.json`` (the config it ran with), ``updates.csv`` (a row per update) and
``episodes.csv`` (a row per finished episode), TensorBoard's events under ``tb/``, and the
checkpoints: ``latest.pt``, the one before it as ``previous.pt``, and ``best.pt`` by evaluation
return. The config and the checkpoints are written atomically (a temporary file, fsync,
rename); the CSV logs are appended row by row, a resumed run's to the same files.
``load_training_checkpoint`` reads the newest readable checkpoint back, falling back to the one
before it.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
from pathlib import Path
from typing import Any

import torch

from hpsp.agents.mdsl.network import MemoryDecisionNetwork
from hpsp.agents.mdsl.policy import CHECKPOINT_FORMAT, save_weights
from hpsp.platform.fileio import atomic_write_text
from hpsp.training.a3c.config import A3CConfig, saved_config

log = logging.getLogger(__name__)
UPDATE_FIELDS = ("update", "frames", "worker", "steps", "policy_loss", "value_loss", "entropy",
                 "grad_norm", "skipped", "fps", "restarts", "kickstart", "gradients",
                 "clip_fraction", "approx_kl", "wall_s")  # fmt: skip
EPISODE_FIELDS = ("frames", "worker", "seed", "return", "length", "outcome", "kills", "deaths",
                  "hits", "shots", "task_time_s", "episode_time_s", "wall_s")  # fmt: skip


def episode_fields(envs: list, curriculum: bool = False) -> tuple[str, ...]:
    """episodes.csv's columns: the fixed ones, the scenario where several are mixed, the
    curriculum's stage in a run with one, then each reward term a scenario of the run weighs
    (``envs``: one environment of each)."""
    weights = [dataclasses.asdict(env.unwrapped.scenario.rewards) for env in envs]
    terms = [f"reward_{k}" for w in weights for k, v in w.items() if v]
    mixed = ("scenario",) if len(envs) > 1 else ()
    staged = ("stage",) if curriculum else ()
    return EPISODE_FIELDS + mixed + staged + tuple(dict.fromkeys(terms))


def load_training_checkpoint(run: Path) -> tuple[dict, Path]:
    """The newest readable checkpoint of a run, falling back to the one before it."""
    errors = []
    for name in ("latest.pt", "previous.pt"):
        path = run / name
        if not path.is_file():
            continue
        try:
            payload = torch.load(path, map_location="cpu", weights_only=True)
            if payload.get("format") != CHECKPOINT_FORMAT or "optimizer" not in payload:
                raise ValueError("not a training checkpoint")
            if errors:
                log.warning("%s; resuming from %s", "; ".join(errors), path)
            return payload, path
        except Exception as e:  # truncated, corrupt, another format
            errors.append(f"{path} is unreadable ({e})")
    raise ValueError(f"run '{run}' has no readable checkpoint: {'; '.join(errors) or 'none'}")


def resumed_config(payload: dict, frames: int | None) -> A3CConfig:
    """A resumed run's config: the checkpoint's, but for the frames to train to (None: its own)."""
    return saved_config(payload["config"] | ({} if frames is None else {"frames": frames}))


class CsvLog:
    """A CSV file appended row by row (resumed runs append to the same file). A run resumed by
    a newer hpsp goes on under the columns it started with; ``former`` maps such a file's column
    to the field whose values it held before that field had a column of its own."""

    def __init__(self, path: Path, fields: tuple[str, ...], former: dict[str, str] | None = None):
        new = not path.exists() or path.stat().st_size == 0
        if not new:
            with open(path, newline="") as f:
                fields = tuple(next(csv.reader(f), fields))
        self.former = {old: now for old, now in (former or {}).items()
                       if old in fields and now not in fields}  # fmt: skip
        self.file = open(path, "a", newline="")  # noqa: SIM115  (closed by close())
        self.writer = csv.DictWriter(self.file, fieldnames=fields, extrasaction="ignore")
        if new:
            self.writer.writeheader()

    def write(self, row: dict) -> None:
        formerly = {old: row[now] for old, now in self.former.items() if now in row}
        self.writer.writerow(row | formerly)
        self.file.flush()

    def close(self) -> None:
        self.file.close()


def write_config(run: Path, cfg: A3CConfig) -> None:
    """``config.json``: the config the run trains with."""
    atomic_write_text(run / "config.json", json.dumps(cfg.as_dict(), indent=2) + "\n")


class RunFolder:
    """The files of a run that its main process keeps open or rewrites while it trains: the
    two CSV logs (``episode_fields``: the columns of episodes.csv), the TensorBoard writer and
    the checkpoints."""

    def __init__(self, run: Path, episode_fields: tuple[str, ...]):
        from tensorboardX import SummaryWriter

        self.run = run
        self.updates_log = CsvLog(run / "updates.csv", UPDATE_FIELDS)
        # A run begun before episode_time_s keeps the episode's own time under task_time_s.
        self.episodes_log = CsvLog(run / "episodes.csv", episode_fields,
                                   former={"task_time_s": "episode_time_s"})  # fmt: skip
        self.tb = SummaryWriter(str(run / "tb"))

    def checkpoint(self, net: MemoryDecisionNetwork, **values: Any) -> None:
        """``latest.pt``: the network and ``values`` (tensors and plain values), the checkpoint
        before it kept as ``previous.pt``."""
        latest = self.run / "latest.pt"
        if latest.exists():
            latest.replace(self.run / "previous.pt")
        save_weights(latest, net, **values)

    def keep(self, net: MemoryDecisionNetwork, frames: int) -> Path:
        """``snapshots/frames-N.pt``: the network's weights at ``frames``, kept for good."""
        (self.run / "snapshots").mkdir(exist_ok=True)
        return save_weights(self.run / "snapshots" / f"frames-{frames:011d}.pt", net,
                            frames=frames)  # fmt: skip

    def best(self, net: MemoryDecisionNetwork, **values: Any) -> None:
        """``best.pt``: the network of the best evaluation return so far, and ``values``."""
        save_weights(self.run / "best.pt", net, **values)

    def close(self) -> None:
        self.updates_log.close()
        self.episodes_log.close()
        self.tb.close()
