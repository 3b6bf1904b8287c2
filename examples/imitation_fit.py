"""How well imitation checkpoints predict their teacher on its fresh episodes, each window's memory
empty at its start (cold, as `hpsp imitate` trains by default) and filled as acting has it (warm).

    python examples/imitation_fit.py models/clearer-bc-one-defender.pt --episodes 30 --seed 600000

Plays the teacher (default the FSM clearer) in the scenario's learned slot for EPISODES episodes
from SEED (pick seeds no imitation was taught on), keeping the student's inputs and the
teacher's actions as `hpsp imitate` does. Then, for each checkpoint and both memories, it gives
the cross-entropy of the teacher's actions (summed over the branches, the `--balance` branches
class-balanced, as `hpsp imitate` reports it), the share of steps whose greedy action is the
teacher's on every branch, and the move and turn branches' own cross-entropy, on windows of 8
steps, one starting every 8 steps of each episode. The cold memory is what the student learnt
with unless it was imitated with `--warm-memory`; the warm one is what it acts with.
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

# Before mujoco: the offscreen GL backend (MUJOCO_GL) is chosen on import.
from hpsp.platform import glsetup  # noqa: F401

# isort: split
import numpy as np

from hpsp.agents.mdsl.policy import load_network
from hpsp.training.commands import UsageError
from hpsp.training.commands.run import parse_slots
from hpsp.training.imitation import (
    ImitationConfig,
    demonstrate,
    evaluate_windows,
    spaced_windows,
    windows,
)

MEMORIES = {"cold": False, "warm": True}


def fit(paths: list[str], cfg: ImitationConfig, progress: bool = True) -> dict:
    """{(checkpoint, "cold" or "warm"): evaluate_windows' figures} on ``cfg``'s teacher
    episodes, and the episodes' steps and the teacher's kills an episode under "steps" and
    "teacher_kills"."""
    nets = {path: load_network(path) for path in paths}  # a bad file is refused before playing
    out = {}
    with tempfile.TemporaryDirectory(prefix="imitation-fit-") as folder:
        data = demonstrate(cfg, folder, progress)
        firsts = windows(data, set(range(cfg.episodes)), cfg.window_steps)
        firsts = spaced_windows(data, firsts, cfg.window_steps)
        out |= {"steps": len(data), "teacher_kills": float(np.mean(data.kills))}
        for path, net in nets.items():
            for memory, warm in MEMORIES.items():
                c = dataclasses.replace(cfg, warm_memory=warm)
                out[path, memory] = evaluate_windows(net, data, firsts, c)
        del data  # the memory maps, before their files go
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("checkpoints", nargs="+", help="imitation.pt or models/*.pt files")
    p.add_argument("--scenario", default="building-one-defender",
                   help="a scenario with one learned slot (building-one-defender)")  # fmt: skip
    p.add_argument("--teacher", default="fsm-clearer", help="the policy imitated (fsm-clearer)")
    p.add_argument("--episodes", type=int, default=30, help="teacher episodes (default 30)")
    p.add_argument("--seed", type=int, default=600000, help="the first episode's seed")
    p.add_argument("--time-limit", type=float, default=None, metavar="S",
                   help="episode length, seconds (default the scenario's)")  # fmt: skip
    p.add_argument("--balance", default="weapon", metavar="BRANCHES",
                   help="branches whose labels are class-balanced (default weapon)")  # fmt: skip
    p.add_argument("--slot", action="append", default=[], metavar="SLOT=POLICY",
                   help="another slot's policy, as hpsp run takes it (repeatable)")  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    for path in args.checkpoints:
        if not Path(path).is_file():
            p.error(f"checkpoints: no file at '{path}'")
    try:
        cfg = ImitationConfig(scenario=args.scenario, teacher=args.teacher,
                              episodes=args.episodes, seed=args.seed, balance=args.balance,
                              time_limit_s=args.time_limit,
                              policies=parse_slots(args.slot))  # fmt: skip
        rows = fit(args.checkpoints, cfg, progress=not args.no_progress)
    except (UsageError, ValueError) as e:
        p.error(str(e))
    last = args.seed + args.episodes - 1
    print(f"\n{args.scenario}, {args.teacher}, seeds {args.seed}-{last}: {rows['steps']:,} "
          f"steps, the teacher killing {rows['teacher_kills']:.2f} an episode")  # fmt: skip
    print("| checkpoint | memory | cross-entropy | greedy action the teacher's | move | turn |")
    print("|---|---|---|---|---|---|")
    for path in args.checkpoints:
        for memory in MEMORIES:
            r = rows[path, memory]
            print(f"| {path} | {memory} | {r['cross_entropy']:.3f} | {r['agreement']:.1%} | "
                  f"{r['move']:.3f} | {r['turn']:.3f} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
