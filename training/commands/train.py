"""``hpsp train``: A3C training of the memory-decision agent on a scenario (paper Algorithm 2)."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from hpsp.training.commands import UsageError, output_dir, refused_as
from hpsp.training.commands.run import add_backend_options, parse_slots, start_backend

# The config's fields set by an option of the same name: (field, type, help). An option left
# out keeps the preset's value, else the config's default.
SETTINGS: tuple[tuple[str, type, str], ...] = (
    ("workers", int, "worker processes, 1-64"),
    ("envs_per_worker", int, "environments each worker steps side by side, inferred together"),
    ("frames", int, "ticks to train, frame skip counted"),
    (
        "mix",
        str,
        "scenarios whose episodes are mixed with --scenario's (comma separated): a worker's "
        "environments play them in turn; best.pt's evaluations play --scenario, '' none",
    ),
    ("seed", int, "the run's seed"),
    ("optimizer", str, "rmsprop or adam"),
    ("lr", float, "learning rate"),
    ("lr_warmup_updates", int, "updates over which the learning rate rises to --lr"),
    ("n_steps", int, "steps per rollout and environment"),
    ("gamma", float, "discount"),
    ("entropy_coef", float, "entropy bonus weight"),
    ("value_coef", float, "value loss weight"),
    ("max_grad_norm", float, "gradients clipped to this norm"),
    (
        "actions",
        str,
        "combos: one head over the paper's action combinations (Table 5); branches: a head "
        "per action branch (kickstarting and --init of an imitation need it)",
    ),
    ("memory_steps", int, "K, the steps remembered (0, 3, 5)"),
    ("memory_stride", int, "steps between remembered ones (9: about a second apart)"),
    ("regenerate_every", int, "a new layout every N episodes, 0 the scenario's one for all"),
    ("checkpoint_every_frames", int, "frames between checkpoints"),
    ("eval_every_frames", int, "frames between evaluations for best.pt"),
    ("eval_episodes", int, "episodes an evaluation plays, 0 for none"),
    ("eval_mode", str, "how the policy acts in evaluations: sample (as it trained) or greedy"),
    (
        "kickstart_teacher",
        str,
        "kickstarting: a policy (fsm-clearer) whose action in each "
        "state the learner visits is learnt alongside the return, '' none",
    ),
    ("kickstart_coef", float, "kickstarting: the teacher's weight in the loss at the start"),
    ("kickstart_frames", int, "kickstarting: frames over which that weight fades to the floor"),
    ("kickstart_floor", float, "kickstarting: the weight it fades to and keeps"),
    (
        "kickstart_balance",
        str,
        "kickstarting: action branches (weapon, comma separated) whose teacher's "
        "values count alike however rare, '' none",
    ),
    (
        "kickstart_branches",
        str,
        "kickstarting: the action branches the teacher teaches (move,turn, comma separated; "
        "the others are left to the return), '' all",
    ),
)

# config fields whose option takes one of a few values
CHOICES = {
    "optimizer": ("rmsprop", "adam"),
    "actions": ("combos", "branches"),
    "eval_mode": ("sample", "greedy"),
}
# config fields whose option is not named after them
OPTIONS = {"policies": "--slot", "rewards": "--reward"}


def register(sub: argparse._SubParsersAction) -> None:
    from hpsp.training.a3c.config import PRESETS, A3CConfig

    d = A3CConfig()
    p = sub.add_parser(
        "train",
        help="train the memory-decision agent with A3C",
        description="Trains the MDSL-A memory-decision network with A3C: WORKERS processes, "
        "each with its own environment, around one shared model. The run folder gets "
        "config.json, updates.csv, episodes.csv, TensorBoard logs in tb/, and the checkpoints "
        "latest.pt, previous.pt and best.pt (the best evaluation, --eval-mode; use it as a policy: "
        "--slot blue_0=ckpt:RUN/best.pt). Ctrl-C writes a checkpoint; --resume continues from "
        "it.",
    )
    p.add_argument("--scenario", default=d.scenario, help=f"scenario (default {d.scenario})")
    p.add_argument("--out", type=Path, default=Path("runs/train"), help="the run folder")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--init", type=Path, metavar="CKPT",
                   help="start from this checkpoint's weights (arena -> building; one "
                        "without the objective fits a run with it)")  # fmt: skip
    p.add_argument("--encoders", type=Path, metavar="DIR",
                   help="encoders from an hpsp pretrain folder (Algorithm 1)")  # fmt: skip
    p.add_argument("--freeze-encoders", action="store_true",
                   help="keep the pretrained encoders as they are (else fine-tuned)")  # fmt: skip
    p.add_argument("--preset", choices=sorted(PRESETS),
                   help="named settings, which the options below override (paper: "
                   f"{', '.join(f'{k} {v}' for k, v in PRESETS['paper'].items())})")  # fmt: skip
    for field, kind, what in SETTINGS:
        default = getattr(d, field)
        shown = ("the scenario's own" if default is None else f"{default:,}" if kind is int
                 else f"{default:g}" if kind is float else default or "none")  # fmt: skip
        p.add_argument(f"--{field.replace('_', '-')}", type=kind, default=None,
                       choices=CHOICES.get(field),
                       help=f"{what} (default {shown})")  # fmt: skip
    p.add_argument("--slot", action="append", default=[], metavar="SLOT=POLICY",
                   help="drive another slot (red_0) or slot group (red) with a policy, "
                        "e.g. red=fsm-defender:normal: the opponents to train against")  # fmt: skip
    p.add_argument("--reward", action="append", default=[], metavar="TERM=WEIGHT",
                   help="weigh a reward term other than the scenario's [rewards] table "
                        "does, e.g. timeout=-2 (running out of time charged as a failed "
                        "mission)")  # fmt: skip
    p.add_argument("--no-audio", action="store_true", help="ablation: no audio input")
    p.add_argument("--no-features", action="store_true", help="ablation: no game features")
    p.add_argument("--no-objective", action="store_true",
                   help="ablation: no route hint where the scenario gives one")  # fmt: skip
    p.add_argument("--no-render", action="store_true", help="zero images (smoke runs)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_backend_options(p, "the workers")
    p.set_defaults(func=run, prog=p.prog)


def config_from_args(args: argparse.Namespace):
    """The run's config, refused with the option's name before any process starts."""
    from hpsp.platform.env.scenario import ScenarioError, load_scenario
    from hpsp.training.a3c.config import make_config, run_scenarios

    with refused_as("--scenario", ScenarioError):
        load_scenario(args.scenario)
    policies = parse_slots(args.slot)
    with refused_as("--slot", ScenarioError):
        scenario = load_scenario(args.scenario, policies=policies)
    if len(scenario.learned_slots) != 1:
        raise UsageError(
            f"--scenario '{args.scenario}' has {len(scenario.learned_slots)} learned slots; "
            "training drives exactly one"
        )
    values = {field: getattr(args, field) for field, _, _ in SETTINGS}
    values = {k: v for k, v in values.items() if v is not None} | {
        "scenario": args.scenario,
        "use_audio": not args.no_audio,
        "use_features": not args.no_features,
        "use_objective": not args.no_objective,
        "render": not args.no_render,
        "policies": policies,
        "rewards": parse_rewards(args.reward),
    }
    if args.init is not None:
        values["init"] = str(args.init)
    if args.encoders is not None:
        values["encoders"] = str(args.encoders)
    elif args.freeze_encoders:
        raise UsageError("--freeze-encoders: give the pretrained encoders with --encoders DIR")
    values["freeze_encoders"] = args.freeze_encoders
    try:
        cfg = make_config(args.preset, **values)
    except ValueError as e:
        option = next((OPTIONS.get(k, f"--{k.replace('_', '-')}")
                       for k in values if f"'{k}'" in str(e)), None)  # fmt: skip
        raise UsageError(f"{option}: {e}" if option else str(e)) from e
    for mixed in run_scenarios(cfg)[1:]:
        with refused_as("--mix", ScenarioError):
            slots = load_scenario(mixed, policies=policies).learned_slots
        if len(slots) != 1:
            raise UsageError(f"--mix: '{mixed}' has {len(slots)} learned slots; training drives "
                             "exactly one")  # fmt: skip
    return cfg


def parse_rewards(pairs: list[str]) -> dict[str, float]:
    """``--reward TERM=WEIGHT`` options as {term: weight}; the config checks the terms."""
    weights = {}
    for pair in pairs:
        term, sep, weight = pair.partition("=")
        try:
            if not (sep and term.strip()):
                raise ValueError(pair)
            weights[term.strip()] = float(weight)
        except ValueError:
            raise UsageError(
                f"--reward must be TERM=WEIGHT (e.g. timeout=-2), got '{pair}'"
            ) from None
    return weights


def run(args: argparse.Namespace) -> int:
    from hpsp.training.a3c.runfolder import load_training_checkpoint, resumed_config
    from hpsp.training.a3c.setup import NetworkSpec, initial_network, make_env, run_envs
    from hpsp.training.a3c.trainer import train

    cfg = config_from_args(args)
    if cfg.mix and not args.resume:
        with refused_as("--mix", ValueError), run_envs(cfg):
            pass
    if not args.resume and (cfg.init or cfg.encoders):
        env, spec = make_env(cfg), NetworkSpec.of(cfg)
        try:  # each checked alone, so that the error names its option
            with refused_as("--init", ValueError):
                initial_network(dataclasses.replace(spec, encoders=""), env)
            with refused_as("--encoders", ValueError):
                initial_network(dataclasses.replace(spec, init=""), env)
        finally:
            env.close()
    out = output_dir(args.out)
    if args.resume:  # the run's own config goes on (its frames from --frames)
        with refused_as("--resume", ValueError):
            payload, _ = load_training_checkpoint(out)
        cfg = resumed_config(payload, cfg.frames)
    elif (out / "latest.pt").exists():
        raise UsageError(f"--out '{out}' already holds a run: give --resume or another --out")
    start_backend(args.backend, args.address)
    print(json.dumps(dataclasses.asdict(cfg), indent=2))
    if args.backend == "ray":
        from hpsp.training.a3c.ray_backend import train as train_on_ray

        summary = train_on_ray(cfg, out, args.resume, not args.no_progress, args.address)
    else:
        summary = train(cfg, out, resume=args.resume, progress=not args.no_progress)
    print(summary_table(summary))
    best = out / "best.pt" if (out / "best.pt").exists() else out / "latest.pt"
    print(f"checkpoint: {best}  (use it: --slot blue_0=ckpt:{best})")
    return 130 if summary["interrupted"] else 0  # the shell's code for a run stopped by Ctrl-C


def summary_table(s: dict) -> str:
    """The end-of-run summary a person reads."""
    rows = [
        ("frames", f"{s['frames']:,}"),
        ("updates", f"{s['updates']:,}"),
        ("episodes", f"{s['episodes']:,}"),
        ("wall time", f"{s['seconds'] / 60:.1f} min ({s['fps']:,.0f} frames/s)"),
        ("return, first -> last 100", f"{s['first_return']:.3f} -> {s['recent_return']:.3f}"),
        ("kills, first -> last 100", f"{s['first_kills']:.3f} -> {s['recent_kills']:.3f}"),
        (
            f"{s['eval_mode']} evaluation: return, kills",
            f"{s['eval_return']:.3f}, {s['eval_kills']:.3f}",
        ),
        ("best evaluation return", f"{s['best_eval_return']:.3f}"),
        ("worker restarts", str(s["restarts"])),
        ("skipped updates (non-finite loss)", str(s["skipped_updates"])),
    ]
    if s["interrupted"]:
        rows.append(("stopped", "interrupted (Ctrl-C): resume with --resume"))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
