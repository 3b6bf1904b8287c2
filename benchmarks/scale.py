"""Scaling benchmark: A3C frames per second local against Ray, the parameter server's costs,
and the remote env's steps per second against the env in this process.

Three parts, in one run, on one local Ray cluster (loopback, 2 CPUs):

- ``train``: the real trainer with 1 and 2 workers, local processes (``trainer.train``) and Ray
  actors (``ray_backend.train``), for a fixed number of frames: the rate the workers logged (the
  sum of each worker's median rate, start-up excluded) and the wall-clock rate with start-up.
- ``parameter_server``: where Ray's overhead goes, per update: a rollout's gradients pushed and
  applied, the weights pulled, each timed in this process (the optimiser's step, a state dict)
  and through the actor (serialisation, the object store, the call), and their sizes.
- ``remote_env``: steps per second of ``RemoteEnv`` (the simulation in a Ray actor) against
  ``HpspEnv`` in this process, same scenario, same random actions.

Prints JSON (and writes it with --out).
"""

from __future__ import annotations

import argparse
import os
import platform as stdlib_platform
import statistics
import time
from pathlib import Path

import train as train_benchmark  # benchmarks/train.py, beside this script
from common import emit  # benchmarks/common.py, beside this script

SCENARIO = "shooting-range"


def train_case(backend: str, workers: int, envs: int, frames: int) -> dict:
    """``benchmarks/train.py``'s training case on SCENARIO, with the frames an update took."""
    result = train_benchmark.train_case(SCENARIO, workers, envs, frames, backend)
    return result | {"frames_per_update": round(result["frames"] / max(result["updates"], 1), 1)}


def _median_ms(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return round(1000 * statistics.median(times), 3)


def parameter_server_case(envs: int, repeats: int) -> dict:
    """One update's costs: gradients of a real rollout pushed, the weights pulled."""
    import ray
    import torch

    from hpsp.training.a3c.config import make_config, rollout_steps
    from hpsp.training.a3c.ray_backend import ParameterServer
    from hpsp.training.a3c.setup import NetworkSpec, local_network, make_env, network_config
    from hpsp.training.a3c.trainer import make_optimizer
    from hpsp.training.a3c.worker import Worker

    torch.set_num_threads(1)
    cfg = make_config(scenario=SCENARIO, envs_per_worker=envs, workers=1, algo="a3c")
    env = make_env(cfg)
    net_cfg = network_config(NetworkSpec.of(cfg), env)
    env.close()

    net = local_network(net_cfg, freeze_encoders=cfg.freeze_encoders)
    optimizer = make_optimizer(cfg, net)
    worker = Worker(lambda: make_env(cfg),
                    lambda: local_network(net_cfg, freeze_encoders=cfg.freeze_encoders),
                    seed=1, n_steps=rollout_steps(cfg), num_envs=envs)  # fmt: skip
    worker.pull(net.state_dict())
    rollout_start = time.perf_counter()
    grads, stats = worker.rollout()
    rollout_ms = 1000 * (time.perf_counter() - rollout_start)
    frames = stats.steps * worker.frame_skip
    worker.close()
    args = (cfg, net_cfg, net.state_dict(), optimizer.state_dict(), 0, 0)
    here = ParameterServer(*args)
    actor = ray.remote(ParameterServer).options(num_cpus=0).remote(*args)
    ray.get(actor.weights.remote())  # started
    nbytes = sum(v.numel() * v.element_size() for v in net.state_dict().values())
    return {
        "weights_mb": round(nbytes / 2**20, 2),
        "rollout_ms": round(rollout_ms, 1),  # one, its first: start-up costs included
        "frames_per_update": frames,
        "apply_ms_in_process": _median_ms(lambda: here.push(grads, frames), repeats),
        "pull_ms_in_process": _median_ms(here.weights, repeats),
        "push_ms_through_ray": _median_ms(
            lambda: ray.get(actor.push.remote(grads, frames)), repeats
        ),
        "pull_ms_through_ray": _median_ms(lambda: ray.get(actor.weights.remote()), repeats),
        "round_trip_ms_empty_call": _median_ms(
            lambda: ray.get(actor.push.remote(None, 0)), repeats
        ),
    }


def play(env, actions) -> None:
    for action in actions:
        _, _, term, trunc, _ = env.step(action)
        if term or trunc:
            env.reset()


def remote_env_case(steps: int) -> dict:
    import numpy as np

    from hpsp.platform.env.gym_env import HpspEnv
    from hpsp.platform.env.remote import RemoteEnv

    out = {"scenario": "arena-deathmatch", "steps": steps}
    for name, make in (("in_process", HpspEnv), ("remote", RemoteEnv)):
        env = make("arena-deathmatch")
        actions = np.random.default_rng(0).integers(0, env.action_space.nvec, (steps, 7))
        env.reset(seed=0)
        play(env, actions[:20])  # warm: first renders, kernels
        start = time.perf_counter()
        play(env, actions)
        out[f"{name}_steps_per_s"] = round(steps / (time.perf_counter() - start), 1)
        env.close()
    out["remote_over_in_process"] = round(
        out["remote_steps_per_s"] / out["in_process_steps_per_s"], 3
    )
    out["remote_overhead_ms_per_step"] = round(
        1000 / out["remote_steps_per_s"] - 1000 / out["in_process_steps_per_s"], 3
    )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="write the JSON here")
    parser.add_argument("--frames", type=int, default=20_000, help="per training case")
    parser.add_argument("--envs", type=int, default=8, help="environments per worker")
    parser.add_argument("--steps", type=int, default=1000, help="remote env steps")
    parser.add_argument("--repeats", type=int, default=30, help="parameter-server timings")
    args = parser.parse_args()
    from hpsp.platform.env.remote import init_ray

    load = round(os.getloadavg()[0], 2)  # the training runs beside this one weigh on it
    init_ray(num_cpus=2)  # idle while the local runs train
    parameter_server = parameter_server_case(args.envs, args.repeats)
    remote_env = remote_env_case(args.steps)
    train = [train_case(b, w, args.envs, args.frames) for b in ("local", "ray") for w in (1, 2)]
    rates = {(t["backend"], t["workers"]): t["frames_per_s_logged"] for t in train}
    result = {
        "machine": {
            "cpus": os.cpu_count(),
            "load_average_1min_at_start": load,
            "python": stdlib_platform.python_version(),
        },
        "train": train,
        "ray_over_local": {
            f"{w}_workers": round(rates["ray", w] / rates["local", w], 3) for w in (1, 2)
        },
        "two_over_one_workers": {b: round(rates[b, 2] / rates[b, 1], 3) for b in ("local", "ray")},
        "parameter_server": parameter_server,
        "remote_env": remote_env,
    }
    emit(result, args.out)


if __name__ == "__main__":
    main()
