"""``hpsp experiment``: an experiment file's training runs, evaluations and figures, resumed."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hpsp.training.commands import UsageError, check_number, output_dir, refused_as


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "experiment",
        help="run an experiment: its training runs, paired evaluations and figures",
        description="Runs an experiment file (a shipped name, see --list, or the path of a "
        ".toml file): does its imitations (hpsp imitate; again only when the spec changed), "
        "trains its runs (a finished run is kept, an unfinished one resumed from its "
        "checkpoint), plays its paired evaluations as hpsp compare does (again only when their "
        "inputs changed: the spec, a run's frames, an imitation, the FSM agents' code, or when "
        "named in --replay; one played with an older simulator is marked as such), draws its "
        "learning curves and writes results.md with the tables, the figures and the time each "
        "step took. Ctrl-C stops it with a checkpoint; the same command goes on from there.",
    )
    p.add_argument("experiment", nargs="?", metavar="NAME", help="experiment name or file")
    p.add_argument("--list", action="store_true", help="list the shipped experiments")
    p.add_argument("--dry-run", action="store_true", help="say what would run, run nothing")
    p.add_argument("--runs", type=Path, metavar="DIR",
                   help="the run folders' parent (default runs/experiments/NAME)")  # fmt: skip
    p.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="figures, comparisons and results.md (default docs/experiments/NAME)",
    )
    p.add_argument("--workers", type=int, default=1,
                   help="processes the evaluations play in (default 1)")  # fmt: skip
    p.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="training runs at a time, each in its own process pinned to a core of its own "
        "(default 1); their output goes to each run's experiment.log",
    )
    p.add_argument(
        "--replay",
        action="append",
        default=[],
        metavar="NAME",
        help="play evaluation NAME again even if its inputs are unchanged (after a change to "
        "the simulator, say); repeat for more",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run, prog=p.prog)


def run(args: argparse.Namespace) -> int:
    from hpsp.training import experiments as ex

    if args.list:
        for name in ex.experiment_names():
            print(f"{name:24s} {ex.load_experiment(name).description.strip().splitlines()[0]}")
        return 0
    if args.experiment is None:
        raise UsageError("NAME: give an experiment (hpsp experiment --list shows them)")
    check_number("--workers", args.workers, 1)
    check_number("--jobs", args.jobs, 1)
    with refused_as("NAME", ValueError):  # an unknown name or a malformed file
        exp = ex.load_experiment(args.experiment)
    with refused_as(None, ValueError):  # it names --replay
        ex.check_replay(exp, args.replay)
    plan = ex.plan_for(exp, args.runs, args.out)
    rows = ex.steps(plan, args.replay)
    width = max(len(name) for _, name, _ in rows)
    for kind, name, what in rows:
        print(f"{kind:10s} {name:{width}s}  {what}")
    if args.dry_run:
        return 0
    output_dir(plan.runs, "--runs")
    output_dir(plan.out, "--out")
    try:
        ex.run_experiment(args.experiment, plan.runs, plan.out, args.workers,
                          not args.no_progress, args.jobs, args.replay)  # fmt: skip
    except KeyboardInterrupt:
        print("interrupted: the same command resumes the experiment", file=sys.stderr)
        return 130
    except ex.RunFailedError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return 0
