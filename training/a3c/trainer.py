"""A3C training (paper Algorithm 2): worker processes around one shared global model.

Each worker (``worker.Worker``) pulls the global weights, runs n steps, and pushes its gradients
into the global model, which a shared-statistics optimiser steps without a lock (Hogwild, as
A3C does: a worker killed mid-update blocks nobody). The main process counts frames, writes the
logs (``updates.csv``, ``episodes.csv``, TensorBoard under ``tb/``) and the checkpoints
(``latest.pt``, ``previous.pt``, and ``best.pt`` by greedy evaluation return), and restarts a
worker that dies. ``resume`` continues from the newest readable checkpoint.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import logging
import math
import multiprocessing as mp
import queue as queue_module
import signal
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.multiprocessing as tmp

from hpsp.agents.mdsl.network import MemoryDecisionNetwork, NetworkConfig
from hpsp.agents.mdsl.policy import CHECKPOINT_FORMAT, load_network, save_weights
from hpsp.platform.fileio import atomic_write_text
from hpsp.training.a3c.config import A3CConfig
from hpsp.training.a3c.optim import SharedAdam, SharedRMSprop, warmup_lr
from hpsp.training.workers import enter_worker, worker_cores

log = logging.getLogger(__name__)
UPDATE_FIELDS = ("update", "frames", "worker", "steps", "policy_loss", "value_loss", "entropy",
                 "grad_norm", "skipped", "fps", "restarts")  # fmt: skip
EPISODE_FIELDS = ("frames", "worker", "seed", "return", "length", "outcome", "kills", "deaths",
                  "hits", "shots", "task_time_s")  # fmt: skip
# Greedy evaluation episodes for best.pt are seeded here; training episodes draw theirs at random.
EVAL_SEED = 2_000_000_000
RECENT = 100  # episodes in the "recent" figures of the progress bar and the summary


def make_env(cfg: A3CConfig):
    from hpsp.platform.env.gym_env import HpspEnv

    return HpspEnv(cfg.scenario, render=cfg.render, audio=cfg.use_audio)


def episode_fields(env) -> tuple[str, ...]:
    """episodes.csv's columns: the fixed ones, then each reward term the scenario weighs."""
    weights = env.scenario.rewards
    terms = [f"reward_{k}" for k, w in dataclasses.asdict(weights).items() if w]
    return EPISODE_FIELDS + tuple(terms)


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


def encoders_file(cfg: A3CConfig) -> Path:
    path = Path(cfg.encoders)
    return path / "encoders.pt" if path.is_dir() else path


def initial_network(cfg: A3CConfig, env) -> MemoryDecisionNetwork:
    """A fresh network of the run's shape, with the weights of ``cfg.init`` when it names a
    checkpoint, then the pretrained encoders of ``cfg.encoders`` (ValueError when either was
    made for another shape)."""
    from hpsp.agents.mdsl.autoencoder import freeze_encoders, load_encoders

    net = MemoryDecisionNetwork(network_config(cfg, env))
    if cfg.init:
        source = load_network(cfg.init)
        if source.cfg != net.cfg:
            theirs, ours = dataclasses.asdict(source.cfg), dataclasses.asdict(net.cfg)
            diff = ", ".join(f"{k} {theirs[k]} (this run {ours[k]})"
                             for k in ours if theirs[k] != ours[k])  # fmt: skip
            raise ValueError(f"init checkpoint '{cfg.init}' has another network: {diff}")
        net.load_state_dict(source.state_dict())
    if cfg.encoders:
        load_encoders(net, encoders_file(cfg))
    return freeze_encoders(net) if cfg.freeze_encoders else net


def local_network(cfg: A3CConfig, net_cfg: NetworkConfig) -> MemoryDecisionNetwork:
    """A worker's copy: the global model's shape, its encoders frozen when the run's are (a
    pulled state dict does not carry ``requires_grad``)."""
    from hpsp.agents.mdsl.autoencoder import freeze_encoders

    net = MemoryDecisionNetwork(net_cfg)
    return freeze_encoders(net) if cfg.freeze_encoders else net


def make_optimizer(cfg: A3CConfig, net: torch.nn.Module) -> torch.optim.Optimizer:
    if cfg.optimizer == "adam":
        return SharedAdam(net.parameters(), lr=cfg.lr)
    return SharedRMSprop(net.parameters(), lr=cfg.lr)


def worker_seed(seed: int, rank: int, incarnation: int) -> int:
    """The seed of a worker's ``incarnation``-th process: apart for every rank and restart."""
    return int(np.random.SeedSequence([seed, rank, incarnation]).generate_state(1)[0])


@dataclass
class Shared:
    """What the workers share: the global model, its optimiser, the counters, a stop flag."""

    net: MemoryDecisionNetwork
    optimizer: torch.optim.Optimizer
    frames: Any  # multiprocessing Value
    updates: Any
    stop: Any  # multiprocessing Event


def _work(rank: int, seed: int, rng: dict | None, core, cfg: A3CConfig, shared: Shared, out):
    """A worker process: pull, roll out, push, until the frames are done or it is told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process's to handle
    enter_worker(core)
    torch.set_num_threads(1)
    from hpsp.training.a3c.worker import Worker

    net_cfg = shared.net.cfg
    worker = Worker(
        lambda: make_env(cfg),
        lambda: local_network(cfg, net_cfg),
        seed=seed,
        n_steps=cfg.n_steps,
        gamma=cfg.gamma,
        value_coef=cfg.value_coef,
        entropy_coef=cfg.entropy_coef,
        max_grad_norm=cfg.max_grad_norm,
        num_envs=cfg.envs_per_worker,
    )
    if rng is not None:
        worker.set_rng_state(rng)
    frame_skip = worker.frame_skip
    parent = mp.parent_process()
    started = time.perf_counter()
    # A worker whose main process died (killed, out of memory) stops instead of training on.
    while not shared.stop.is_set() and shared.frames.value < cfg.frames and parent.is_alive():
        worker.pull(shared.net.state_dict())
        grads, stats = worker.rollout()
        skipped = all(g is None for g in grads)  # a non-finite loss (frozen encoders: some)
        if not skipped:  # lock-free (Hogwild), as A3C: a worker killed mid-step blocks nobody
            for p, g in zip(shared.net.parameters(), grads, strict=True):
                p.grad = g  # None for a frozen parameter: the optimiser leaves it alone
            for group in shared.optimizer.param_groups:  # this process's copy of the groups
                group["lr"] = warmup_lr(cfg.lr, shared.updates.value, cfg.lr_warmup_updates)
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
        out.put(("update", rank, frames, fps, summary, skipped, worker.rng_state()))
        started = time.perf_counter()
        for episode in stats.finished:
            out.put(("episode", rank, frames, episode))
    worker.close()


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


def evaluate(net: MemoryDecisionNetwork, cfg: A3CConfig, episodes: int) -> dict[str, float]:
    """Mean return and kills of ``episodes`` greedy episodes on the evaluation seeds."""
    from hpsp.agents.mdsl.policy import MemoryPolicy, NetworkActor

    local = MemoryDecisionNetwork(net.cfg)
    local.load_state_dict(net.state_dict())
    policy = MemoryPolicy(NetworkActor(local.eval(), "greedy"))
    env = make_env(cfg)
    returns, kills = [], []
    try:
        for k in range(episodes):
            obs, _ = env.reset(seed=EVAL_SEED + k)
            policy.reset(EVAL_SEED + k)
            total, done, info = 0.0, False, {}
            while not done:
                obs, reward, term, trunc, info = env.step(policy.act(obs))
                total += float(reward)
                done = term or trunc
                if info.get("died") or info.get("respawned"):
                    policy.forget()
            returns.append(total)
            kills.append(float(info.get("metrics", {}).get("kills", 0)))
    finally:
        env.close()
    return {"return": float(np.mean(returns)), "kills": float(np.mean(kills))}


class RunState:
    """The main process's view of a run: counters it restores, recent episodes, the logs."""

    def __init__(self, run: Path, cfg: A3CConfig, payload: dict | None, fields: tuple[str, ...]):
        from tensorboardX import SummaryWriter

        self.run, self.cfg = run, cfg
        payload = payload or {}
        self.restarts = int(payload.get("restarts", 0))
        self.incarnations = list(payload.get("incarnations", [0] * cfg.workers))
        self.incarnations += [0] * (cfg.workers - len(self.incarnations))
        self.rng = list(payload.get("rng", {}).get("workers", [None] * cfg.workers))
        self.rng += [None] * (cfg.workers - len(self.rng))
        self.best = float(payload.get("best_eval_return", -math.inf))
        self.updates_log = CsvLog(run / "updates.csv", UPDATE_FIELDS)
        self.episodes_log = CsvLog(run / "episodes.csv", fields)
        self.tb = SummaryWriter(str(run / "tb"))
        self.returns: deque[float] = deque(maxlen=RECENT)
        self.kills: deque[float] = deque(maxlen=RECENT)
        self.first: list[tuple[float, float]] = []  # this session's first episodes
        self.episodes = 0
        self.skipped = 0

    def update(self, rank: int, frames: int, fps: float, stats: dict, skipped: bool, updates: int):
        self.skipped += skipped
        if skipped:
            log.warning("worker %d: a non-finite loss; the update was skipped", rank)
        self.updates_log.write(stats | {
            "update": updates, "frames": frames, "worker": rank, "skipped": int(skipped),
            "fps": round(fps, 1), "restarts": self.restarts,
        })  # fmt: skip
        for key in ("policy_loss", "value_loss", "entropy", "grad_norm"):
            if not skipped:
                self.tb.add_scalar(f"update/{key}", stats[key], frames)
        self.tb.add_scalar("update/worker_fps", fps, frames)
        self.tb.add_scalar("update/restarts", self.restarts, frames)

    def episode(self, rank: int, frames: int, episode: dict) -> None:
        self.episodes += 1
        ret, kills = float(episode["return"]), float(episode.get("kills", 0))
        self.returns.append(ret)
        self.kills.append(kills)
        if len(self.first) < RECENT:
            self.first.append((ret, kills))
        self.episodes_log.write({"frames": frames, "worker": rank} | episode)
        for key, value in episode.items():
            if key in ("return", "length", "kills", "deaths", "hits", "shots") or key.startswith(
                "reward_"
            ):
                self.tb.add_scalar(f"episode/{key}", float(value), frames)

    def close(self) -> None:
        self.updates_log.close()
        self.episodes_log.close()
        self.tb.close()


def _checkpoint(state: RunState, shared: Shared) -> None:
    run = state.run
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
        restarts=state.restarts,
        incarnations=list(state.incarnations),
        rng={"main": torch.get_rng_state(), "workers": [_plain(r) for r in state.rng]},
        best_eval_return=state.best,
        config=state.cfg.as_dict(),
    )


def _plain(rng: dict | None) -> dict | None:
    """A worker's rng state as a checkpoint keeps it (a tensor where it came as an array)."""
    return None if rng is None else rng | {"actions": torch.as_tensor(rng["actions"])}


def _evaluate(state: RunState, shared: Shared) -> dict[str, float]:
    figures = evaluate(shared.net, state.cfg, state.cfg.eval_episodes)
    frames = int(shared.frames.value)
    state.tb.add_scalar("eval/return", figures["return"], frames)
    state.tb.add_scalar("eval/kills", figures["kills"], frames)
    if figures["return"] > state.best:
        state.best = figures["return"]
        save_weights(state.run / "best.pt", shared.net, frames=frames, eval=figures)
    return figures


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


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
        torch.set_rng_state(payload["rng"]["main"])
    atomic_write_text(run / "config.json", json.dumps(cfg.as_dict(), indent=2) + "\n")
    env = make_env(cfg)
    net = (
        initial_network(cfg, env)
        if payload is None
        else local_network(cfg, network_config(cfg, env))
    )
    fields = episode_fields(env)
    env.close()
    if payload is not None:
        net.load_state_dict(payload["model"])
    net.share_memory()
    optimizer = make_optimizer(cfg, net)
    if payload is not None:
        optimizer.load_state_dict(payload["optimizer"])
        if hasattr(optimizer, "share_memory"):
            optimizer.share_memory()
    ctx = tmp.get_context("spawn")
    shared = Shared(
        net,
        optimizer,
        ctx.Value("q", int(payload["frames"]) if payload else 0),
        ctx.Value("q", int(payload["updates"]) if payload else 0),
        ctx.Event(),
    )
    state = RunState(run, cfg, payload, fields)
    out = ctx.Queue()
    cores = worker_cores(cfg.workers)

    def start(rank: int, rng: dict | None = None):
        seed = worker_seed(cfg.seed, rank, state.incarnations[rank])
        p = ctx.Process(target=_work, args=(rank, seed, rng, cores[rank], cfg, shared, out))
        p.start()
        return p

    procs = [start(r, state.rng[r]) for r in range(cfg.workers)]
    frames0, started = shared.frames.value, time.perf_counter()
    bar = tqdm(total=cfg.frames, initial=frames0, unit="frame", disable=not progress)
    next_checkpoint = frames0 + cfg.checkpoint_every_frames
    next_eval = frames0 + cfg.eval_every_frames
    interrupted = finished = False
    final: dict[str, float] = {}

    def receive(timeout: float) -> None:
        """Logs the next message from a worker, if one comes within ``timeout`` seconds."""
        try:
            message = out.get(timeout=timeout)
        except queue_module.Empty:
            return
        if message[0] == "update":
            _, rank, frames, fps, stats, skipped, rng = message
            state.rng[rank] = rng
            state.update(rank, frames, fps, stats, skipped, shared.updates.value)
            bar.update(max(0, min(frames, cfg.frames) - bar.n))
            rate = (frames - frames0) / max(time.perf_counter() - started, 1e-9)
            postfix = {"fps": f"{rate:,.0f}"}
            if state.returns:
                postfix |= {"ret": f"{np.mean(state.returns):.2f}",
                            "kills": f"{np.mean(state.kills):.2f}"}  # fmt: skip
            bar.set_postfix(postfix)
        else:
            _, rank, frames, episode = message
            state.episode(rank, frames, episode)

    # SIGTERM (a scheduler's or a plain kill's stop) stops the run as Ctrl-C does; background
    # jobs of a non-interactive shell ignore SIGINT, so it is their only clean stop.
    previous_sigterm = signal.signal(signal.SIGTERM, _interrupt)
    try:
        while True:
            receive(timeout=1.0)
            if shared.frames.value >= next_checkpoint:
                _checkpoint(state, shared)
                next_checkpoint += cfg.checkpoint_every_frames
            if cfg.eval_episodes and shared.frames.value >= next_eval:
                _evaluate(state, shared)
                next_eval += cfg.eval_every_frames
            for rank, p in enumerate(procs):
                if not p.is_alive() and p.exitcode not in (0, None):
                    state.restarts += 1
                    state.incarnations[rank] += 1
                    log.warning("worker %d died (exit code %s); restarted", rank, p.exitcode)
                    procs[rank] = start(rank)
            if shared.frames.value >= cfg.frames and not any(p.is_alive() for p in procs):
                finished = True
                break
    except KeyboardInterrupt:
        interrupted = True
        log.warning("interrupted: writing a checkpoint")
    finally:
        signal.signal(signal.SIGTERM, previous_sigterm)
        shared.stop.set()
        # A worker ends only once what it queued is read: read on while they finish.
        deadline = time.monotonic() + 60
        with contextlib.suppress(KeyboardInterrupt):  # a second Ctrl-C: stop them now
            while any(p.is_alive() for p in procs) and time.monotonic() < deadline:
                receive(timeout=0.2)
        for p in procs:
            if p.is_alive():
                p.terminate()
            p.join()
        bar.close()
        try:
            if finished and cfg.eval_episodes:
                final = _evaluate(state, shared)
            _checkpoint(state, shared)
        finally:
            state.close()
    elapsed = time.perf_counter() - started
    first = np.array(state.first).reshape(-1, 2)
    return {
        "frames": int(shared.frames.value),
        "updates": int(shared.updates.value),
        "episodes": state.episodes,
        "seconds": elapsed,
        "fps": (shared.frames.value - frames0) / max(elapsed, 1e-9),
        "first_return": float(first[:, 0].mean()) if len(first) else math.nan,
        "first_kills": float(first[:, 1].mean()) if len(first) else math.nan,
        "recent_return": float(np.mean(state.returns)) if state.returns else math.nan,
        "recent_kills": float(np.mean(state.kills)) if state.kills else math.nan,
        "eval_return": final.get("return", math.nan),
        "eval_kills": final.get("kills", math.nan),
        "best_eval_return": state.best,
        "restarts": state.restarts,
        "skipped_updates": state.skipped,
        "interrupted": interrupted,
    }
