"""A3C on a Ray cluster: the same worker unit as actors around a parameter-server actor.

``ParameterServer`` holds the global model and its optimiser: it serves the weights and applies
each pushed gradient as it comes (one at a time: an actor runs one call at a time), and keeps
the frame and update counters. Each ``WorkerActor`` (one CPU, pinned where its node has a core
for every worker) wraps ``worker.Worker``: pull, roll out, push, exactly as a local worker
process, and answers the driver with what a local worker queues. The driver (``RayWorkers``,
in the process that runs ``train``) keeps one rollout call in flight per worker, so the workers
run asynchronously, and it writes the logs, checkpoints and evaluations as locally. A worker
actor that dies is restarted by Ray (``max_restarts``) and counted; its next incarnation draws
a seed of its own, as a local worker's does.
"""

from __future__ import annotations

import os
import time
import uuid
import warnings
from functools import partial
from pathlib import Path

import numpy as np
import torch

from hpsp.agents.mdsl.network import NetworkConfig
from hpsp.training.a3c import trainer
from hpsp.training.a3c.config import A3CConfig, kickstart_weight
from hpsp.training.a3c.optim import warmup_lr
from hpsp.training.a3c.setup import local_network
from hpsp.training.a3c.trainer import RunState, Snapshot, make_optimizer, make_worker
from hpsp.training.a3c.worker import EpisodeReport, UpdateReport
from hpsp.training.workers import enter_worker, worker_cores

RESTARTED = ()  # an actor's reply after Ray restarted it: nothing to report


class ParameterServer:
    """The global model and optimiser: weights out, gradients in, counters kept."""

    def __init__(self, cfg: A3CConfig, net_cfg: NetworkConfig, model: dict, optimizer: dict,
                 frames: int, updates: int):  # fmt: skip
        torch.set_num_threads(1)  # it shares the node's cores with the workers
        self.cfg = cfg
        self.net = local_network(net_cfg, freeze_encoders=cfg.freeze_encoders)
        self.net.load_state_dict(model)
        self.optimizer = make_optimizer(cfg, self.net)
        self.optimizer.load_state_dict(optimizer)
        self.frames, self.updates = frames, updates

    def weights(self) -> dict[str, torch.Tensor]:
        return self.net.state_dict()

    def push(self, grads: list[torch.Tensor | None] | None, frames: int) -> tuple[int, int]:
        """Applies a worker's gradients (None: a skipped update, frames only) and counts its
        frames; returns the frames and updates after it."""
        if grads is not None:
            for p, g in zip(self.net.parameters(), grads, strict=True):
                p.grad = g  # None for a frozen parameter: the optimiser leaves it alone
            for group in self.optimizer.param_groups:
                group["lr"] = warmup_lr(self.cfg.lr, self.updates, self.cfg.lr_warmup_updates)
            self.optimizer.step()
            self.updates += 1
        self.frames += frames
        return self.frames, self.updates

    def state(self) -> tuple[dict, dict, int, int]:
        return self.net.state_dict(), self.optimizer.state_dict(), self.frames, self.updates


class WorkerActor:
    """One worker (``worker.Worker``) in a Ray actor: ``step`` runs one pull, rollout and
    push (PPO: a push per minibatch, the weights pulled again between them), building the worker
    first when given its seed and random streams."""

    def __init__(self, rank: int, cfg: A3CConfig, net_cfg: NetworkConfig, server: str):
        import ray

        enter_worker(worker_cores(cfg.workers)[rank])
        torch.set_num_threads(1)
        self.rank, self.cfg, self.net_cfg = rank, cfg, net_cfg
        # Found by name: a handle among an actor's arguments would be stored apart from it,
        # and a restart whose stored argument is gone fails (Ray issue 53727).
        self.server = ray.get_actor(server)
        self.worker = None
        # The run's frames at the last push, for kickstarting's fading weight (0 until the
        # first push: a resumed run's first rollout of each worker weighs the teacher in full).
        self.frames = 0
        # Ray restarted this actor: its first call says so, and does nothing else.
        with warnings.catch_warnings():  # Ray 2.60 reads its own deprecated actor_id there
            warnings.simplefilter("ignore", DeprecationWarning)
            self.restarted = ray.get_runtime_context().was_current_actor_reconstructed

    def pid(self) -> int:
        return os.getpid()

    def _start(self, seed: int, rng: dict | None, stage: int) -> None:
        if self.worker is not None:
            self.worker.close()
        self.worker = make_worker(self.cfg, self.net_cfg, seed, rng, stage)

    def step(self, start: tuple[int, dict | None] | None = None, stage: int = 0) -> list[tuple]:
        """One rollout (after building the worker from ``start``, its seed and random streams,
        when given) in the curriculum's ``stage``: the messages a local worker would queue for
        it."""
        import ray

        if self.restarted:
            self.restarted = False
            return RESTARTED
        if start is not None:
            self._start(*start, stage)
        elif self.worker.stage is not None and self.worker.stage != stage:
            self.worker.enter_stage(stage, trainer.env_maker(self.cfg, stage))
        started = time.perf_counter()
        worker = self.worker
        # A gradient waits for the next pull or for the rollout's frames: the last one goes with
        # the frames in one call, so the counters a report gives belong together.
        held: list = []

        def push(grads):
            held.append(grads)

        def weights():
            while held:
                ray.get(self.server.push.remote(held.pop(0), 0))
            return ray.get(self.server.weights.remote())

        worker.pull(weights())
        worker.kickstart_weight = kickstart_weight(self.cfg, self.frames)
        stats = worker.learn(push, weights)
        last = held.pop() if held else None
        frames, updates = ray.get(self.server.push.remote(last, stats.steps * worker.frame_skip))
        self.frames = frames
        fps = stats.steps * worker.frame_skip / max(time.perf_counter() - started, 1e-9)
        update = UpdateReport(self.rank, frames, fps, trainer.update_summary(stats),
                              stats.skipped, worker.rng_state(), updates)  # fmt: skip
        return [update] + [EpisodeReport(self.rank, frames, e) for e in stats.finished]


def train(
    cfg: A3CConfig,
    run: str | Path,
    resume: bool = False,
    progress: bool = True,
    address: str | None = None,
) -> dict:
    """``trainer.train`` with the workers on Ray: the cluster at ``address`` (``auto`` or
    ``HOST:PORT``), or a local one started for the run (loopback only, no dashboard)."""
    return trainer.train(cfg, run, resume, progress, pool=partial(RayWorkers, address=address))


class RayWorkers:
    """The ``trainer.WorkerPool`` of a run on Ray: the parameter server, the worker actors, and
    one rollout in flight per worker."""

    def __init__(self, cfg: A3CConfig, net, optimizer, state: RunState, address: str | None = None):
        from hpsp.platform.env.remote import init_ray, require_ray

        self.ray = ray = require_ray()
        self.started_cluster = init_ray(address)
        self.cfg, self.state = cfg, state
        self.net = net  # the driver's copy, which snapshots load for checkpoints and evaluations
        self.frames, self.updates = state.frames0, state.updates0
        self.stopping = False
        self.stage = state.stage
        name = f"hpsp-parameter-server-{uuid.uuid4().hex}"
        self.server = (
            ray.remote(ParameterServer)
            .options(name=name, num_cpus=0)  # mostly waiting: its CPU is the workers'
            .remote(cfg, net.cfg, net.state_dict(), optimizer.state_dict(), self.frames,
                    self.updates)
        )  # fmt: skip
        # A call in flight when the actor died is run again on its restarted process, which
        # answers "restarted"; the driver then counts it and starts a new incarnation.
        actor = ray.remote(WorkerActor).options(num_cpus=1, max_restarts=-1, max_task_retries=-1)
        self.actors = [actor.remote(r, cfg, net.cfg, name) for r in range(cfg.workers)]
        self.pending: dict = {}  # a rollout in flight -> its worker's rank
        self.restarted: list[int] = []
        for rank in range(cfg.workers):
            if self.frames < cfg.frames:  # as a local worker looks before its first rollout
                self._submit(rank, (state.seed(rank), state.rng[rank]))

    def _submit(self, rank: int, start: tuple[int, dict | None] | None = None) -> None:
        self.pending[self.actors[rank].step.remote(start, self.stage)] = rank

    def receive(self, timeout_s: float) -> list[UpdateReport | EpisodeReport]:
        ray = self.ray
        if not self.pending:
            time.sleep(min(timeout_s, 0.05))
            return []
        ready, _ = ray.wait(list(self.pending), num_returns=1, timeout=timeout_s)
        if ready:  # and whatever else is done by now
            ready, _ = ray.wait(list(self.pending), num_returns=len(self.pending), timeout=0)
        messages = []
        for ref in ready:
            rank = self.pending.pop(ref)
            replies = ray.get(ref)
            if replies == RESTARTED:  # killed, out of memory: Ray restarted it
                self.restarted.append(rank)
                continue
            update = replies[0]  # its random streams' array came read-only: a copy to keep
            update.rng["actions"] = np.array(update.rng["actions"])
            messages += replies
            self.frames, self.updates = update.frames, update.updates
            if not self.stopping and self.frames < self.cfg.frames:
                self._submit(rank)
        return messages

    def counters(self) -> tuple[int, int]:
        return self.frames, self.updates

    def replace_dead(self) -> None:
        while self.restarted and not self.stopping:
            rank = self.restarted.pop(0)
            self.state.restarted(rank, "its actor was restarted by Ray")
            if self.frames < self.cfg.frames:
                self._submit(rank, (self.state.seed(rank), None))

    def finished(self) -> bool:
        return self.frames >= self.cfg.frames and not self.pending and not self.restarted

    def stop(self) -> None:
        self.stopping = True

    def set_stage(self, stage: int) -> None:
        self.stage = stage

    def running(self) -> bool:
        return bool(self.pending)

    def terminate(self) -> None:
        for actor in self.actors:
            self.ray.kill(actor, no_restart=True)
        self.pending.clear()

    def snapshot(self) -> Snapshot:
        model, optimizer, frames, updates = self.ray.get(self.server.state.remote())
        self.net.load_state_dict(model)
        return Snapshot(self.net, optimizer, frames, updates)

    def close(self) -> None:
        self.ray.kill(self.server)
        if self.started_cluster:
            self.ray.shutdown()
