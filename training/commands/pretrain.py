"""``hpsp pretrain``: the encoders pretrained as autoencoders on random traversal (Algorithm 1)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hpsp.training.commands import new_output_dir
from hpsp.training.commands.options import add_options, as_options, make_spec


def register(sub: argparse._SubParsersAction) -> None:
    from hpsp.training.pretrain import PretrainConfig

    p = sub.add_parser(
        "pretrain",
        help="pretrain the image and audio encoders as autoencoders",
        description="Pretrains the memory-decision network's image and audio encoders as "
        "autoencoders (MDSL-A Algorithm 1): a random walk drives the scenario's learned slot "
        "through SEEDS layouts of its world, and the first-person images and audio it meets "
        "train the encoders and their decoders (Adam, mean squared error); the end of each "
        "layout's walk is held out. The folder --out gets encoders.pt, loss.csv, loss.png and "
        "loss.svg, reconstructions.png and config.json.",
    )
    add_options(p, PretrainConfig)
    p.add_argument("--out", type=Path, required=True, help="the run folder (new or empty)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run, prog=p.prog)


def config_from_args(args: argparse.Namespace):
    """The run's config, every value checked (the scenario loaded) before anything runs."""
    from hpsp.training.pretrain import PretrainConfig, check_config

    cfg = make_spec(PretrainConfig, args)
    with as_options(PretrainConfig):
        check_config(cfg)
    return cfg


def run(args: argparse.Namespace) -> int:
    from hpsp.training.pretrain import pretrain

    cfg = config_from_args(args)
    out = new_output_dir(args.out)
    print(json.dumps(cfg.as_dict(), indent=2))
    summary = pretrain(cfg, out, progress=not args.no_progress)
    first, last = summary["initial"], summary["final"]
    print(
        f"pretrained on {summary['observations']:,} observations ({summary['heldout']:,} held "
        f"out) in {summary['steps']:,} steps{' (interrupted)' if summary['interrupted'] else ''}"
    )
    for key, name in (("image_mse", "image"), ("audio_mse", "audio")):
        ratio = last[key] / first[key] if first[key] > 0 else float("nan")
        print(f"held-out {name} MSE {first[key]:.5f} -> {last[key]:.5f} ({ratio:.2f}x)")
    print(f"encoders: {out / 'encoders.pt'}  (figures: {out / 'loss.png'}, "
          f"{out / 'reconstructions.png'})")  # fmt: skip
    return 0
