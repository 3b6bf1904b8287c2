"""Many environments in one process: the arena's step time with 1 and with N environments
stepped in turn, as a training worker steps its ``envs_per_worker`` (issue 38: a worker's
environment share is about twice ``benchmarks/env.py``'s one arena).

One process pinned to one core (DESIGN.md section 7), arena-deathmatch with random actions,
each case (render and audio on or off, 1 or N environments) measured in interleaved rounds
(the machines are shared and their speed drifts), medians reported. Prints JSON (and writes
it with --out).
"""

from __future__ import annotations

import argparse
import itertools
import os
import platform as stdlib_platform
import statistics
import time
from pathlib import Path

from common import emit  # benchmarks/common.py, beside this script

from hpsp.platform.env.gym_env import HpspEnv
from hpsp.training.workers import pin_to_core

SCENARIO = "arena-deathmatch"
WARMUP_STEPS = 20  # each environment's, before the clock starts


def arenas(n: int, render: bool = True, audio: bool = True) -> list[HpspEnv]:
    """``n`` arenas, reset with seeds 0 to n-1, their action spaces seeded the same."""
    envs = [HpspEnv(SCENARIO, render=render, audio=audio) for _ in range(n)]
    for k, env in enumerate(envs):
        env.reset(seed=k)
        env.action_space.seed(k)
    return envs


def sweep(envs: list[HpspEnv]) -> None:
    """One step of each environment in turn, a random action each; one that ends is reset."""
    for env in envs:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()


def step_ms(n: int, steps: int, render: bool, audio: bool) -> float:
    """Milliseconds an environment step, ``n`` environments stepped in turn."""
    envs = arenas(n, render, audio)
    try:
        for _ in range(WARMUP_STEPS):
            sweep(envs)
        sweeps = max(1, steps // n)
        started = time.perf_counter()
        for _ in range(sweeps):
            sweep(envs)
        return (time.perf_counter() - started) / (sweeps * n) * 1000
    finally:
        for env in envs:
            env.close()


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, help="also write the JSON here")
    parser.add_argument("--envs", type=int, default=8, help="N, environments in one process")
    parser.add_argument("--steps", type=int, default=400, help="timed steps a case")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds")
    parser.add_argument("--core", type=int, default=0, help="the core to pin to")
    args = parser.parse_args()
    pin_to_core(args.core)
    cases = list(itertools.product((1, args.envs), (True, False), (True, False)))
    times: dict[tuple, list[float]] = {case: [] for case in cases}
    for _ in range(args.rounds):
        for n, render, audio in cases:
            times[(n, render, audio)].append(step_ms(n, args.steps, render, audio))
    rows = [
        {"envs": n, "render": render, "audio": audio,
         "step_ms": statistics.median(times[(n, render, audio)]),
         "rounds_ms": [round(t, 3) for t in times[(n, render, audio)]]}
        for n, render, audio in cases
    ]  # fmt: skip
    one = {(r["render"], r["audio"]): r["step_ms"] for r in rows if r["envs"] == 1}
    for r in rows:
        r["ratio_to_one_env"] = r["step_ms"] / one[(r["render"], r["audio"])]
    emit(
        {
            "benchmark": "envs",
            "scenario": SCENARIO,
            "machine": f"{stdlib_platform.node()} {os.cpu_count()} cores, one pinned",
            "steps": args.steps,
            "rounds": args.rounds,
            "cases": rows,
        },
        args.out,
    )


if __name__ == "__main__":
    main()
