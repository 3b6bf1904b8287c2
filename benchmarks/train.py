"""Training benchmark: frames per second (frame skip counted) of A3C and PPO, where the time
goes, memory.

Two parts, render and audio on, the paper's network (memory of 5; ``--image-encoders paper
small`` measures IMPALA's shallow image encoder beside it):

- ``breakdown``: one worker unit (``training/a3c/worker.py``) in a spawned process pinned to one
  core, with one torch thread, for each scenario and number of environments stepped side by
  side: its frames per second and the share of environment stepping, forward passes (acting
  and bootstrapping, without gradients), backward (the gradient pass: one forward with
  gradients over all the rollout's steps, the loss, backward, clipping) and synchronisation
  (pulling the global weights, pushing gradients and stepping the shared optimiser), and its
  peak RSS.
- ``train``: the real trainer (``hpsp train``) with 1 and 2 workers on each scenario for a fixed
  number of frames: the rate its workers logged (the sum of each worker's median rate, start-up
  excluded), the wall-clock rate including start-up, and the peak RSS of the main process and
  of the largest worker.

Prints JSON (and writes it with --out).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import platform as stdlib_platform
import resource
import statistics
import tempfile
import time
from pathlib import Path

from common import emit  # benchmarks/common.py, beside this script

SCENARIOS = ("shooting-range", "arena-deathmatch")


def breakdown_case(scenario: str, envs: int, seconds: float, fused: bool, algo: str,
                   image_encoder: str, queue, frozen: bool = False,
                   core: int = 0) -> None:  # fmt: skip
    """Runs in its own process, pinned to ``core``: one worker unit's rate and time split
    (``fused``: Adam's kernel), learning as ``algo`` does with an ``image_encoder`` network.
    ``frozen``: its environments are not stepped (each step gives back the first observation,
    ``FrozenEnv``), so that what is left is the network's side of a worker."""
    os.environ["LP_NUM_THREADS"] = "0"
    import torch

    from hpsp.agents.mdsl.network import MemoryDecisionNetwork
    from hpsp.training.a3c.config import make_config, rollout_steps
    from hpsp.training.a3c.setup import NetworkSpec, make_env, network_config
    from hpsp.training.a3c.trainer import make_optimizer, ppo_settings
    from hpsp.training.a3c.worker import Worker
    from hpsp.training.workers import pin_to_core

    pin_to_core(core)
    torch.set_num_threads(1)
    cfg = make_config(scenario=scenario, envs_per_worker=envs, workers=1, algo=algo,
                      image_encoder=image_encoder)  # fmt: skip
    env = make_env(cfg)
    net_cfg = network_config(NetworkSpec.of(cfg), env)
    env.close()
    shared = MemoryDecisionNetwork(net_cfg)
    optimizer = make_optimizer(cfg, shared)
    for group in optimizer.param_groups:
        group["fused"] = fused
    envs_of = (lambda: FrozenEnv(make_env(cfg))) if frozen else (lambda: make_env(cfg))
    worker = Worker(envs_of, lambda: MemoryDecisionNetwork(net_cfg), seed=1,
                    n_steps=rollout_steps(cfg), num_envs=envs, ppo=ppo_settings(cfg))  # fmt: skip
    sync = 0.0

    def push(grads) -> None:
        nonlocal sync
        start = time.perf_counter()
        for p, g in zip(shared.parameters(), grads, strict=True):
            p.grad = g
        optimizer.step()
        sync += time.perf_counter() - start

    def pull() -> dict:
        nonlocal sync
        start = time.perf_counter()
        state = shared.state_dict()
        sync += time.perf_counter() - start
        return state

    def update() -> int:
        worker.pull(pull())
        return worker.learn(push, pull).steps

    for _ in range(3):  # warm-up: GL contexts, sound caches, allocator
        update()
    for key in worker.seconds:
        worker.seconds[key] = 0.0
    sync, steps = 0.0, 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        steps += update()
    elapsed = time.perf_counter() - start
    frame_skip = worker.frame_skip
    parts = dict(worker.seconds, sync=sync)
    parts["other"] = max(0.0, elapsed - sum(parts.values()))
    queue.put({
        "scenario": scenario,
        "algo": algo,
        "image_encoder": image_encoder,
        "envs_per_worker": envs,
        "frozen_envs": frozen,
        "adam": "fused" if fused else "unfused",
        "frames_per_s": round(steps * frame_skip / elapsed, 1),
        "ms_per_step": round(1000 * elapsed / steps, 3),
        "share": {k: round(v / elapsed, 3) for k, v in parts.items()},
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    })  # fmt: skip
    worker.close()


class FrozenEnv:
    """An environment that is not stepped: every step and reset gives back its first
    observation, no reward, no end; everything else is the wrapped environment's."""

    def __init__(self, env) -> None:
        self.env = env
        self.first = env.reset(seed=0)

    def __getattr__(self, name: str):
        return getattr(self.env, name)

    def reset(self, **_) -> tuple:
        return self.first

    def step(self, _action) -> tuple:
        return self.first[0], 0.0, False, False, {}


def run_isolated(target, *args, **kwargs) -> dict:
    return run_together([(target, args, kwargs)])[0]


def run_together(jobs: list[tuple]) -> list[dict]:
    """Each ``(target, args, kwargs)`` in its own spawned process, all at once; their results."""
    ctx = mp.get_context("spawn")
    queues = [ctx.Queue() for _ in jobs]
    procs = [ctx.Process(target=t, args=(*a, q), kwargs=k)
             for (t, a, k), q in zip(jobs, queues, strict=True)]  # fmt: skip
    for p in procs:
        p.start()
    results = [q.get() for q in queues]
    for p in procs:
        p.join()
    return results


def train_case(scenario: str, workers: int, envs: int, frames: int, backend: str = "local",
               algo: str = "ppo", image_encoder: str = "paper") -> dict:  # fmt: skip
    """The real trainer for ``frames`` on local processes or (``backend="ray"``) Ray actors."""
    import csv

    from hpsp.training.a3c import trainer
    from hpsp.training.a3c.config import make_config

    if backend == "ray":
        from hpsp.training.a3c.ray_backend import train
    else:
        train = trainer.train
    cfg = make_config(scenario=scenario, workers=workers, envs_per_worker=envs, frames=frames,
                      eval_episodes=0, checkpoint_every_frames=10**9, algo=algo,
                      image_encoder=image_encoder)  # fmt: skip
    with tempfile.TemporaryDirectory() as run:
        summary = train(cfg, run, progress=False)
        with open(Path(run) / "updates.csv") as f:
            rows = list(csv.DictReader(f))
    logged = 0.0
    for w in range(workers):
        rates = [float(r["fps"]) for r in rows if r["worker"] == str(w)][2:]  # after warm-up
        logged += statistics.median(rates) if rates else 0.0
    return {
        "scenario": scenario,
        "algo": algo,
        "image_encoder": image_encoder,
        "backend": backend,
        "workers": workers,
        "envs_per_worker": envs,
        "frames": summary["frames"],
        "updates": summary["updates"],
        "frames_per_s_logged": round(logged, 1),
        "frames_per_s_wall": round(summary["fps"], 1),
        "peak_rss_mb_main": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "peak_rss_mb_largest_worker": round(
            resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024, 1
        ),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="write the JSON here")
    parser.add_argument("--seconds", type=float, default=20.0, help="per breakdown case")
    parser.add_argument("--frames", type=int, default=40_000, help="per training case")
    parser.add_argument("--envs", type=int, nargs="+", default=[1, 8],
                        help="environments per worker to measure")  # fmt: skip
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), help="scenarios")
    parser.add_argument("--algos", nargs="+", default=["a3c", "ppo"], choices=["a3c", "ppo"],
                        help="learners to measure")  # fmt: skip
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2],
                        help="worker counts of the training cases")  # fmt: skip
    parser.add_argument("--image-encoders", nargs="+", default=["paper"],
                        choices=["paper", "small"], help="image encoders to measure")  # fmt: skip
    args = parser.parse_args()
    from tqdm import tqdm

    from hpsp.training.a3c.config import A3CConfig

    # Adam's unfused kernel (torch's CPU default) once beside the fused one, in the same run.
    encoders = args.image_encoders
    cases = [(s, e, True, a, i) for i in encoders for a in args.algos for s in args.scenarios
             for e in args.envs]  # fmt: skip
    cases.append((args.scenarios[-1], max(args.envs), False, args.algos[0], encoders[0]))
    breakdown = [run_isolated(breakdown_case, s, e, args.seconds, f, a, i)
                 for s, e, f, a, i in tqdm(cases)]  # fmt: skip
    envs = A3CConfig().envs_per_worker
    runs = [(s, w, a, i) for i in encoders for a in args.algos for s in args.scenarios
            for w in args.workers]  # fmt: skip
    training = [train_case(s, w, envs, args.frames, algo=a, image_encoder=i)
                for s, w, a, i in tqdm(runs)]  # fmt: skip
    emit(
        {
            "benchmark": "train",
            "machine": f"{stdlib_platform.machine()}, {os.cpu_count()} cores",
            "breakdown": breakdown,
            "train": training,
        },
        args.out,
    )


if __name__ == "__main__":
    main()
