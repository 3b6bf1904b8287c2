"""``hpsp run``: episodes of a scenario with any mix of policies; tables, summary, JSON and CSV."""

from __future__ import annotations

import argparse

from hpsp.training.commands.options import add_options, as_options, make_spec
from hpsp.training.specs import Backend


def register(sub: argparse._SubParsersAction) -> None:
    from hpsp.training.play import PlaySpec

    p = sub.add_parser(
        "run",
        help="run episodes of a scenario with any mix of policies and summarise them",
        description="Runs episodes of a scenario (seeds SEED, SEED+1, ...) with the policies "
        "given per slot, prints a table per episode and a summary with 95% confidence "
        "intervals, and writes episodes.csv, results.json and summary.png. 'fsm' is a defender "
        "in a slot that starts inside a room and a clearer in one that starts outside the "
        "building.",
    )
    add_options(p, PlaySpec)
    add_options(p, Backend)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--quiet", action="store_true", help="summary only, no per-episode tables")
    p.set_defaults(func=run, prog=p.prog)


def run(args: argparse.Namespace) -> int:
    from hpsp.training import evaluation as ev
    from hpsp.training.play import PlaySpec, play

    spec, backend = make_spec(PlaySpec, args), make_spec(Backend, args)
    shown = None if args.quiet else lambda e: print(ev.episode_table(e) + "\n")
    with as_options(PlaySpec, Backend):
        result = play(spec, backend, not args.no_progress, on_episode=shown, say=print)
    print_played(result)
    return 0


def print_played(result: dict) -> None:
    """The summary of a ``play`` job and the files it wrote."""
    from hpsp.training.evaluation import summary_table

    print(summary_table(result["summary"]))
    print(f"\nresults: {result['results']}\nepisodes: {result['episodes']}\n"
          f"summary figure: {result['figure']}")  # fmt: skip
    for film in result["videos"]:
        print(f"video: {film['path']} ({film['outcome']} after {film['time_s']:.2f} s)")
    for k in result["replayed_differently"]:
        print(f"warning: episode {k} played again differently; its trails show the replay")
    for path in result["trails"]:
        print(f"trails: {path}")
