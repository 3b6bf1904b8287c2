"""``hpsp train``: A3C (paper Algorithm 2) or PPO training of the memory-decision agent."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from hpsp.training.commands.options import add_options, as_options, given, make_spec
from hpsp.training.specs import Backend


def register(sub: argparse._SubParsersAction) -> None:
    from hpsp.training.a3c.config import PRESETS, A3CConfig

    p = sub.add_parser(
        "train",
        help="train the memory-decision agent with PPO or A3C",
        description="Trains the MDSL-A memory-decision network with PPO (the default, which "
        "learnt fastest per CPU-hour here) or A3C (--algo a3c, the paper's): WORKERS "
        "processes, each with its own environments, around one shared model. The run folder gets "
        "config.json, updates.csv, episodes.csv, TensorBoard logs in tb/, and the checkpoints "
        "latest.pt, previous.pt and best.pt (the best evaluation, --eval-mode; use it as a policy: "
        "--slot blue_0=ckpt:RUN/best.pt). Ctrl-C writes a checkpoint; --resume continues from "
        "it.",
    )
    add_options(p, A3CConfig)
    p.add_argument("--preset", choices=sorted(PRESETS),
                   help="named settings, which the options override (paper: "
                   f"{', '.join(f'{k} {v}' for k, v in PRESETS['paper'].items())})")  # fmt: skip
    p.add_argument("--out", type=Path, default=Path("runs/train"),
                   help="the run folder (default runs/train)")  # fmt: skip
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out, with its own config (and frames, unless "
                   "--frames sets another)")  # fmt: skip
    add_options(p, Backend)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run, prog=p.prog)


def config_from_args(args: argparse.Namespace):
    """The run's config, refused with the option's name before any process starts."""
    from hpsp.training.a3c.config import PRESETS, A3CConfig, check_scenarios

    cfg = make_spec(A3CConfig, args, PRESETS.get(args.preset))
    with as_options(A3CConfig):
        check_scenarios(cfg)
    return cfg


def run(args: argparse.Namespace) -> int:
    from hpsp.training.a3c.config import A3CConfig
    from hpsp.training.a3c.trainer import check_run, train

    cfg = config_from_args(args)
    with as_options(A3CConfig, flags={"out": "--out", "resume": "--resume"}):
        keep_frames = "frames" not in given(A3CConfig, args)  # resumed, to the run's own
        cfg = check_run(cfg, args.out, args.resume, keep_frames)
    out = args.out
    backend = make_spec(Backend, args)
    with as_options(Backend):
        backend.start()
    print(json.dumps(dataclasses.asdict(cfg), indent=2))
    if backend.backend == "ray":
        from hpsp.training.a3c.ray_backend import train as train_on_ray

        summary = train_on_ray(cfg, out, args.resume, not args.no_progress, backend.address)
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
