"""``hpsp probe``: what a learned policy uses, each input held in turn over the same seeds."""

from __future__ import annotations

import argparse
from pathlib import Path

from hpsp.training.commands import UsageError, output_dir, refused_as
from hpsp.training.commands.run import SLOT_HELP, parse_slots, prepare


def register(sub: argparse._SubParsersAction) -> None:
    from hpsp.training.probe import HOLDS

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
    p.add_argument("checkpoint", help="a checkpoint file (played as ckpt:CHECKPOINT?MODE), "
                   "or a policy name with a colon (ckpt:PATH?sample)")  # fmt: skip
    p.add_argument("scenario", help="a shipped scenario name or the path of a .toml file")
    p.add_argument("--in", dest="probed_slot", default="blue_0", metavar="SLOT",
                   help="the slot the policy plays (default blue_0)")  # fmt: skip
    p.add_argument("--mode", default="greedy",
                   help="how a checkpoint acts: greedy, sample or sample=T "
                   "(default greedy)")  # fmt: skip
    p.add_argument("--inputs", default="", metavar="KEY[,KEY]",
                   help=f"the inputs to hold, of {', '.join(HOLDS)} (default: every one the "
                   "observation has)")  # fmt: skip
    p.add_argument("--trials", type=int, default=100, help="seeds, >= 1 (default 100)")
    p.add_argument("--seed", type=int, default=900_000,
                   help="seed of the first trial; keep it off the training seeds "
                   "(default 900000)")  # fmt: skip
    p.add_argument("--reference-seed", type=int, default=None,
                   help="the episode whose first frame and features are held (default: the seed "
                   "after the last trial)")  # fmt: skip
    p.add_argument("--slot", action="append", default=[], metavar="SLOT=POLICY",
                   help=f"the other slots, as in hpsp run: {SLOT_HELP}")  # fmt: skip
    p.add_argument("--workers", type=int, default=1, help="processes to run episodes in, >= 1")
    p.add_argument("--out", type=Path, default=None, help="output folder (runs/probe/SCENARIO)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run, prog=p.prog)


def policy_name(checkpoint: str, mode: str) -> str:
    """A checkpoint path as its ``ckpt:`` policy in ``mode``; a policy name as it is."""
    if ":" in checkpoint:
        return checkpoint
    return f"ckpt:{checkpoint}" + ("" if mode == "greedy" else f"?{mode}")


def run(args: argparse.Namespace) -> int:
    from hpsp.training.probe import ProbeSpec, check_probe, probe, probe_table, write_probe

    policy = policy_name(args.checkpoint, args.mode)
    if ":" not in args.checkpoint and not Path(args.checkpoint).is_file():
        raise UsageError(f"checkpoint '{args.checkpoint}' does not exist")
    others = parse_slots(args.slot)
    if args.probed_slot in others:
        raise UsageError(f"--slot {args.probed_slot}: that is the probed slot (--in)")
    inputs = tuple(k for k in args.inputs.split(",") if k)
    fields = {"--in": "slot", "--inputs": "inputs", "--trials": "trials", "--seed": "seed",
              "--reference-seed": "reference_seed", "--workers": "workers"}  # fmt: skip
    try:
        spec = ProbeSpec(policy, args.probed_slot, inputs, args.trials, args.seed,
                         args.reference_seed, args.workers)  # fmt: skip
    except ValueError as e:
        option = next((o for o, f in fields.items() if f"'{f}'" in str(e)), None)
        raise UsageError(f"{option}: {e}" if option else str(e)) from e
    scenario = prepare(args.scenario, others | {args.probed_slot: policy})
    out = output_dir(args.out if args.out is not None else Path("runs/probe") / scenario.name)
    print(f"probing {policy} in {args.probed_slot} of {scenario.name}: {spec.trials} seeds "
          f"from {spec.seed}, as it is and with each input held")  # fmt: skip
    with refused_as(None, ValueError):
        checked = check_probe(spec, scenario)
    doc = probe(checked, None, out, progress=not args.no_progress)
    print(probe_table(doc))
    paths = write_probe(doc, out)
    print(f"\nprobe: {paths['json']}\ntrials: {paths['csv']}\nfigure: {paths['figure']}")
    return 0
