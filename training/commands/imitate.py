"""``hpsp imitate``: the network's warm start by imitation of an FSM agent (behaviour cloning)."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from hpsp.training.commands import UsageError, output_dir, refused_as

# ImitationConfig's parameters that options set (parameter batch_windows is --batch-windows).
PARAMETERS = ("scenario", "teacher", "episodes", "time_limit_s", "seed", "epochs",
              "batch_windows", "window_steps", "lr", "memory_steps")  # fmt: skip
OPTIONS = {"time_limit_s": "--time-limit"}


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "imitate",
        help="warm-start the network by imitating an FSM agent (behaviour cloning)",
        description="Plays EPISODES episodes of the scenario with the teacher (an FSM policy) "
        "in its learned slot, keeping what the learner would see there (image, audio, game "
        "features) and the teacher's actions, then trains the memory-decision network to act "
        "as the teacher did (cross-entropy over the action branches; its value head on the "
        "teacher's returns). The last sixth of the episodes is held out. The folder --out "
        "gets imitation.pt (a checkpoint: use it as --slot blue_0=ckpt:OUT/imitation.pt or "
        "hpsp train --init OUT/imitation.pt), loss.csv, loss.png and loss.svg, config.json.",
    )
    p.add_argument("--scenario", default="arena-deathmatch",
                   help="scenario with one learned slot (default arena-deathmatch)")  # fmt: skip
    p.add_argument("--teacher", default="fsm", help="the policy imitated (default fsm)")
    p.add_argument("--episodes", type=int, default=24,
                   help="episodes the teacher plays, at least 2 (default 24)")  # fmt: skip
    p.add_argument("--time-limit", type=float, default=None, metavar="S",
                   help="episode length, seconds (default the scenario's)")  # fmt: skip
    p.add_argument(
        "--seed",
        type=int,
        default=500_000,
        help="episode k plays seed + k; also the minibatch order (default 500000)",
    )
    p.add_argument("--epochs", type=int, default=8, help="default 8")
    p.add_argument("--batch-windows", type=int, default=16,
                   help="windows of consecutive steps a minibatch (default 16)")  # fmt: skip
    p.add_argument(
        "--window-steps",
        type=int,
        default=8,
        help="steps a window, its memory built as acting builds it (default 8)",
    )
    p.add_argument("--lr", type=float, default=3e-4, help="Adam's learning rate (default 3e-4)")
    p.add_argument("--memory-steps", type=int, default=5, help="K, steps remembered (default 5)")
    p.add_argument("--out", type=Path, required=True, help="the run folder (new or empty)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run, prog=p.prog)


def config_from_args(args: argparse.Namespace):
    """The run's config, every value checked (scenario and teacher made) before anything runs."""
    from hpsp.platform.env.scenario import ScenarioError, load_scenario
    from hpsp.training.imitation import ImitationConfig, check_teacher

    values = {key: getattr(args, "time_limit" if key == "time_limit_s" else key)
              for key in PARAMETERS}  # fmt: skip
    try:
        cfg = ImitationConfig(**values)
    except ValueError as e:
        key = next((k for k in values if f"'{k}'" in str(e)), None)
        option = OPTIONS.get(key, f"--{key.replace('_', '-')}") if key else None
        raise UsageError(f"{option}: {e}" if option else str(e)) from e
    with refused_as("--scenario", ScenarioError):
        load_scenario(cfg.scenario)
    with refused_as("--teacher", ValueError):  # make_policy's error lists the policies
        check_teacher(cfg)
    return cfg


def run(args: argparse.Namespace) -> int:
    from hpsp.training.imitation import ShortEpisodesError, imitate

    cfg = config_from_args(args)
    out = output_dir(args.out)
    if any(out.iterdir()):
        raise UsageError(f"--out '{out}' is not empty: give a new or empty folder")
    print(json.dumps(dataclasses.asdict(cfg), indent=2))
    with refused_as("--window-steps", ShortEpisodesError):
        s = imitate(cfg, out, progress=not args.no_progress)
    print(f"teacher: {s['teacher_kills']:.2f} kills an episode over {s['steps']:,} steps")
    print(f"held-out episodes: cross-entropy {s['held_out_cross_entropy']:.3f}, greedy action "
          f"the teacher's on {s['held_out_agreement']:.0%} of steps")  # fmt: skip
    print(f"weights: {s['weights']}  (use them: --slot blue_0=ckpt:{s['weights']} or "
          f"hpsp train --init {s['weights']})")  # fmt: skip
    return 0
