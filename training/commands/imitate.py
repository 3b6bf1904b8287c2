"""``hpsp imitate``: the network's warm start by imitation of an FSM agent (behaviour cloning)."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from hpsp.training.commands import UsageError, new_output_dir, refused_as
from hpsp.training.commands.run import parse_slots

# ImitationConfig's parameters that options set (parameter batch_windows is --batch-windows).
PARAMETERS = ("scenario", "teacher", "episodes", "time_limit_s", "seed", "epochs",
              "batch_windows", "window_steps", "lr", "memory_steps", "memory_stride", "balance",
              "init", "regenerate_every", "rollout", "rollout_share", "rollout_from",
              "engaged_share", "prior_correction", "warm_memory", "held_out_every")  # fmt: skip
OPTIONS = {"time_limit_s": "--time-limit", "policies": "--slot"}


def register(sub: argparse._SubParsersAction) -> None:
    from hpsp.training.imitation import ImitationConfig

    d = ImitationConfig()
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
    p.add_argument("--scenario", default=d.scenario,
                   help=f"scenario with one learned slot (default {d.scenario})")  # fmt: skip
    p.add_argument("--teacher", default=d.teacher,
                   help=f"the policy imitated (default {d.teacher})")  # fmt: skip
    p.add_argument(
        "--episodes",
        type=int,
        default=d.episodes,
        help=f"episodes the teacher plays, at least 2 (default {d.episodes})",
    )
    p.add_argument("--time-limit", type=float, default=None, metavar="S",
                   help="episode length, seconds (default the scenario's)")  # fmt: skip
    p.add_argument("--slot", action="append", default=[], metavar="SLOT=POLICY",
                   help="another slot's policy, as hpsp run takes it (red=fsm-defender:normal; "
                   "repeatable; default the scenario's)")  # fmt: skip
    p.add_argument("--seed", type=int, default=d.seed,
                   help="episode k plays seed + k; also the minibatch order (default "
                   f"{d.seed})")  # fmt: skip
    p.add_argument("--epochs", type=int, default=d.epochs, help=f"default {d.epochs}")
    p.add_argument("--batch-windows", type=int, default=d.batch_windows,
                   help="windows of consecutive steps a minibatch (default "
                   f"{d.batch_windows})")  # fmt: skip
    p.add_argument("--window-steps", type=int, default=d.window_steps,
                   help="steps a window, its memory built as acting builds it (default "
                   f"{d.window_steps})")  # fmt: skip
    p.add_argument("--lr", type=float, default=d.lr,
                   help=f"Adam's learning rate (default {d.lr:g})")  # fmt: skip
    p.add_argument("--memory-steps", type=int, default=d.memory_steps,
                   help=f"K, steps remembered (default {d.memory_steps})")  # fmt: skip
    p.add_argument("--memory-stride", type=int, default=d.memory_stride,
                   help="steps between remembered ones (4: K = 5 spans 20 steps, 2.3 s; default "
                   f"{d.memory_stride})")  # fmt: skip
    p.add_argument("--warm-memory", action="store_true",
                   help="each window's memory first filled from the steps before it in its "
                   "episode, as acting has it (default: a window starts with an empty "
                   "memory)")  # fmt: skip
    p.add_argument("--balance", default=d.balance, metavar="BRANCHES",
                   help="action branches whose teacher's labels are class-balanced in each "
                   "minibatch, comma separated (weapon: the teacher's rare attacks weigh as much "
                   "as its other steps; default none)")  # fmt: skip
    p.add_argument(
        "--init",
        default=d.init,
        metavar="CKPT",
        help="a checkpoint the student starts from (default fresh weights)",
    )
    p.add_argument("--rollout", default=d.rollout, metavar="POLICY",
                   help="DAgger: a policy (the student so far, ckpt:PATH?sample) that plays the "
                   "demonstrations while the teacher labels every state it reaches (default "
                   "none: the teacher plays)")  # fmt: skip
    p.add_argument("--rollout-share", type=float, default=d.rollout_share, metavar="P",
                   help="with --rollout: the share of steps it plays, the rest the teacher's "
                   f"(default {d.rollout_share:g})")  # fmt: skip
    p.add_argument("--rollout-from", type=int, default=d.rollout_from, metavar="K",
                   help="with --rollout: the first episode it plays, the ones before the "
                   "teacher's own (DAgger's aggregate; default 0, all the rollout's)")  # fmt: skip
    p.add_argument("--engaged-share", type=float, default=d.engaged_share, metavar="P",
                   help="the share of each minibatch's windows drawn from those where the "
                   "teacher had an enemy in view (its aim; default 0: all alike)")  # fmt: skip
    p.add_argument("--prior-correction", type=float, default=d.prior_correction, metavar="T",
                   help="with --balance: after training, move the balanced branches' logits by T "
                   "* log(each label's share), giving back the teacher's base rates (logit "
                   "adjustment; 1 all the way; default 0, none)")  # fmt: skip
    p.add_argument("--held-out-every", type=int, default=d.held_out_every, metavar="N",
                   help="the held-out figures after each epoch from the window starting every N "
                   "steps of each held-out episode (8 with 8-step windows: each step once, an "
                   f"eighth of the cost; default {d.held_out_every}, every window)")  # fmt: skip
    p.add_argument("--regenerate-every", type=int, default=None, metavar="N",
                   help="the demonstrations' layouts: a new one every N episodes, 0 the "
                   "scenario's one layout for all (default the scenario's own)")  # fmt: skip
    p.add_argument("--no-objective", action="store_true",
                   help="ablation: the student reads no route hint where the scenario gives one "
                   "(the teacher plays as ever)")  # fmt: skip
    p.add_argument("--out", type=Path, required=True, help="the run folder (new or empty)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run, prog=p.prog)


def config_from_args(args: argparse.Namespace):
    """The run's config, every value checked (scenario and teacher made) before anything runs."""
    from hpsp.platform.env.scenario import ScenarioError, load_scenario
    from hpsp.training.imitation import ImitationConfig, check_teacher, student

    values = {key: getattr(args, "time_limit" if key == "time_limit_s" else key)
              for key in PARAMETERS}  # fmt: skip
    values["policies"] = parse_slots(args.slot)
    values["use_objective"] = not args.no_objective
    try:
        cfg = ImitationConfig(**values)
    except ValueError as e:
        key = next((k for k in values if f"'{k}'" in str(e)), None)
        option = OPTIONS.get(key, f"--{key.replace('_', '-')}") if key else None
        raise UsageError(f"{option}: {e}" if option else str(e)) from e
    with refused_as("--scenario", ScenarioError):
        load_scenario(cfg.scenario)
    with refused_as("--slot", ScenarioError):  # a slot the scenario lacks
        load_scenario(cfg.scenario, policies=cfg.policies)
    with refused_as("--teacher", ValueError):  # make_policy's error lists the policies
        check_teacher(cfg)
    if cfg.init:
        if not Path(cfg.init).is_file():
            raise UsageError(f"--init: no checkpoint at '{cfg.init}'")
        with refused_as("--init", ValueError):  # another network's shape
            student(cfg)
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
