"""``hpsp compare``: two policies in one slot over the same seeds; paired differences, JSON, CSV."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from hpsp.platform.video import FRAME_SIZE
from hpsp.training.commands import UsageError, check_number, output_dir, refused_as
from hpsp.training.commands.run import (
    SLOT_HELP,
    add_backend_options,
    parse_slots,
    prepare,
    start_backend,
)
from hpsp.training.videos import DEFAULT_SIZE, parse_size, render_episodes

JOURNAL = "trials.partial.jsonl"  # the episodes played so far, in --out, until it is done


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare",
        help="compare two policies in one slot over the same seeds (paired)",
        description="Plays TRIALS paired trials: trial k runs seed SEED+k once with policy A "
        "in the slot given by --in and once with policy B, every other slot unchanged. Prints "
        "each policy's kills, task time (a failure counts at the time limit), time over "
        "successes alone, survival and "
        "ammunition used with 95% intervals, and the differences B - A and (B - A) / A with "
        "95% intervals from the paired trials; writes compare.json, compare.csv and compare.png. "
        "Cut off, it goes on where it stopped when run again with the same --out (the "
        f"episodes played so far are kept in {JOURNAL} there until the results are written).",
    )
    p.add_argument("scenario", help="a shipped scenario name or the path of a .toml file")
    p.add_argument(
        "--in", dest="compared_slot", required=True, metavar="SLOT", help="the slot compared"
    )
    p.add_argument(
        "--a", dest="policy_a", required=True, metavar="POLICY", help="policy A, the baseline"
    )
    p.add_argument("--b", dest="policy_b", required=True, metavar="POLICY", help="policy B")
    p.add_argument("--trials", type=int, default=500, help="paired trials, >= 1 (default 500)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first trial, >= 0")
    p.add_argument(
        "--slot",
        action="append",
        default=[],
        metavar="SLOT=POLICY",
        help=f"the other slots, as in hpsp run: {SLOT_HELP}",
    )
    p.add_argument("--workers", type=int, default=1, help="processes to run episodes in, >= 1")
    add_backend_options(p, "the trials")
    p.add_argument("--time-limit", type=float, default=None, help="override time_limit_s")
    p.add_argument("--out", type=Path, default=None, help="output folder (runs/compare/SCENARIO)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    v = p.add_argument_group("videos")
    v.add_argument("--video", type=Path, default=None, metavar="DIR",
                   help="film the first trials of both sides into DIR")  # fmt: skip
    v.add_argument("--video-episodes", type=int, default=1, metavar="K",
                   help="trials to film per side, >= 1")  # fmt: skip
    v.add_argument("--video-size", default=DEFAULT_SIZE, help="frame WIDTHxHEIGHT, even")
    p.set_defaults(func=run, prog=p.prog)


def compare_scenario(
    scenario: str,
    slot: str,
    policy_a: str,
    policy_b: str,
    others: dict[str, str] | None = None,
    trials: int = 500,
    seed: int = 0,
    workers: int = 1,
    time_limit_s: float | None = None,
    out: Path | None = None,
    progress: bool = True,
    video: Path | None = None,
    video_episodes: int = 1,
    video_size: tuple[int, int] = FRAME_SIZE,
    backend: str = "local",
    address: str | None = None,
    journal: Path | None = None,
) -> dict[str, Any]:
    """Checks every input, plays the paired trials, prints the table, writes JSON and CSV.

    Every input is checked, and ``out`` created, before the first episode, so a bad one costs
    nothing; errors name the command-line option.

    Args:
        scenario: a shipped scenario name or the path of a .toml file.
        slot: the slot compared (``blue_0``).
        policy_a: the baseline's policy name.
        policy_b: the other policy name.
        others: policy per other slot or slot group, as ``hpsp run --slot`` takes them.
        trials: paired trials, at least 1.
        seed: seed of the first trial, at least 0.
        workers: processes to play in, at least 1; the results do not depend on it.
        time_limit_s: overrides the scenario's time limit.
        out: output folder (default runs/compare/SCENARIO).
        progress: show a progress bar.
        video: a folder to film the first ``video_episodes`` trials of each side into,
            following the compared slot, at ``video_size``.
        backend: ``local`` processes or ``ray`` actors; the results do not depend on it.
        address: with ``backend="ray"``, the cluster (``auto`` or ``HOST:PORT``); None
            starts a local one.
        journal: the file finished episodes are kept in until the results are written (default
            ``out/trials.partial.jsonl``): a comparison cut off goes on from there when run
            again, playing only the episodes it lacks (those whose scenario, checkpoints or
            hpsp code changed are played again).

    Returns:
        The comparison document (``hpsp.training.compare.compare``) and the paths written
        (``json``, ``csv``).

    Raises:
        UsageError: a bad input, named as its command-line option; nothing is written.
    """
    from hpsp.platform.env.scenario import ScenarioError, load_scenario, with_policies
    from hpsp.training import compare as cmp
    from hpsp.training.figures import summary_figure

    others = dict(others or {})
    check_number("--trials", trials, 1)
    check_number("--seed", seed, 0)
    check_number("--workers", workers, 1)
    with refused_as(None, ScenarioError):
        s = load_scenario(scenario)
    if slot not in s.slot_names:
        raise UsageError(f"--in must be one of the slots {s.slot_names}, got '{slot}'")
    if slot in others:
        raise UsageError(f"--slot {slot}: that slot is the one compared; give it --a and --b")
    for option, policy in (("--a", policy_a), ("--b", policy_b)):
        with refused_as(option, ValueError):  # make_policy's error for an unknown name
            cmp.check_policy(policy, slot, s)
    # Each side checked as hpsp run checks a run (other slots, learned slots, time limit);
    # both then play with the same observation settings, the fuller if they differ.
    sides = [prepare(scenario, others | {slot: p}, time_limit_s) for p in (policy_a, policy_b)]
    base = max(sides, key=lambda v: (v.observation.render, v.observation.audio))
    if video is not None:
        check_number("--video-episodes", video_episodes, 1, trials)
        video = output_dir(video, "--video")
    out = output_dir(out if out is not None else Path("runs/compare") / s.name)
    journal = Path(journal) if journal is not None else out / JOURNAL
    start_backend(backend, address)
    print(f"playing {trials} trials with {policy_a} (A), then with {policy_b} (B), in {slot}")
    if journal.is_file():
        print(f"going on from {journal}: the episodes played there before are kept")
    try:
        doc = cmp.compare(base, slot, policy_a, policy_b, trials, seed, workers, progress, backend,
                          journal)  # fmt: skip
    except KeyboardInterrupt:
        print(f"\ninterrupted: the episodes played so far are kept in {journal}; the same "
              "command goes on from there", file=sys.stderr)  # fmt: skip
        raise
    print(cmp.compare_table(doc))
    paths = cmp.write_compare(doc, out)
    labels = {f"{side}: {doc['summaries'][side]['policy']}": doc["summaries"][side]
              for side in cmp.SIDES}  # fmt: skip
    paths["figure"] = summary_figure(
        labels, out / "compare.png", f"{s.name}, {slot}: {trials} trials"
    )
    journal.unlink(missing_ok=True)  # the results are written
    print(f"\ncomparison: {paths['json']}\ntrials: {paths['csv']}\nfigure: {paths['figure']}")
    if video is not None:
        paths["videos"] = []
        for side, policy in zip(cmp.SIDES, (policy_a, policy_b), strict=True):
            variant = with_policies(base, {slot: policy})
            jobs = [(k, seed + k, video / f"{side}_trial{k}_seed{seed + k}.mp4")
                    for k in range(video_episodes)]  # fmt: skip
            for film in render_episodes(variant, slot, jobs, video_size, progress=progress):
                paths["videos"].append(film["path"])
                print(
                    f"video {side}: {film['path']} ({film['outcome']} after {film['time_s']:.2f} s)"
                )
    return {"comparison": doc} | paths


def run(args: argparse.Namespace) -> int:
    try:
        compare_scenario(
            args.scenario,
            args.compared_slot,
            args.policy_a,
            args.policy_b,
            parse_slots(args.slot),
            args.trials,
            args.seed,
            args.workers,
            args.time_limit,
            args.out,
            progress=not args.no_progress,
            video=args.video,
            video_episodes=args.video_episodes,
            video_size=parse_size(args.video_size, "--video-size"),
            backend=args.backend,
            address=args.address,
        )
    except KeyboardInterrupt:
        return 130  # the shell's code for a command stopped by Ctrl-C
    return 0
