"""``hpsp train``: A3C training of the memory-decision agent on a scenario (paper Algorithm 2)."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from hpsp.training.commands import UsageError, output_dir, refused_as


def register(sub: argparse._SubParsersAction) -> None:
    from hpsp.training.a3c.config import PRESETS, A3CConfig

    d = A3CConfig()
    p = sub.add_parser(
        "train",
        help="train the memory-decision agent with A3C",
        description="Trains the MDSL-A memory-decision network with A3C: WORKERS processes, "
        "each with its own environment, around one shared model. The run folder gets "
        "config.json, updates.csv, episodes.csv, TensorBoard logs in tb/, and the checkpoints "
        "latest.pt, previous.pt and best.pt (the best greedy evaluation; use it as a policy: "
        "--slot blue_0=ckpt:RUN/best.pt). Ctrl-C writes a checkpoint; --resume continues from "
        "it.",
    )
    p.add_argument("--scenario", default=d.scenario, help=f"scenario (default {d.scenario})")
    p.add_argument("--workers", type=int, default=d.workers, help="worker processes, 1-64")
    p.add_argument("--envs-per-worker", type=int, default=d.envs_per_worker,
                   help="environments each worker steps side by side and infers together, 1-64 "
                   f"(default {d.envs_per_worker})")  # fmt: skip
    p.add_argument("--frames", type=int, default=d.frames, help="ticks to train, frame skip "
                   f"counted (default {d.frames:,})")  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("runs/train"), help="the run folder")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--init", type=Path, metavar="CKPT",
                   help="start from this checkpoint's weights (arena -> building)")  # fmt: skip
    p.add_argument("--encoders", type=Path, metavar="DIR",
                   help="encoders from an hpsp pretrain folder (Algorithm 1)")  # fmt: skip
    p.add_argument(
        "--freeze-encoders",
        action="store_true",
        help="keep the pretrained encoders as they are (default: fine-tune them)",
    )
    p.add_argument("--preset", choices=sorted(PRESETS), help="named settings (paper: RMSProp 1e-5)")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--lr", type=float, default=None, help=f"learning rate (default {d.lr:g})")
    p.add_argument("--optimizer", choices=("rmsprop", "adam"), default=None)
    p.add_argument("--n-steps", type=int, default=d.n_steps, help="steps per update")
    for name, what in (("gamma", "discount"), ("entropy_coef", "entropy bonus weight"),
                       ("value_coef", "value loss weight"),
                       ("max_grad_norm", "gradients clipped to this norm")):  # fmt: skip
        p.add_argument(f"--{name.replace('_', '-')}", type=float, default=getattr(d, name),
                       help=f"{what} (default {getattr(d, name):g})")  # fmt: skip
    p.add_argument("--memory-steps", type=int, default=d.memory_steps, help="K (0, 3, 5)")
    p.add_argument("--memory-stride", type=int, default=d.memory_stride)
    p.add_argument("--no-audio", action="store_true", help="ablation: no audio input")
    p.add_argument("--no-features", action="store_true", help="ablation: no game features")
    p.add_argument("--no-render", action="store_true", help="zero images (smoke runs)")
    p.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every_frames,
                   help="frames between checkpoints")  # fmt: skip
    p.add_argument("--eval-every", type=int, default=d.eval_every_frames,
                   help="frames between greedy evaluations for best.pt")  # fmt: skip
    p.add_argument("--eval-episodes", type=int, default=d.eval_episodes,
                   help=f"episodes a greedy evaluation plays, 0 for none (default "
                   f"{d.eval_episodes})")  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run, prog=p.prog)


def config_from_args(args: argparse.Namespace):
    """The run's config, refused with the option's name before any process starts."""
    from hpsp.platform.env.scenario import ScenarioError, load_scenario
    from hpsp.training.a3c.config import make_config

    with refused_as("--scenario", ScenarioError):
        scenario = load_scenario(args.scenario)
    if len(scenario.learned_slots) != 1:
        raise UsageError(
            f"--scenario '{args.scenario}' has {len(scenario.learned_slots)} learned slots; "
            "training drives exactly one"
        )
    values = {
        "scenario": args.scenario,
        "workers": args.workers,
        "envs_per_worker": args.envs_per_worker,
        "frames": args.frames,
        "seed": args.seed,
        "n_steps": args.n_steps,
        "gamma": args.gamma,
        "entropy_coef": args.entropy_coef,
        "value_coef": args.value_coef,
        "max_grad_norm": args.max_grad_norm,
        "memory_steps": args.memory_steps,
        "memory_stride": args.memory_stride,
        "use_audio": not args.no_audio,
        "use_features": not args.no_features,
        "render": not args.no_render,
        "checkpoint_every_frames": args.checkpoint_every,
        "eval_every_frames": args.eval_every,
        "eval_episodes": args.eval_episodes,
    }
    if args.init is not None:
        values["init"] = str(args.init)
    if args.encoders is not None:
        values["encoders"] = str(args.encoders)
    elif args.freeze_encoders:
        raise UsageError("--freeze-encoders: give the pretrained encoders with --encoders DIR")
    values["freeze_encoders"] = args.freeze_encoders
    for key in ("lr", "optimizer"):
        if getattr(args, key) is not None:
            values[key] = getattr(args, key)
    try:
        return make_config(args.preset, **values)
    except ValueError as e:
        option = next((f"--{k.replace('_', '-')}" for k in values if f"'{k}'" in str(e)), None)
        raise UsageError(f"{option}: {e}" if option else str(e)) from e


def run(args: argparse.Namespace) -> int:
    from hpsp.training.a3c.trainer import initial_network, load_training_checkpoint, make_env, train

    cfg = config_from_args(args)
    if not args.resume and (cfg.init or cfg.encoders):
        env = make_env(cfg)
        try:  # each checked alone, so that the error names its option
            with refused_as("--init", ValueError):
                initial_network(dataclasses.replace(cfg, encoders=""), env)
            with refused_as("--encoders", ValueError):
                initial_network(dataclasses.replace(cfg, init=""), env)
        finally:
            env.close()
    out = output_dir(args.out)
    if args.resume:
        with refused_as("--resume", ValueError):
            load_training_checkpoint(out)
    elif (out / "latest.pt").exists():
        raise UsageError(f"--out '{out}' already holds a run: give --resume or another --out")
    print(json.dumps(dataclasses.asdict(cfg), indent=2))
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
        ("greedy evaluation: return, kills", f"{s['eval_return']:.3f}, {s['eval_kills']:.3f}"),
        ("best evaluation return", f"{s['best_eval_return']:.3f}"),
        ("worker restarts", str(s["restarts"])),
        ("skipped updates (non-finite loss)", str(s["skipped_updates"])),
    ]
    if s["interrupted"]:
        rows.append(("stopped", "interrupted (Ctrl-C): resume with --resume"))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
