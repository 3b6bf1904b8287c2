"""A3C training (paper Algorithm 2): worker processes around one shared global model.

Each worker (``worker.Worker``) pulls the global weights, runs n steps, and pushes its gradients
into the global model, which a shared-statistics optimiser steps without a lock (Hogwild, as
A3C does: a worker killed mid-update blocks nobody). The main process
counts frames, writes the logs and the checkpoints, and restarts a worker that dies. A run's
directory holds its config, ``updates.csv``, ``episodes.csv`` and the checkpoints
(``latest.pt``, ``previous.pt``); ``resume`` continues from the newest readable one.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
import queue as queue_module
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
import torch.multiprocessing as tmp

from hpsp.agents.mdsl.network import MemoryDecisionNetwork, NetworkConfig
from hpsp.agents.mdsl.policy import CHECKPOINT_FORMAT, load_network, save_weights
from hpsp.platform.fileio import atomic_write_text
from hpsp.training.a3c.config import A3CConfig
from hpsp.training.a3c.optim import SharedAdam, SharedRMSprop
from hpsp.training.workers import enter_worker, worker_cores

log = logging.getLogger(__name__)
UPDATE_FIELDS = ("update", "frames", "worker", "steps", "policy_loss", "value_loss", "entropy",
                 "grad_norm", "skipped", "fps", "restarts")  # fmt: skip
EPISODE_FIELDS = ("frames", "worker", "return", "outcome", "kills", "deaths", "hits", "shots",
                  "task_time_s")  # fmt: skip


def make_env(cfg: A3CConfig):
    from hpsp.platform.env.gym_env import HpspEnv

    return HpspEnv(cfg.scenario, render=cfg.render, audio=cfg.use_audio)


def network_config(cfg: A3CConfig, env) -> NetworkConfig:
    """The network's shape from the environment's spaces and the run's switches."""
    from hpsp.platform.env.features import FEATURE_SCALES

    space = env.observation_space
    return NetworkConfig(
        image_size=space["rgb"].shape[0],
        audio_samples=space["audio"].shape[1],
        memory_steps=cfg.memory_steps,
        memory_stride=cfg.memory_stride,
        use_audio=cfg.use_audio,
        use_features=cfg.use_features,
        n_features=space["features"].shape[0],
        feature_scales=tuple(float(s) for s in FEATURE_SCALES),
        action_sizes=tuple(int(n) for n in env.action_space.nvec),
    )


def initial_network(cfg: A3CConfig, env) -> MemoryDecisionNetwork:
    """A fresh network of the run's shape, with the weights of ``cfg.init`` when it names a
    checkpoint (ValueError when that checkpoint's network has another shape)."""
    net = MemoryDecisionNetwork(network_config(cfg, env))
    if cfg.init:
        source = load_network(cfg.init)
        if source.cfg != net.cfg:
            theirs, ours = dataclasses.asdict(source.cfg), dataclasses.asdict(net.cfg)
            diff = ", ".join(f"{k} {theirs[k]} (this run {ours[k]})"
                             for k in ours if theirs[k] != ours[k])  # fmt: skip
            raise ValueError(f"init checkpoint '{cfg.init}' has another network: {diff}")
        net.load_state_dict(source.state_dict())
    return net


def make_optimizer(cfg: A3CConfig, net: torch.nn.Module) -> torch.optim.Optimizer:
    if cfg.optimizer == "adam":
        return SharedAdam(net.parameters(), lr=cfg.lr)
    return SharedRMSprop(net.parameters(), lr=cfg.lr)


@dataclass
class Shared:
    """What the workers share: the global model, its optimiser, the counters, a stop flag."""

    net: MemoryDecisionNetwork
    optimizer: torch.optim.Optimizer
    frames: Any  # multiprocessing Value
    updates: Any
    stop: Any  # multiprocessing Event


def _work(rank: int, incarnation: int, core, cfg: A3CConfig, shared: Shared, out) -> None:
    """A worker process: pull, roll out, push, until the frames are done or it is told to stop."""
    enter_worker(core)
    torch.set_num_threads(1)
    from hpsp.training.a3c.worker import Worker

    net_cfg = shared.net.cfg
    worker = Worker(
        lambda: make_env(cfg),
        lambda: MemoryDecisionNetwork(net_cfg),
        seed=cfg.seed * 1000 + rank * 97 + incarnation,
        n_steps=cfg.n_steps,
        gamma=cfg.gamma,
        value_coef=cfg.value_coef,
        entropy_coef=cfg.entropy_coef,
        max_grad_norm=cfg.max_grad_norm,
        num_envs=cfg.envs_per_worker,
    )
    frame_skip = worker.frame_skip
    started = time.perf_counter()
    while not shared.stop.is_set() and shared.frames.value < cfg.frames:
        worker.pull(shared.net.state_dict())
        grads, stats = worker.rollout()
        skipped = grads[0] is None
        if not skipped:  # lock-free (Hogwild), as A3C: a worker killed mid-step blocks nobody
            for p, g in zip(shared.net.parameters(), grads, strict=True):
                p.grad = g
            shared.optimizer.step()
            with shared.updates.get_lock():
                shared.updates.value += 1
        with shared.frames.get_lock():
            shared.frames.value += stats.steps * frame_skip
            frames = shared.frames.value
        elapsed = time.perf_counter() - started
        summary = {"steps": stats.steps, "policy_loss": stats.loss.policy,
                   "value_loss": stats.loss.value, "entropy": stats.loss.entropy,
                   "grad_norm": stats.grad_norm}  # fmt: skip
        fps = stats.steps * frame_skip / max(elapsed, 1e-9)
        out.put(("update", rank, frames, fps, summary, skipped))
        started = time.perf_counter()
        for episode in stats.finished:
            out.put(("episode", rank, frames, episode))
    worker.close()


def _checkpoint(run: Path, shared: Shared, cfg: A3CConfig, restarts: int) -> None:
    latest = run / "latest.pt"
    if latest.exists():
        latest.replace(run / "previous.pt")
    # Read while workers may be stepping, as A3C's global model always is.
    save_weights(
        latest,
        shared.net,
        optimizer=shared.optimizer.state_dict(),
        frames=int(shared.frames.value),
        updates=int(shared.updates.value),
        restarts=restarts,
        config=cfg.as_dict(),
    )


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


class CsvLog:
    """A CSV file appended row by row (resumed runs append to the same file)."""

    def __init__(self, path: Path, fields: tuple[str, ...]):
        new = not path.exists()
        self.file = open(path, "a", newline="")  # noqa: SIM115  (closed by close())
        self.writer = csv.DictWriter(self.file, fieldnames=fields, extrasaction="ignore")
        if new:
            self.writer.writeheader()

    def write(self, row: dict) -> None:
        self.writer.writerow(row)
        self.file.flush()

    def close(self) -> None:
        self.file.close()


def train(cfg: A3CConfig, run: str | Path, resume: bool = False, progress: bool = True) -> dict:
    """Trains until ``cfg.frames``; returns the summary. ``resume`` continues the run's
    newest readable checkpoint (its config wins over ``cfg`` but for ``frames``)."""
    from tqdm import tqdm

    run = Path(run)
    run.mkdir(parents=True, exist_ok=True)
    payload = None
    if resume:
        payload, _ = load_training_checkpoint(run)
        cfg = A3CConfig(**(payload["config"] | {"frames": cfg.frames}))
    atomic_write_text(run / "config.json", json.dumps(cfg.as_dict(), indent=2) + "\n")
    env = make_env(cfg)
    net = initial_network(cfg, env)
    env.close()
    ctx = tmp.get_context("spawn")
    if payload is not None:
        net.load_state_dict(payload["model"])
    net.share_memory()
    optimizer = make_optimizer(cfg, net)
    if payload is not None:
        optimizer.load_state_dict(payload["optimizer"])
        if hasattr(optimizer, "share_memory"):
            optimizer.share_memory()
    shared = Shared(
        net,
        optimizer,
        ctx.Value("q", int(payload["frames"]) if payload else 0),
        ctx.Value("q", int(payload["updates"]) if payload else 0),
        ctx.Event(),
    )
    restarts = int(payload["restarts"]) if payload else 0
    out = ctx.Queue()
    cores = worker_cores(cfg.workers)
    incarnations = [0] * cfg.workers

    def start(rank: int):
        p = ctx.Process(
            target=_work, args=(rank, incarnations[rank], cores[rank], cfg, shared, out)
        )
        p.start()
        return p

    procs = [start(r) for r in range(cfg.workers)]
    updates_log = CsvLog(run / "updates.csv", UPDATE_FIELDS)
    episodes_log = CsvLog(run / "episodes.csv", EPISODE_FIELDS)
    bar = tqdm(total=cfg.frames, initial=shared.frames.value, unit="frame", disable=not progress)
    next_checkpoint = shared.frames.value + cfg.checkpoint_every_frames
    returns: list[float] = []
    skipped_total = 0
    try:
        while True:
            try:
                message = out.get(timeout=1.0)
            except queue_module.Empty:
                message = None
            if message is not None and message[0] == "update":
                _, rank, frames, fps, stats, skipped = message
                skipped_total += skipped
                if skipped:
                    log.warning("worker %d: a non-finite loss; the update was skipped", rank)
                updates_log.write(stats | {
                    "update": shared.updates.value, "frames": frames, "worker": rank,
                    "skipped": int(skipped), "fps": round(fps, 1), "restarts": restarts,
                })  # fmt: skip
                bar.update(max(0, min(frames, cfg.frames) - bar.n))
                if returns:
                    bar.set_postfix(ret=f"{sum(returns[-20:]) / len(returns[-20:]):.2f}")
            elif message is not None and message[0] == "episode":
                _, rank, frames, episode = message
                returns.append(float(episode["return"]))
                episodes_log.write({"frames": frames, "worker": rank} | episode)
            if shared.frames.value >= next_checkpoint:
                _checkpoint(run, shared, cfg, restarts)
                next_checkpoint += cfg.checkpoint_every_frames
            for rank, p in enumerate(procs):
                if not p.is_alive() and p.exitcode not in (0, None):
                    restarts += 1
                    incarnations[rank] += 1
                    log.warning("worker %d died (exit code %s); restarted", rank, p.exitcode)
                    procs[rank] = start(rank)
            if shared.frames.value >= cfg.frames and not any(p.is_alive() for p in procs):
                break
    except KeyboardInterrupt:
        log.warning("interrupted: writing a checkpoint")
    finally:
        shared.stop.set()
        for p in procs:
            p.join(timeout=30)
            if p.is_alive():
                p.terminate()
        bar.close()
        _checkpoint(run, shared, cfg, restarts)
        updates_log.close()
        episodes_log.close()
    recent = returns[-20:]
    return {
        "frames": int(shared.frames.value),
        "updates": int(shared.updates.value),
        "episodes": len(returns),
        "recent_return": sum(recent) / len(recent) if recent else math.nan,
        "restarts": restarts,
        "skipped_updates": skipped_total,
    }
