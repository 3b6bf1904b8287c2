"""Two cores split by job: could one core step every environment and the other run the network,
and how fast would that train? (Issue 38's 4,000 frames/s.)

Today each of two workers steps its environments and runs the network on one core, and the two
jobs share that core's caches. This measures, in one run, on the arena with render and audio on
and the paper's network:

- ``today``: two worker units (``benchmarks/train.py``'s breakdown), one a core, at once;
- ``split``: on one core, the environments alone, stepped in turn with random actions; on the
  other, at the same time, a worker unit whose environments are frozen (``FrozenEnv``: every
  step gives back the first observation), which leaves the network's side of the worker:
  acting, learning, the optimiser. A split trainer could go no faster than the slower of the
  two; the copies between the cores (an observation is about 40 kB) are not counted.

Each side is also measured alone (one process, core 0), to show what sharing the machine costs.
Prints JSON (and writes it with --out).
"""

from __future__ import annotations

import argparse
import os
import platform as stdlib_platform
import time
from pathlib import Path

from common import emit  # benchmarks/common.py, beside this script
from train import breakdown_case, run_together  # benchmarks/train.py, beside this script

SCENARIO = "arena-deathmatch"


def env_case(envs: int, seconds: float, queue, core: int = 0) -> None:
    """Runs in its own process, pinned to ``core``: ``envs`` arenas stepped in turn with random
    actions for ``seconds`` after a warm-up; their steps a second."""
    os.environ["LP_NUM_THREADS"] = "0"
    from envs import WARMUP_STEPS, arenas, sweep  # benchmarks/envs.py, beside this script

    from hpsp.training.workers import pin_to_core

    pin_to_core(core)
    stepped = arenas(envs)
    for _ in range(WARMUP_STEPS):
        sweep(stepped)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        sweep(stepped)
        steps += envs
    elapsed = time.perf_counter() - start
    frame_skip = stepped[0].unwrapped.scenario.frame_skip
    for env in stepped:
        env.close()
    queue.put({"side": "environments", "envs": envs,
               "ms_per_step": round(1000 * elapsed / steps, 3),
               "frames_per_s": round(steps * frame_skip / elapsed, 1)})  # fmt: skip


def network_job(envs: int, seconds: float, algo: str, core: int) -> tuple:
    return (breakdown_case, (SCENARIO, envs, seconds, True, algo, "paper"),
            {"frozen": True, "core": core})  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, help="also write the JSON here")
    parser.add_argument("--seconds", type=float, default=20.0, help="timed seconds a case")
    parser.add_argument("--envs", type=int, default=8, help="environments a worker today")
    parser.add_argument("--algos", nargs="+", default=["a3c", "ppo"], choices=["a3c", "ppo"],
                        help="learners to measure")  # fmt: skip
    args = parser.parse_args()
    n, t = args.envs, args.seconds
    cases = []
    for algo in args.algos:
        worker = (breakdown_case, (SCENARIO, n, t, True, algo, "paper"), {})
        today = run_together([worker, (worker[0], worker[1], {"core": 1})])
        env_side, net_side = run_together([(env_case, (2 * n, t), {}),
                                           network_job(2 * n, t, algo, core=1)])  # fmt: skip
        (env_alone,) = run_together([(env_case, (2 * n, t), {})])
        (net_alone,) = run_together([network_job(2 * n, t, algo, core=0)])
        cases.append({
            "algo": algo,
            "today_frames_per_s": round(sum(w["frames_per_s"] for w in today), 1),
            "today_workers": today,
            "split_frames_per_s": min(env_side["frames_per_s"], net_side["frames_per_s"]),
            "split_environments": env_side,
            "split_network": net_side,
            "alone_environments": env_alone,
            "alone_network": net_alone,
        })  # fmt: skip
    emit(
        {
            "benchmark": "split",
            "scenario": SCENARIO,
            "machine": f"{stdlib_platform.machine()}, {os.cpu_count()} cores",
            "seconds": t,
            "cases": cases,
        },
        args.out,
    )


if __name__ == "__main__":
    main()
