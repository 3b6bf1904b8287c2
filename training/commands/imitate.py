"""``hpsp imitate``: the network's warm start by imitation of an FSM agent (behaviour cloning)."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from hpsp.training.commands import new_output_dir, refused_as
from hpsp.training.commands.options import add_options, as_options, make_spec


def register(sub: argparse._SubParsersAction) -> None:
    from hpsp.training.imitation import ImitationConfig

    p = sub.add_parser(
        "imitate",
        help="warm-start the network by imitating an FSM agent (behaviour cloning)",
        description="Plays EPISODES episodes of the scenario with the teacher (an FSM policy) "
        "in its learned slot, keeping what the learner would see there (image, audio, game "
        "features) and the teacher's actions, then trains the memory-decision network to act "
        "as the teacher did (cross-entropy over the action branches; its value head on the "
        "teacher's returns). The last sixth of the episodes is held out (of each part with "
        "--rollout-from). The folder --out gets imitation.pt (a checkpoint: use it as --slot "
        "blue_0=ckpt:OUT/imitation.pt or hpsp train --actions branches --init "
        "OUT/imitation.pt), loss.csv, loss.png and loss.svg, config.json.",
    )
    add_options(p, ImitationConfig)
    p.add_argument("--out", type=Path, required=True, help="the run folder (new or empty)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run, prog=p.prog)


def config_from_args(args: argparse.Namespace):
    """The run's config, every value checked (scenario and teacher made) before anything runs."""
    from hpsp.training.imitation import ImitationConfig, check_config

    cfg = make_spec(ImitationConfig, args)
    with as_options(ImitationConfig):
        check_config(cfg)
    return cfg


def run(args: argparse.Namespace) -> int:
    from hpsp.training.imitation import ShortEpisodesError, imitate

    cfg = config_from_args(args)
    out = new_output_dir(args.out)
    print(json.dumps(dataclasses.asdict(cfg), indent=2))
    with refused_as("--window-steps", ShortEpisodesError):
        s = imitate(cfg, out, progress=not args.no_progress)
    played = "the rollout (the teacher labelling)" if cfg.rollout else "teacher"
    print(f"{played}: {s['teacher_kills']:.2f} kills an episode over {s['steps']:,} steps")
    print(f"held-out episodes: cross-entropy {s['held_out_cross_entropy']:.3f}, greedy action "
          f"the teacher's on {s['held_out_agreement']:.0%} of steps")  # fmt: skip
    if "held_out_rollout_cross_entropy" in s:
        ce, agree = s["held_out_rollout_cross_entropy"], s["held_out_rollout_agreement"]
        print(f"  the rollout's own of them: cross-entropy {ce:.3f}, greedy action the teacher's "
              f"on {agree:.0%}")  # fmt: skip
    print(f"weights: {s['weights']}  (use them: --slot blue_0=ckpt:{s['weights']} or "
          f"hpsp train --actions branches --init {s['weights']})")  # fmt: skip
    return 0
