"""Decision cost of FSM agents: time of one ``FsmPolicy.act`` per agent per agent step.

Runs building-clearance episodes, the FSM clearer against the scenario's FSM defenders (normal),
and times every ``act`` call on the ``Perception`` the match built for it (the perception itself
is the platform's cost and is timed apart; what an agent hears is worked out when its decision
first reads it, so hearing counts in the decision). One decision covers an agent step of
``frame_skip`` ticks, so the cost per agent per tick is the decision cost over frame_skip.
Prints JSON; ``--out`` writes it. Target: under 0.1 ms per decision.
"""

from __future__ import annotations

import argparse
import collections
import os
import platform
import statistics
import sys
import time

from common import emit  # benchmarks/common.py, beside this script


def measure(episodes: int, seed: int) -> dict:
    from hpsp.platform.env.match import Match
    from hpsp.platform.env.scenario import load_scenario

    s = load_scenario(
        "building-clearance",
        render=False,
        audio=False,
        policies={"blue_0": "fsm-clearer", "red": "fsm-defender"},
    )
    m = Match(s)
    decide = collections.defaultdict(list)
    perceive = []
    for ep in range(episodes):
        m.reset(seed + ep)
        while not m.done:
            actions = {}
            for name, policy in m.policies.items():
                if not m.sim.alive[m.index[name]]:
                    continue
                t0 = time.perf_counter()
                p = m.perception(name)
                t1 = time.perf_counter()
                actions[name] = policy.act(p)
                t2 = time.perf_counter()
                perceive.append(t1 - t0)
                decide["clearer" if name == "blue_0" else "defender"].append(t2 - t1)
            # Drive the match with the actions just timed (the policies must not act twice).
            m.policies, saved = {n: _Fixed(a) for n, a in actions.items()}, m.policies
            try:
                m.step({})
            finally:
                m.policies = saved

    def stats(xs: list[float]) -> dict:
        xs = sorted(xs)
        return {
            "calls": len(xs),
            "mean_ms": 1e3 * statistics.fmean(xs),
            "median_ms": 1e3 * xs[len(xs) // 2],
            "p99_ms": 1e3 * xs[int(0.99 * (len(xs) - 1))],
            "max_ms": 1e3 * xs[-1],
        }

    everyone = decide["clearer"] + decide["defender"]
    out = {
        "decision": {k: stats(v) for k, v in decide.items()} | {"all": stats(everyone)},
        "perception_ms": stats(perceive),
        "frame_skip": s.frame_skip,
    }
    out["per_agent_per_tick_ms"] = out["decision"]["all"]["mean_ms"] / s.frame_skip
    out["target_ms"] = 0.1
    out["meets_target"] = out["decision"]["all"]["mean_ms"] < 0.1
    return out


class _Fixed:
    """Replays one already-decided action (so the timed decision is the one the match uses)."""

    reads = "perception"

    def __init__(self, action):
        self.action = action

    def reset(self, seed=None):
        pass

    def act(self, observation):
        return self.action


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=10, help="building-clearance episodes")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", help="also write the JSON here (e.g. benchmarks/fsm.json)")
    args = ap.parse_args(argv)
    result = {
        "benchmark": "fsm",
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "cores": os.cpu_count(),
            "python": sys.version.split()[0],
        },
        "episodes": args.episodes,
        **measure(args.episodes, args.seed),
    }
    emit(result, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
