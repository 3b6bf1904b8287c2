"""``hpsp plot``: learning curves of training runs on one figure, as PNG and SVG."""

from __future__ import annotations

import argparse
from pathlib import Path

from hpsp.training.commands import UsageError, output_dir

# The option that gives each parameter of hpsp.training.plots.prepare, to name it in errors.
OPTIONS = {"runs": "RUN", "out": "--out", "metrics": "--metric", "smooth": "--smooth",
           "labels": "--label", "x": "--x"}  # fmt: skip


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plot",
        help="plot learning curves of training runs (return and kills against frames)",
        description="Plots the learning curves of one or more training runs (folders made by "
        "hpsp train) on one figure, one panel per metric of their episodes.csv against "
        "frames: each run in its own colour, every episode a faint point and a line for the "
        "mean of the last N episodes. Writes FILE.png and FILE.svg beside it.",
    )
    p.add_argument("runs", nargs="+", metavar="RUN", help="a training run folder")
    p.add_argument("--out", type=Path, required=True, metavar="FILE.png",
                   help="the PNG to write; the SVG gets the same name")  # fmt: skip
    p.add_argument("--metric", action="append", metavar="COLUMN",
                   help="a numeric column of episodes.csv to plot, one panel each (repeatable; "
                   "default return and kills; e.g. deaths, hits, shots, task_time_s)")  # fmt: skip
    p.add_argument("--smooth", type=int, default=None, metavar="N",
                   help="episodes in the moving average, >= 1 and at most the shortest run's "
                   "(default per run: a tenth of its episodes up to 50, a hundredth beyond "
                   "5,000)")  # fmt: skip
    p.add_argument("--label", action="append", metavar="NAME",
                   help="the legend's name of each run, in order (repeat once per run; "
                   "default the run folder's name)")  # fmt: skip
    p.add_argument("--mean", action="store_true",
                   help="draw the runs that share a --label (seeds of one configuration) as one "
                   "curve: the mean of their moving averages over the frames they all cover, "
                   "shaded from the lowest run to the highest")  # fmt: skip
    p.add_argument("--x", choices=("frames", "wall_s"), default="frames",
                   help="draw against frames (default) or the runs' wall time (wall_s, in "
                   "minutes: learning per CPU-hour)")  # fmt: skip
    p.set_defaults(func=run, prog=p.prog)


def run(args: argparse.Namespace) -> int:
    from hpsp.training import plots

    try:
        request = plots.prepare(
            args.runs,
            args.out,
            metrics=args.metric or plots.DEFAULT_METRICS,
            smooth=args.smooth,
            labels=args.label,
            mean=args.mean,
            x=args.x,
        )
    except plots.PlotInputError as e:
        raise UsageError(f"{OPTIONS[e.parameter]}: {e.reason}") from e
    output_dir(request.out.parent)
    paths = plots.draw(request)
    for label, log, window in zip(request.labels, request.logs, request.windows_episodes,
                                  strict=True):  # fmt: skip
        print(f"{label}: {len(log.columns['frames'])} episodes, mean of the last {window}")
    print("\n".join(str(p) for p in paths))
    return 0
