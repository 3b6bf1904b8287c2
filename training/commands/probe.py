"""``hpsp probe``: what a learned policy uses, each input held in turn over the same seeds."""

from __future__ import annotations

import argparse
from pathlib import Path

from hpsp.training.commands import UsageError
from hpsp.training.commands.options import add_options, as_options, make_spec


def register(sub: argparse._SubParsersAction) -> None:
    from hpsp.training.probe import HOLDS, ProbeSpec

    held = "; ".join(f"{k}: {v}" for k, v in HOLDS.items())
    p = sub.add_parser(
        "probe",
        help="what a policy uses: its figures with each input held, paired over the same seeds",
        description="Plays TRIALS unseen seeds with the policy (a checkpoint, or any policy "
        "that reads observations) as it is, then the same seeds with each input held at every "
        f"step ({held}). Prints kills, hits, return and success for each, and the paired "
        "difference held - as is with its 95% interval; writes probe.json, probe.csv and "
        "probe.png. A policy whose kills do not fall with its image held has not learnt to "
        "look.",
    )
    add_options(p, ProbeSpec)
    p.add_argument("--mode", default="greedy",
                   help="how a checkpoint file given as POLICY acts: greedy, sample or sample=T "
                   "(default greedy)")  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run, prog=p.prog)


def policy_name(checkpoint: str, mode: str) -> str:
    """A checkpoint path as its ``ckpt:`` policy in ``mode``; a policy name as it is."""
    if ":" in checkpoint:
        return checkpoint
    if not Path(checkpoint).is_file():
        raise UsageError(f"policy: checkpoint '{checkpoint}' does not exist")
    return f"ckpt:{checkpoint}" + ("" if mode == "greedy" else f"?{mode}")


def run(args: argparse.Namespace) -> int:
    from hpsp.training.probe import ProbeSpec, probe_policy, probe_table

    spec = make_spec(ProbeSpec, args, policy=policy_name(args.policy, args.mode))
    with as_options(ProbeSpec):
        result = probe_policy(spec, not args.no_progress, say=print)
    print(probe_table(result["probe"]))
    print(f"\nprobe: {result['json']}\ntrials: {result['csv']}\nfigure: {result['figure']}")
    return 0
