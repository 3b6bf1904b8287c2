"""What a policy uses: the same unseen seeds played with the policy as it is and with one input
held at every step, and what its figures lose.

For each input the policy reads (``HOLDS``), trial ``k`` plays seed ``seed + k`` once as the
policy is (the same episodes for every input) and once with that input held through the
built-in ``held`` policy:

- ``rgb``: one fixed frame, the slot's first view in the episode of ``reference_seed`` (a seed
  outside the trials);
- ``audio``: silence;
- ``features``: their values at the start of that reference episode;
- ``objective``: "no room left" (every element 0 but ``no_room_left``, 1); by default held only
  where the scenario gives the route hint (elsewhere it holds that value already).

A policy that scores as well with its image held has not learnt to look: it plays a routine.
Per input the probe reports kills, hits and the return (the scenario's rewards summed) of both
sides with 95% intervals, and the paired difference held - as is with its paired Student-t
95% interval (``compare.paired_differences``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import numpy as np

from hpsp.platform.env.scenario import Scenario, with_policies
from hpsp.platform.fileio import atomic_write_bytes, atomic_write_text
from hpsp.platform.world.validation import Check, Where, validate_fields
from hpsp.training.compare import figure_interval, figure_values, paired_differences, trial_row
from hpsp.training.evaluation import run_episodes, text_table
from hpsp.training.play import SLOTS, WORKERS
from hpsp.training.specs import POSITIONAL, SCENARIO_HELP, Arg, SpecError, output_folder, refuse

# The inputs a probe can hold, and what each is held at (the module docstring says why).
HOLDS = {
    "rgb": "one fixed frame",
    "audio": "silence",
    "features": "first values",
    "objective": "no room left",
}
# The figures a probe reports, as (name, kind) for compare.figure_interval.
FIGURES = (("kills", "mean"), ("hits", "mean"), ("return", "signed"), ("success", "rate"))
HELD_FILE = "held.npz"


@dataclass(frozen=True)
class ProbeSpec:
    """One probe: ``policy`` in slot ``in_`` of ``scenario`` (the other slots as ``slots``
    gives them), ``trials`` unseen seeds from ``seed``, each input of ``inputs`` (none named:
    every input of ``HOLDS`` the observation has) held in turn; the reference episode's seed is
    ``reference_seed`` (None: the seed after the last trial)."""

    policy: Annotated[str, POSITIONAL, "the policy probed: ckpt:PATH[?MODE], model:NAME, or any "
                      "policy that reads observations"]  # fmt: skip
    scenario: Annotated[str, POSITIONAL, SCENARIO_HELP]
    in_: Annotated[str, Arg(metavar="SLOT"), "the slot the policy plays"] = "blue_0"
    inputs: Annotated[tuple[str, ...], Check(choices=tuple(HOLDS)), Arg(metavar="KEY[,KEY]"),
                      f"the inputs to hold, of {', '.join(HOLDS)} (none named: every one the "
                      "observation has)"] = ()  # fmt: skip
    trials: Annotated[int, Check(1, 100_000), "seeds"] = 100
    seed: Annotated[
        int, Check(0, 2**31 - 1), "seed of the first trial; keep it off the training seeds"
    ] = 900_000
    reference_seed: Annotated[int, Check(0, 2**31 - 1),
                              "the episode whose first frame and features are held (none: the "
                              "seed after the last trial)"] | None = None  # fmt: skip
    slots: SLOTS = field(default_factory=dict)
    workers: WORKERS = 1
    out: Annotated[Path, Arg(metavar="DIR"),
                   "output folder (none: runs/probe/SCENARIO)"] | None = None  # fmt: skip

    def __post_init__(self):
        validate_fields(self, Where("ProbeSpec"))
        if len(set(self.inputs)) < len(self.inputs):
            raise SpecError("inputs", f"names each input at most once, got {list(self.inputs)}")
        if self.in_ in self.slots:
            raise SpecError("slots", f"{self.in_} is the probed slot (in_)")


def held_values(scenario: Scenario, slot: str, reference_seed: int) -> dict[str, np.ndarray]:
    """What each input is held at, for ``slot``'s observation space (``HOLDS``)."""
    from hpsp.platform.env.backend import make_backend
    from hpsp.platform.env.spaces import NO_ROOM_LEFT

    backend = make_backend(scenario, extra_observed=[slot])
    try:
        backend.reset(reference_seed, episode=0)
        first = backend.observation(slot)
    finally:
        backend.close()
    out = {}
    for key, value in first.items():
        if key == "audio":
            out[key] = np.zeros_like(value)
        elif key == "objective":
            out[key] = NO_ROOM_LEFT.copy()
        elif key in HOLDS:
            out[key] = np.array(value)
    return out


@dataclass(frozen=True)
class CheckedProbe:
    """A probe whose spec was checked against its scenario (``check_probe``): the scenario
    with the probed policy in its slot, the inputs to hold and the values they are held at."""

    spec: ProbeSpec
    scenario: Scenario
    inputs: tuple[str, ...]
    values: dict[str, np.ndarray]
    reference_seed: int


def check_probe(spec: ProbeSpec, scenario: Scenario) -> CheckedProbe:
    """Checks ``spec`` against ``scenario`` and reads the held values from the reference
    episode's first step.

    Raises:
        ValueError: an unknown slot, a slot left learned, a policy that cannot be built or
            reads no observation, a reference seed among the trials'; each naming the
            parameter.
    """
    from hpsp.training.compare import check_policy

    if spec.in_ not in scenario.slot_names:
        raise SpecError("in_", f"must be one of {scenario.slot_names}, got '{spec.in_}'")
    base = with_policies(scenario, {spec.in_: spec.policy})
    learned = [n for n, s in base.slot_specs() if s.policy == "learned"]
    if learned:
        raise SpecError("slots", f"slot '{learned[0]}' is learned: give it a policy")
    with refuse("policy", ValueError):
        built = check_policy(spec.policy, spec.in_, base)
    if built.reads != "observation":
        raise SpecError("policy", f"'{spec.policy}' reads no observation (it plays from its own "
                        "perception): no input to hold")  # fmt: skip
    reference = spec.reference_seed
    if reference is None:
        reference = spec.seed + spec.trials
    elif spec.seed <= reference < spec.seed + spec.trials:
        raise SpecError("reference_seed", f"({reference}) must lie outside the trials' seeds "
                        f"[{spec.seed}, {spec.seed + spec.trials})")  # fmt: skip
    values = held_values(base, spec.in_, reference)
    # By default every input that varies: without the route hint the objective is always
    # "no room left" already, and holding it would replay the same episodes.
    constant = () if base.observation.objective else ("objective",)
    inputs = spec.inputs or tuple(k for k in HOLDS if k in values and k not in constant)
    return CheckedProbe(spec, base, inputs, values, reference)


def probe(
    spec: ProbeSpec | CheckedProbe, scenario: Scenario | None, out: Path, progress: bool = False
) -> dict[str, Any]:
    """Plays the probe of ``spec`` in ``scenario`` (every slot but ``spec.in_`` with the
    policy it keeps; a ``CheckedProbe`` carries its own) and returns its document; the held
    values go to ``out/held.npz``.

    Raises:
        ValueError: as ``check_probe``, before any episode.
    """
    from hpsp.training.progress import progress_bar

    checked = spec if isinstance(spec, CheckedProbe) else check_probe(spec, scenario)
    spec, base, inputs, values = checked.spec, checked.scenario, checked.inputs, checked.values
    reference = checked.reference_seed
    out = Path(out)
    held_file = out / HELD_FILE
    atomic_write_bytes(held_file, _npz_bytes(values))
    policies = {"as is": spec.policy} | {
        key: f"held:{key}@{held_file.resolve()}:{spec.policy}" for key in inputs
    }
    bar = progress_bar(total=len(policies) * spec.trials, unit="episode", progress=progress,
               leave=False)  # fmt: skip
    rows: dict[str, list[dict]] = {}
    for side, policy in policies.items():
        bar.set_description(f"{spec.policy} {side if side == 'as is' else side + ' held'}")
        variant = with_policies(base, {spec.in_: policy})
        played = run_episodes(variant, spec.trials, spec.seed, spec.workers,
                              on_episode=lambda _: bar.update(1))  # fmt: skip
        rows[side] = [trial_row(k, side, e, spec.in_) for k, e in enumerate(played)]
    bar.close()
    values_of = {side: figure_values(r) for side, r in rows.items()}
    figures = {
        side: {name: figure_interval(kind, values_of[side][name]) for name, kind in FIGURES}
        for side in rows
    }
    held = {
        key: {
            "held_at": HOLDS[key],
            "figures": figures[key],
            "differences": {
                name: paired_differences(
                    values_of["as is"][name], values_of[key][name], kind == "signed"
                )["absolute"]
                for name, kind in FIGURES
            },
        }
        for key in inputs
    }
    return {
        "scenario": base.name,
        "slot": spec.in_,
        "policy": spec.policy,
        "trials": spec.trials,
        "seeds": [spec.seed, spec.seed + spec.trials - 1],
        "reference_seed": reference,
        "intervals": "95%: Student t for means, Wilson for rates; differences held - as is, "
        "paired Student t over the trials",
        "as_is": figures["as is"],
        "held": held,
        "rows": [r for side in rows for r in rows[side]],
    }


def probe_policy(
    spec: ProbeSpec, progress: bool = True, say: Callable[[str], None] = lambda _: None
) -> dict[str, Any]:
    """The probe as ``hpsp probe`` plays it: ``spec.scenario`` loaded with its slots, checked
    (SpecError naming the field) before any episode (then ``say`` is told what is played),
    played, and written to its folder.

    Returns the document and the paths written (``json``, ``csv``, ``figure``).
    """
    from hpsp.training.evaluation import prepare

    scenario = prepare(spec.scenario, spec.slots | {spec.in_: spec.policy})
    out = output_folder(spec.out if spec.out is not None else Path("runs/probe") / scenario.name)
    checked = check_probe(spec, scenario)
    say(
        f"probing {spec.policy} in {spec.in_} of {scenario.name}: {spec.trials} seeds from "
        f"{spec.seed}, as it is and with each input held"
    )
    doc = probe(checked, None, out, progress)
    return {"probe": doc} | write_probe(doc, out)


def _npz_bytes(values: dict[str, np.ndarray]) -> bytes:
    import io

    buffer = io.BytesIO()
    np.savez(buffer, **values)
    return buffer.getvalue()


def probe_table(doc: dict[str, Any]) -> str:
    """The probe as text: each figure as is, then per held input its value and the paired
    difference with its 95% interval."""
    header = [
        "input held",
        *(f"{name}" for name, _ in FIGURES),
        *(f"d {n}" for n, _ in FIGURES[:3]),
    ]
    rows = [["none (as is)", *(_mean(doc["as_is"][n]) for n, _ in FIGURES), "", "", ""]]
    for key, h in doc["held"].items():
        diffs = [h["differences"][n] for n, _ in FIGURES[:3]]
        rows.append([f"{key}: {h['held_at']}", *(_mean(h["figures"][n]) for n, _ in FIGURES),
                     *(f"{d['mean']:+.3f} [{d['ci_low']:+.3f}, {d['ci_high']:+.3f}]"
                       for d in diffs)])  # fmt: skip
    title = (f"probe: {doc['policy']} in {doc['slot']} of {doc['scenario']}, {doc['trials']} "
             f"seeds from {doc['seeds'][0]} (d: held - as is, paired, 95%)")  # fmt: skip
    return title + "\n" + text_table(header, rows)


def _mean(f: dict[str, float]) -> str:
    return "n/a" if math.isnan(f["mean"]) else f"{f['mean']:.3f}"


def write_probe(doc: dict[str, Any], out: Path) -> dict[str, Path]:
    """``probe.json`` (the document without its rows), ``probe.csv`` (one row per trial and
    side) and ``probe.png`` (the paired differences as bars with their intervals)."""
    import csv
    import io
    import json

    out = Path(out)
    summary = {k: v for k, v in doc.items() if k != "rows"}
    paths = {"json": atomic_write_text(out / "probe.json", json.dumps(summary, indent=1))}
    buffer = io.StringIO()
    rows = doc["rows"]
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    paths["csv"] = atomic_write_text(out / "probe.csv", buffer.getvalue())
    paths["figure"] = probe_figure(doc, out / "probe.png")
    return paths


def probe_figure(doc: dict[str, Any], path: Path) -> Path:
    """One panel per figure (kills, hits, return): a bar per held input, its paired
    difference from the policy as is, with the 95% interval."""
    import io

    from matplotlib.figure import Figure  # no pyplot: no display, no global figure state

    keys = list(doc["held"])
    fig = Figure(figsize=(10, 3.2), layout="constrained")
    axes = fig.subplots(1, 3)
    for ax, (name, _) in zip(axes, FIGURES[:3], strict=True):
        d = [doc["held"][k]["differences"][name] for k in keys]
        means = np.array([x["mean"] for x in d])
        err = np.array(
            [[x["mean"] - x["ci_low"] for x in d], [x["ci_high"] - x["mean"] for x in d]]
        )
        ax.bar(keys, means, yerr=err, capsize=4, color="#4477aa")
        ax.axhline(0.0, color="black", linewidth=0.8)
        ax.set_title(f"{name}: held - as is ({_mean(doc['as_is'][name])} as is)", fontsize=9)
    fig.suptitle(f"probe: {Path(doc['policy']).name} in {doc['scenario']}, {doc['trials']} seeds",
                 fontsize=10)  # fmt: skip
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    return atomic_write_bytes(path, buffer.getvalue())
