"""``hpsp pretrain``: the encoders pretrained as autoencoders on random traversal (Algorithm 1)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hpsp.training.commands import UsageError, new_output_dir, refused_as

# PretrainConfig's parameters that options set; parameter batch_size is option --batch-size.
PARAMETERS = ("scenario", "frames", "seeds", "epochs", "batch_size", "lr", "seed")


def register(sub: argparse._SubParsersAction) -> None:
    from hpsp.training.pretrain import PretrainConfig

    d = PretrainConfig()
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
    p.add_argument("--scenario", default=d.scenario,
                   help=f"scenario to walk, one learned slot (default {d.scenario})")  # fmt: skip
    p.add_argument("--frames", type=int, default=d.frames,
                   help="ticks of random walk to collect, frame skip counted as hpsp train "
                   "counts them: one observation every frame_skip ticks, shared out over the "
                   f"layouts (default {d.frames:,})")  # fmt: skip
    p.add_argument("--out", type=Path, required=True, help="the run folder (new or empty)")
    p.add_argument("--seeds", type=int, default=d.seeds,
                   help="layouts walked: the scenario's layout_seed and the ones after it "
                   f"(default {d.seeds})")  # fmt: skip
    p.add_argument("--epochs", type=int, default=d.epochs, help=f"default {d.epochs}")
    p.add_argument("--batch-size", type=int, default=d.batch_size,
                   help=f"observations a minibatch (default {d.batch_size})")  # fmt: skip
    p.add_argument(
        "--lr", type=float, default=d.lr, help=f"Adam's learning rate (default {d.lr:g})"
    )
    p.add_argument("--seed", type=int, default=d.seed,
                   help="seeds the walk, the initial weights and the minibatch order")  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run, prog=p.prog)


def config_from_args(args: argparse.Namespace):
    """The run's config, every value checked (the scenario loaded) before anything runs."""
    from hpsp.platform.env.scenario import ScenarioError, load_scenario
    from hpsp.training.pretrain import PretrainConfig, check_scenario, layout_steps

    values = {key: getattr(args, key) for key in PARAMETERS}
    try:
        cfg = PretrainConfig(**values)
    except ValueError as e:
        option = next((f"--{k.replace('_', '-')}" for k in values if f"'{k}'" in str(e)), None)
        raise UsageError(f"{option}: {e}" if option else str(e)) from e
    with refused_as("--scenario", ScenarioError):
        scenario = load_scenario(cfg.scenario)
    with refused_as("--scenario", ValueError):
        check_scenario(scenario)
    with refused_as("--frames", ValueError):
        layout_steps(cfg, scenario.frame_skip)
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
