"""A3C training (paper Algorithm 2): worker processes around one shared global model.

Each worker (``worker.Worker``) pulls the global weights, runs n steps, and pushes its gradients
into the global model, which a shared-statistics optimiser steps without a lock (Hogwild, as
A3C does: a worker killed mid-update blocks nobody). The main process counts frames, writes the
logs and the checkpoints (``runfolder``: ``updates.csv``, ``episodes.csv``, TensorBoard under
``tb/``, ``latest.pt``, ``previous.pt``, and ``best.pt`` by evaluation return, sampled or
greedy), and restarts a worker that dies. ``resume`` continues from the newest readable
checkpoint. The run's environments and network are made by ``setup``.

The main process drives its workers through a ``WorkerPool``: ``LocalWorkers`` here, or
``ray_backend.RayWorkers`` (worker actors around a parameter-server actor); the logs,
checkpoints, evaluations and progress bar (``RunState``) are the same for both.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import logging
import math
import multiprocessing as mp
import queue as queue_module
import signal
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
import torch.multiprocessing as tmp

from hpsp.agents.mdsl.network import MemoryDecisionNetwork, NetworkConfig
from hpsp.training.a3c.config import (
    A3CConfig,
    kickstart_balanced_branches,
    kickstart_taught_branches,
    kickstart_weight,
    rollout_steps,
)
from hpsp.training.a3c.optim import SharedAdam, SharedRMSprop, warmup_lr
from hpsp.training.a3c.runfolder import (
    RunFolder,
    episode_fields,
    load_training_checkpoint,
    resumed_config,
    write_config,
)
from hpsp.training.a3c.setup import (
    NetworkSpec,
    evaluate,
    initial_network,
    local_network,
    make_env,
    network_config,
    run_envs,
    worker_seed,
)
from hpsp.training.a3c.worker import EpisodeReport, UpdateReport
from hpsp.training.workers import enter_worker, worker_cores

log = logging.getLogger(__name__)
RECENT = 100  # episodes in the "recent" figures of the progress bar and the summary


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
    stage: Any  # multiprocessing Value: the curriculum's stage the workers play


def env_maker(cfg: A3CConfig, stage: int | None) -> Callable[[], Any]:
    """What builds a worker's environments one after another: the k-th plays the k-th of the
    run's scenarios in turn, or the curriculum's ``stage``."""
    indices = itertools.count()
    return lambda: make_env(cfg, next(indices), stage)


def make_worker(cfg: A3CConfig, net_cfg: NetworkConfig, seed: int, rng: dict | None = None,
                stage: int = 0):  # fmt: skip
    """A run's worker unit (its environments and its copy of the network), continuing the
    random streams ``rng`` when given, in the curriculum's ``stage`` where the run has one; the
    same for a local process and a Ray actor."""
    from hpsp.training.a3c.worker import Worker

    stage = stage if cfg.curriculum else None
    worker = Worker(
        env_maker(cfg, stage),
        lambda: local_network(net_cfg, freeze_encoders=cfg.freeze_encoders),
        seed=seed,
        n_steps=rollout_steps(cfg),
        gamma=cfg.gamma,
        value_coef=cfg.value_coef,
        entropy_coef=cfg.entropy_coef,
        max_grad_norm=cfg.max_grad_norm,
        num_envs=cfg.envs_per_worker,
        teacher=cfg.kickstart_teacher,
        balanced=kickstart_balanced_branches(cfg),
        taught=kickstart_taught_branches(cfg),
        ppo=ppo_settings(cfg),
        stage=stage,
    )
    if rng is not None:
        worker.set_rng_state(rng)
    return worker


def ppo_settings(cfg: A3CConfig):
    """A PPO run's ``PPOSettings`` (None for A3C)."""
    from hpsp.training.a3c.worker import PPOSettings

    if cfg.algo != "ppo":
        return None
    return PPOSettings(cfg.epochs, cfg.minibatches, cfg.clip_ratio, cfg.gae_lambda,
                       cfg.value_clip)  # fmt: skip


def update_summary(stats) -> dict[str, float]:
    """A rollout's row of updates.csv (less the counters), from its ``RolloutStats``."""
    loss = stats.loss
    return {"steps": stats.steps, "policy_loss": loss.policy, "value_loss": loss.value,
            "entropy": loss.entropy, "grad_norm": stats.grad_norm, "kickstart": loss.kickstart,
            "clip_fraction": loss.clip_fraction, "approx_kl": loss.approx_kl,
            "gradients": stats.updates}  # fmt: skip


def _work(rank: int, seed: int, rng: dict | None, core, cfg: A3CConfig, shared: Shared, out):
    """A worker process: pull, roll out, push, until the frames are done or it is told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the main process's to handle
    enter_worker(core)
    torch.set_num_threads(1)
    worker = make_worker(cfg, shared.net.cfg, seed, rng, shared.stage.value)
    frame_skip = worker.frame_skip
    parent = mp.parent_process()
    started = time.perf_counter()

    def push(grads) -> None:  # lock-free (Hogwild), as A3C: a worker killed mid-step blocks nobody
        for p, g in zip(shared.net.parameters(), grads, strict=True):
            p.grad = g  # None for a frozen parameter: the optimiser leaves it alone
        for group in shared.optimizer.param_groups:  # this process's copy of the groups
            group["lr"] = warmup_lr(cfg.lr, shared.updates.value, cfg.lr_warmup_updates)
        shared.optimizer.step()
        with shared.updates.get_lock():
            shared.updates.value += 1

    # A worker whose main process died (killed, out of memory) stops instead of training on.
    while not shared.stop.is_set() and shared.frames.value < cfg.frames and parent.is_alive():
        if worker.stage is not None and worker.stage != shared.stage.value:
            stage = shared.stage.value
            worker.enter_stage(stage, env_maker(cfg, stage))
        worker.pull(shared.net.state_dict())
        worker.kickstart_weight = kickstart_weight(cfg, shared.frames.value)
        stats = worker.learn(push, shared.net.state_dict)
        with shared.frames.get_lock():
            shared.frames.value += stats.steps * frame_skip
            frames = shared.frames.value
        elapsed = time.perf_counter() - started
        fps = stats.steps * frame_skip / max(elapsed, 1e-9)
        report = UpdateReport(rank, frames, fps, update_summary(stats), stats.skipped,
                              worker.rng_state())  # fmt: skip
        out.put(report)
        started = time.perf_counter()
        for episode in stats.finished:
            out.put(EpisodeReport(rank, frames, episode))
    worker.close()


class RunState:
    """The main process's view of a run, whichever backend runs its workers: the counters it
    restores, recent episodes, the logs and checkpoints (its ``RunFolder``), the progress bar,
    and when to checkpoint and evaluate."""

    def __init__(
        self,
        run: Path,
        cfg: A3CConfig,
        payload: dict | None,
        fields: tuple[str, ...],
        progress: bool = False,
    ):
        from hpsp.training.progress import progress_bar

        self.run, self.cfg = run, cfg
        payload = payload or {}
        self.restarts = int(payload.get("restarts", 0))
        self.incarnations = list(payload.get("incarnations", [0] * cfg.workers))
        self.incarnations += [0] * (cfg.workers - len(self.incarnations))
        self.rng = list(payload.get("rng", {}).get("workers", [None] * cfg.workers))
        self.rng += [None] * (cfg.workers - len(self.rng))
        self.best = float(payload.get("best_eval_return", -math.inf))
        self.frames0 = int(payload.get("frames", 0))
        self.updates0 = int(payload.get("updates", 0))
        self.seconds0 = float(payload.get("seconds", 0.0))  # wall time trained before
        self.promotion = None
        if cfg.curriculum:
            from hpsp.training.a3c.curriculum import Promotion, load_curriculum

            self.promotion = Promotion(load_curriculum(cfg.curriculum), payload.get("stage", 0))
        self.folder = RunFolder(run, fields)
        self.returns: deque[float] = deque(maxlen=RECENT)
        self.kills: deque[float] = deque(maxlen=RECENT)
        self.first: list[tuple[float, float]] = []  # this session's first episodes
        self.episodes = 0
        self.skipped = 0
        self.started = time.perf_counter()
        self.bar = progress_bar(
            total=cfg.frames, initial=self.frames0, unit="frame", progress=progress
        )
        self.next_checkpoint = self.frames0 + cfg.checkpoint_every_frames
        self.next_eval = self.frames0 + cfg.eval_every_frames
        self.next_keep = _next_multiple(self.frames0, cfg.keep_every_frames)

    def wall_s(self) -> float:
        """The run's wall time so far, the sessions it was resumed from counted (the logs'
        wall_s: learning per CPU-hour is read there)."""
        return self.seconds0 + time.perf_counter() - self.started

    def seed(self, rank: int) -> int:
        """The seed of worker ``rank``'s current incarnation."""
        return worker_seed(self.cfg.seed, rank, self.incarnations[rank])

    def restarted(self, rank: int, why: str) -> None:
        """Counts worker ``rank``'s restart; its next incarnation draws a seed of its own."""
        self.restarts += 1
        self.incarnations[rank] += 1
        log.warning("worker %d died (%s); restarted", rank, why)

    def receive(self, message: UpdateReport | EpisodeReport) -> None:
        """Logs a worker's report."""
        if isinstance(message, UpdateReport):
            m = message
            self.rng[m.rank] = m.rng
            self.update(m.rank, m.frames, m.fps, m.stats, m.skipped, m.updates)
            frames = m.frames
            self.bar.update(max(0, min(frames, self.cfg.frames) - self.bar.n))
            rate = (frames - self.frames0) / max(time.perf_counter() - self.started, 1e-9)
            postfix = {"fps": f"{rate:,.0f}"}
            if self.returns:
                postfix |= {"ret": f"{np.mean(self.returns):.2f}",
                            "kills": f"{np.mean(self.kills):.2f}"}  # fmt: skip
            self.bar.set_postfix(postfix, refresh=False)
        else:
            self.episode(message.rank, message.frames, message.episode)

    def update(self, rank: int, frames: int, fps: float, stats: dict, skipped: int, updates: int):
        self.skipped += skipped
        if skipped:
            log.warning("worker %d: a non-finite loss; %d of its gradients withheld", rank,
                        skipped)  # fmt: skip
        self.folder.updates_log.write(stats | {
            "update": updates, "frames": frames, "worker": rank, "skipped": int(skipped),
            "fps": round(fps, 1), "restarts": self.restarts, "wall_s": round(self.wall_s(), 2),
        })  # fmt: skip
        for key in ("policy_loss", "value_loss", "entropy", "grad_norm"):
            if stats["gradients"]:
                self.folder.tb.add_scalar(f"update/{key}", stats[key], frames)
        self.folder.tb.add_scalar("update/worker_fps", fps, frames)
        self.folder.tb.add_scalar("update/restarts", self.restarts, frames)

    def episode(self, rank: int, frames: int, episode: dict) -> None:
        self.episodes += 1
        ret, kills = float(episode["return"]), float(episode.get("kills", 0))
        self.returns.append(ret)
        self.kills.append(kills)
        if len(self.first) < RECENT:
            self.first.append((ret, kills))
        if self.promotion is not None and self.promotion.episode(int(episode["stage"]), kills):
            stage = self.promotion.stage
            scenario = self.promotion.curriculum.stages[stage].scenario
            log.warning("curriculum: stage %d (%s) from %d frames on", stage, scenario, frames)
            self.folder.tb.add_scalar("curriculum/stage", stage, frames)
        self.folder.episodes_log.write(
            {"frames": frames, "worker": rank, "wall_s": round(self.wall_s(), 2)} | episode
        )
        for key, value in episode.items():
            if key in ("return", "length", "kills", "deaths", "hits", "shots") or key.startswith(
                "reward_"
            ):
                self.folder.tb.add_scalar(f"episode/{key}", float(value), frames)

    @property
    def stage(self) -> int:
        """The curriculum's stage the workers are to play (0 without one)."""
        return 0 if self.promotion is None else self.promotion.stage

    def on_schedule(self, pool: WorkerPool) -> None:
        """Moves the workers on to the curriculum's stage; checkpoints and evaluates when the
        frames say it is time."""
        pool.set_stage(self.stage)
        frames, _ = pool.counters()
        if frames >= self.next_checkpoint:
            self.checkpoint(pool.snapshot())
            self.next_checkpoint += self.cfg.checkpoint_every_frames
        if self.cfg.keep_every_frames and frames >= self.next_keep:
            snapshot = pool.snapshot()
            self.folder.keep(snapshot.net, snapshot.frames)
            self.next_keep = _next_multiple(frames, self.cfg.keep_every_frames)
        if self.cfg.eval_episodes and frames >= self.next_eval:
            self.evaluate(pool.snapshot())
            self.next_eval += self.cfg.eval_every_frames

    def checkpoint(self, snapshot: Snapshot) -> None:
        self.folder.checkpoint(
            snapshot.net,
            optimizer=snapshot.optimizer,
            frames=snapshot.frames,
            updates=snapshot.updates,
            restarts=self.restarts,
            incarnations=list(self.incarnations),
            rng={"main": torch.get_rng_state(), "workers": [_plain(r) for r in self.rng]},
            best_eval_return=self.best,
            seconds=self.wall_s(),
            stage=self.stage,
            config=self.cfg.as_dict(),
        )

    def evaluate(self, snapshot: Snapshot) -> dict[str, float]:
        figures = evaluate(snapshot.net, self.cfg, self.cfg.eval_episodes)
        frames = snapshot.frames
        self.folder.tb.add_scalar("eval/return", figures["return"], frames)
        self.folder.tb.add_scalar("eval/kills", figures["kills"], frames)
        if figures["return"] > self.best:
            self.best = figures["return"]
            self.folder.best(snapshot.net, frames=frames, eval=figures)
        return figures

    def summary(self, frames: int, updates: int, final: dict, interrupted: bool) -> dict:
        elapsed = time.perf_counter() - self.started
        first = np.array(self.first).reshape(-1, 2)
        return {
            "frames": frames,
            "updates": updates,
            "episodes": self.episodes,
            "seconds": elapsed,
            "fps": (frames - self.frames0) / max(elapsed, 1e-9),
            "first_return": float(first[:, 0].mean()) if len(first) else math.nan,
            "first_kills": float(first[:, 1].mean()) if len(first) else math.nan,
            "recent_return": float(np.mean(self.returns)) if self.returns else math.nan,
            "recent_kills": float(np.mean(self.kills)) if self.kills else math.nan,
            "eval_return": final.get("return", math.nan),
            "eval_kills": final.get("kills", math.nan),
            "eval_mode": self.cfg.eval_mode,
            "best_eval_return": self.best,
            "restarts": self.restarts,
            "skipped_updates": self.skipped,
            "interrupted": interrupted,
        }

    def close(self) -> None:
        self.bar.close()
        self.folder.close()


@dataclass
class Snapshot:
    """The global model as a checkpoint or an evaluation reads it."""

    net: MemoryDecisionNetwork
    optimizer: dict
    frames: int
    updates: int


class WorkerPool(Protocol):
    """The workers of a run and its global model, however they run (``LocalWorkers`` here,
    ``ray_backend.RayWorkers`` on a Ray cluster); ``train`` drives either the same way."""

    def receive(self, timeout_s: float) -> list[tuple]:
        """The workers' next messages (``RunState.receive``), waiting up to ``timeout_s``."""

    def counters(self) -> tuple[int, int]:
        """The global frames and updates."""

    def replace_dead(self) -> None:
        """Restarts each worker that died, counted in the RunState."""

    def finished(self) -> bool:
        """The frames are done and every worker has stopped."""

    def set_stage(self, stage: int) -> None:
        """The curriculum's stage each worker plays from its next rollout on."""

    def stop(self) -> None:
        """Tells the workers to stop after their rollout."""

    def running(self) -> bool:
        """A worker is still at work."""

    def terminate(self) -> None:
        """Ends the workers still at work."""

    def snapshot(self) -> Snapshot:
        """The global model, its optimiser's state and the counters."""

    def close(self) -> None:
        """Frees what the pool holds besides its workers."""


def _next_multiple(frames: int, every: int) -> int:
    """The first multiple of ``every`` above ``frames`` (0 for ``every`` 0): snapshots fall on
    multiples of their interval, in a resumed run too, one however many a step carries past."""
    return (frames // every + 1) * every if every else 0


class LocalWorkers:
    """Worker processes on this machine, one core each, around a global model and optimiser
    in shared memory (Hogwild)."""

    def __init__(self, cfg: A3CConfig, net, optimizer, state: RunState):
        net.share_memory()
        if hasattr(optimizer, "share_memory"):  # a loaded state replaced the shared tensors
            optimizer.share_memory()
        self.cfg, self.state = cfg, state
        self.ctx = tmp.get_context("spawn")
        self.shared = Shared(
            net,
            optimizer,
            self.ctx.Value("q", state.frames0),
            self.ctx.Value("q", state.updates0),
            self.ctx.Event(),
            self.ctx.Value("i", state.stage),
        )
        self.out = self.ctx.Queue()
        self.cores = worker_cores(cfg.workers)
        self.procs = [self._start(r, state.rng[r]) for r in range(cfg.workers)]

    def _start(self, rank: int, rng: dict | None = None):
        args = (rank, self.state.seed(rank), rng, self.cores[rank], self.cfg, self.shared, self.out)
        p = self.ctx.Process(target=_work, args=args)
        p.start()
        return p

    def receive(self, timeout_s: float) -> list[UpdateReport | EpisodeReport]:
        try:
            message = self.out.get(timeout=timeout_s)
        except queue_module.Empty:
            return []
        if isinstance(message, UpdateReport):
            message = dataclasses.replace(message, updates=self.shared.updates.value)
        return [message]

    def counters(self) -> tuple[int, int]:
        return int(self.shared.frames.value), int(self.shared.updates.value)

    def replace_dead(self) -> None:
        for rank, p in enumerate(self.procs):
            if not p.is_alive() and p.exitcode not in (0, None):
                self.state.restarted(rank, f"exit code {p.exitcode}")
                self.procs[rank] = self._start(rank)

    def finished(self) -> bool:
        return self.shared.frames.value >= self.cfg.frames and not self.running()

    def stop(self) -> None:
        self.shared.stop.set()

    def set_stage(self, stage: int) -> None:
        self.shared.stage.value = stage

    def running(self) -> bool:
        return any(p.is_alive() for p in self.procs)

    def terminate(self) -> None:
        for p in self.procs:
            if p.is_alive():
                p.terminate()
            p.join()

    def snapshot(self) -> Snapshot:
        # Read while workers may be stepping, as A3C's global model always is.
        frames, updates = self.counters()
        return Snapshot(self.shared.net, self.shared.optimizer.state_dict(), frames, updates)

    def close(self) -> None:
        pass


def _plain(rng: dict | None) -> dict | None:
    """A worker's rng state as a checkpoint keeps it (a tensor where it came as an array)."""
    return None if rng is None else rng | {"actions": torch.as_tensor(rng["actions"])}


class _StopSignals:
    """SIGINT (Ctrl-C) and SIGTERM (a scheduler's or a plain kill's stop) while a run is driven:
    the first asks the driver to stop at its next turn, so that a stop never lands inside a
    message half read (a rollout the parameter server counted but the logs lost); a second
    raises KeyboardInterrupt at once. Background jobs of a non-interactive shell ignore SIGINT,
    so SIGTERM is their only clean stop, and an ignored SIGINT stays ignored."""

    def __init__(self) -> None:
        self.requested = False
        self.previous = {signal.SIGTERM: signal.signal(signal.SIGTERM, self._handle)}
        if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
            self.previous[signal.SIGINT] = signal.signal(signal.SIGINT, self._handle)

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def restore(self) -> None:
        for signum, handler in self.previous.items():
            signal.signal(signum, handler)


def check_run(
    cfg: A3CConfig, run: str | Path, resume: bool = False, keep_frames: bool = False
) -> A3CConfig:
    """The config a run in folder ``run`` trains with, every input checked before any process
    starts: a mix whose spaces differ, an init checkpoint or encoders that do not fit, a
    folder that cannot be written, holds another run or (``resume``) has no checkpoint.
    Resumed, the run's own config goes on, with ``cfg``'s frames (``keep_frames``: its own,
    for a command line that gave none).

    Raises:
        SpecError: naming the field (``mix``, ``init``, ``encoders``), ``out`` (the folder)
            or ``resume``.
    """
    from hpsp.training.specs import SpecError, output_folder, refuse

    if cfg.mix and not resume:
        with refuse("mix", ValueError), run_envs(cfg):
            pass
    if not resume and (cfg.init or cfg.encoders):
        env, spec = make_env(cfg), NetworkSpec.of(cfg)
        try:  # each checked alone, so that the error names its field
            with refuse("init", ValueError):
                initial_network(dataclasses.replace(spec, encoders=""), env)
            with refuse("encoders", ValueError):
                initial_network(dataclasses.replace(spec, init=""), env)
        finally:
            env.close()
    run = output_folder(Path(run))
    if resume:
        with refuse("resume", ValueError):
            payload, _ = load_training_checkpoint(run)
        return resumed_config(payload, None if keep_frames else cfg.frames)
    if (run / "latest.pt").exists():
        raise SpecError("out", f"'{run}' already holds a run: resume it or give another folder")
    return cfg


def train(
    cfg: A3CConfig,
    run: str | Path,
    resume: bool = False,
    progress: bool = True,
    pool: Callable[[A3CConfig, MemoryDecisionNetwork, Any, RunState], WorkerPool] = LocalWorkers,
) -> dict:
    """Trains until ``cfg.frames``; returns the summary. ``resume`` continues the run's
    newest readable checkpoint (its config wins over ``cfg`` but for ``frames``).

    ``pool`` makes the workers from the config, the global model, its optimiser and the run
    state: local processes by default; ``ray_backend.train`` passes Ray actors. The run folder
    is the same either way, and a run may resume on the other backend.
    """
    run = Path(run)
    run.mkdir(parents=True, exist_ok=True)
    payload = None
    if resume:
        payload, _ = load_training_checkpoint(run)
        cfg = resumed_config(payload, cfg.frames)
        torch.set_rng_state(payload["rng"]["main"])
    else:
        torch.manual_seed(cfg.seed)  # the fresh weights follow the run's seed
    with run_envs(cfg) as envs:  # a mix refused before anything is written
        write_config(run, cfg)
        env, spec = envs[0], NetworkSpec.of(cfg)
        net = (
            initial_network(spec, env)
            if payload is None
            else local_network(network_config(spec, env), freeze_encoders=cfg.freeze_encoders)
        )
        fields = episode_fields(envs, curriculum=bool(cfg.curriculum))
    if payload is not None:
        net.load_state_dict(payload["model"])
    optimizer = make_optimizer(cfg, net)
    if payload is not None:
        optimizer.load_state_dict(payload["optimizer"])
    state = RunState(run, cfg, payload, fields, progress)
    try:
        workers = pool(cfg, net, optimizer, state)
    except BaseException:
        state.close()
        raise
    state.started = time.perf_counter()  # the run's clock starts once its workers are started
    return _drive(cfg, workers, state)


def _drive(cfg: A3CConfig, pool: WorkerPool, state: RunState) -> dict:
    """Logs the workers' messages, checkpoints, evaluates and restarts the dead until the
    frames are done or the run is stopped; then the final evaluation and checkpoint."""
    interrupted = finished = False
    final: dict[str, float] = {}
    stop = _StopSignals()
    try:
        while not stop.requested:
            for message in pool.receive(timeout_s=1.0):
                state.receive(message)
            state.on_schedule(pool)
            pool.replace_dead()
            if pool.finished() or 0 < cfg.wall_time_s <= state.wall_s():
                finished = True
                break
        interrupted = not finished
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if interrupted:
            log.warning("interrupted: writing a checkpoint")
        pool.stop()
        # A worker ends only once what it sent is read: read on while they finish, and then
        # what is still queued (a worker that has ended may have left messages in the pipe).
        stop.requested = True  # from here a signal (a second Ctrl-C) stops them at once
        deadline = time.monotonic() + 60
        try:
            with contextlib.suppress(KeyboardInterrupt):
                while time.monotonic() < deadline:
                    messages = pool.receive(timeout_s=0.2)
                    for message in messages:
                        state.receive(message)
                    if not messages and not pool.running():
                        break
        finally:
            stop.restore()
        pool.terminate()
        state.bar.close()
        try:
            snapshot = pool.snapshot()
            if finished and cfg.eval_episodes:
                final = state.evaluate(snapshot)
            state.checkpoint(snapshot)
        finally:
            pool.close()
            state.close()
    # The checkpoint's counters: a Ray worker stopped in the middle of its call may have pushed
    # a rollout whose reply the driver never read.
    return state.summary(snapshot.frames, snapshot.updates, final, interrupted)
