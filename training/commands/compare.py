"""``hpsp compare``: two policies in one slot over the same seeds; paired differences, JSON, CSV."""

from __future__ import annotations

import argparse
import sys

from hpsp.training.commands.options import add_options, as_options, make_spec
from hpsp.training.specs import Backend


def register(sub: argparse._SubParsersAction) -> None:
    from hpsp.training.compare import JOURNAL, CompareSpec

    p = sub.add_parser(
        "compare",
        help="compare two policies in one slot over the same seeds (paired)",
        description="Plays TRIALS paired trials: trial k runs seed SEED+k once with policy A "
        "in the slot given by --in and once with policy B, every other slot unchanged. Prints "
        "each policy's kills, task time (a failure counts at the time limit), time over "
        "successes alone, survival and ammunition used with 95% intervals, and the differences "
        "B - A and (B - A) / A with 95% intervals from the paired trials; writes compare.json, "
        "compare.csv and compare.png. Cut off, it goes on where it stopped when run again with "
        f"the same --out (the episodes played so far are kept in {JOURNAL} there until the "
        "results are written).",
    )
    add_options(p, CompareSpec)
    add_options(p, Backend)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run, prog=p.prog)


def run(args: argparse.Namespace) -> int:
    from hpsp.training.compare import CompareSpec, compare_policies, compare_table

    spec, backend = make_spec(CompareSpec, args), make_spec(Backend, args)
    try:
        with as_options(CompareSpec, Backend):
            result = compare_policies(spec, backend, not args.no_progress, say=print)
    except KeyboardInterrupt as e:
        kept = getattr(e, "journal", "the output folder")
        print(f"\ninterrupted: the episodes played so far are kept in {kept}; the same command "
              "goes on from there", file=sys.stderr)  # fmt: skip
        return 130  # the shell's code for a command stopped by Ctrl-C
    print(compare_table(result["comparison"]))
    print(f"\ncomparison: {result['json']}\ntrials: {result['csv']}\nfigure: {result['figure']}")
    for side, film in result["videos"]:
        print(f"video {side}: {film['path']} ({film['outcome']} after {film['time_s']:.2f} s)")
    return 0
