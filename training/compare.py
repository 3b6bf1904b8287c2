"""Paired comparison: two policies in one slot over the same seeds, with relative differences.

Trial ``k`` plays seed ``seed + k`` (and layout ``k``) once with policy A in the slot and once
with policy B, every other slot unchanged, so each trial is a pair that differs only in the
policy (the paper's Figures 15-16: "33% less task time", "24.1% more lethality").

Per policy, each figure gets a 95% interval as ``hpsp run``'s summary does (Student t for
means, Wilson for rates). The relative difference of B against A, ``mean(B) / mean(A) - 1``,
gets a 95% **paired bootstrap** percentile interval: whole trials are resampled, A and B
together, ``BOOTSTRAP_RESAMPLES`` times from a generator seeded with ``BOOTSTRAP_SEED`` (so the
same trials always give the same interval). Chosen over the delta method because the ratio of
two means is skewed and bounded below at -100% for these non-negative figures, which the delta
method's symmetric interval ignores (with few kills it reaches below -100%), and because
resampling pairs keeps the correlation the pairing buys without a covariance formula. The
absolute difference ``B - A`` gets the paired Student-t interval of the per-trial differences.

The task time counts a trial that did not succeed at the time limit, so that dying early scores
no better than clearing late. ``success_time_s`` is the time over successes alone: per side over
its own successes, and its differences over the trials that both sides won (none: NaN).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import numpy as np

from hpsp.platform.env.policies import Policy
from hpsp.platform.env.scenario import Scenario, with_policies
from hpsp.platform.fileio import atomic_write_text
from hpsp.platform.world.validation import Check, Where, validate_fields
from hpsp.training.evaluation import (
    SLOT_METRICS,
    Episode,
    Journal,
    counted_task_time_s,
    mean_interval,
    rate_interval,
    run_episodes,
    text_table,
)
from hpsp.training.play import SLOTS, TIME_LIMIT, VIDEO_SIZE, WORKERS
from hpsp.training.specs import (
    LOCAL,
    POSITIONAL,
    SCENARIO_HELP,
    Arg,
    Backend,
    SpecError,
    output_folder,
    refuse,
)

SIDES = ("A", "B")
# The figures compared, as (name, kind): a rate is a share of trials (Wilson interval); a mean
# is of a count or a time (clipped at 0); a signed mean may be negative (the return: its
# interval unclipped and no relative difference). A figure whose value is NaN in some trials
# (success_time_s: a trial not won) counts the others.
FIGURES = (
    ("success", "rate"),
    ("kills", "mean"),
    ("hits", "mean"),
    ("task_time_s", "mean"),
    ("success_time_s", "mean"),
    ("survival_rate", "rate"),
    ("survival_s", "mean"),
    ("ammo_used", "mean"),
    ("return", "signed"),
)
# The compared slot's own metrics (``SLOT_METRICS``) are copied into each trial's row.
ROW_COLUMNS = (
    "trial",
    "seed",
    "side",
    "policy",
    "outcome",
    "episode_time_s",
    "task_time_s",
    *SLOT_METRICS,
)
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 0
_BOOTSTRAP_CHUNK = 1_000  # resamples drawn at once: 1,000 x 500 trials of indices is 4 MB


def check_policy(policy: str, slot: str, scenario: Scenario) -> Policy:
    """Builds ``policy`` for ``slot`` once, so that a bad name is refused before any episode;
    returns it.

    Raises:
        ValueError: an unknown policy or profile; the message lists the names that exist.
    """
    from hpsp.platform.env.policies import make_policy, policy_context

    return make_policy(policy, policy_context(scenario, slot))


def trial_row(trial: int, side: str, e: Episode, slot: str) -> dict:
    """One trial of one side: the episode's outcome and times, the compared slot's metrics."""
    s = e.slots[slot]
    return {
        "trial": trial,
        "seed": e.seed,
        "side": side,
        "policy": s["policy"],
        "outcome": e.outcome,
        "episode_time_s": e.task_time_s,
        "task_time_s": counted_task_time_s(e),
    } | {k: s[k] for k in SLOT_METRICS}


def figure_values(rows: list[dict]) -> dict[str, np.ndarray]:
    """Per figure (FIGURES), its value in each of one side's trial rows, in trial order."""
    columns = {
        "success": [r["outcome"] == "success" for r in rows],
        "kills": [r["kills"] for r in rows],
        "hits": [r["hits"] for r in rows],
        "task_time_s": [r["task_time_s"] for r in rows],
        "success_time_s": [
            r["episode_time_s"] if r["outcome"] == "success" else math.nan for r in rows
        ],
        "survival_rate": [bool(r["survived"]) for r in rows],
        "survival_s": [r["survival_s"] for r in rows],
        "ammo_used": [r["ammo_used"] for r in rows],
        "return": [r["return"] for r in rows],
    }
    return {name: np.asarray(columns[name], dtype=float) for name, _ in FIGURES}


def figure_interval(kind: str, values: np.ndarray, high: float = math.inf) -> dict[str, float]:
    """A figure's mean with its 95% interval: Wilson for a rate, else Student t of the trials
    where it is defined (not NaN), clipped to ``[0, high]`` (every figure is a count, a time or
    a share; no task time passes the limit). NaN throughout when no trial defines it."""
    if kind == "rate":
        return rate_interval(int(values.sum()), len(values))
    if kind == "signed":
        return mean_interval(values)
    f = mean_interval(values[~np.isnan(values)])
    if f["n"] == 0:
        return f | {"ci_low": math.nan, "ci_high": math.nan}
    f["ci_low"] = max(0.0, f["ci_low"])
    f["ci_high"] = min(high, f["ci_high"])
    return f


def paired_differences(
    a: np.ndarray, b: np.ndarray, signed: bool = False
) -> dict[str, dict[str, float]]:
    """``absolute`` B - A and ``relative`` (B - A) / A of one figure over the trials where both
    sides define it: every trial, but for ``success_time_s`` those both won (none: NaN). A
    ``signed`` figure (the return) has no relative difference: NaN, saying so."""
    both = ~(np.isnan(a) | np.isnan(b))
    if not both.any():
        nan = {"mean": math.nan, "ci_low": math.nan, "ci_high": math.nan, "n": 0}
        undefined = {"undefined": "no trial won by both"}
        return {"absolute": nan | {"sd": math.nan}, "relative": nan | undefined}
    a, b = a[both], b[both]
    if signed:
        nan = {"mean": math.nan, "ci_low": math.nan, "ci_high": math.nan, "n": len(a)}
        return {"absolute": mean_interval(b - a), "relative": nan | {"undefined": "signed"}}
    return {"absolute": mean_interval(b - a), "relative": relative_difference(a, b)}


def relative_difference(
    a: np.ndarray,
    b: np.ndarray,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> dict[str, float]:
    """``mean(b) / mean(a) - 1`` of paired non-negative values, with a 95% paired bootstrap
    percentile interval (the module docstring says why).

    A resample whose A mean is 0 counts as +inf when its B mean is not (a rise from nothing)
    and as 0 when both are (no difference). The quantiles are read off the resamples' own
    values (inverted CDF), so infinite ones need no interpolation.

    Returns:
        ``mean`` (the point estimate), ``ci_low``, ``ci_high`` and ``n``; all NaN where A's
        mean is 0, with ``undefined`` saying so.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.shape != b.shape or a.ndim != 1 or len(a) < 1:
        raise ValueError(f"a and b must be paired 1-D arrays, got shapes {a.shape}, {b.shape}")
    if resamples < 1:
        raise ValueError(f"resamples must be at least 1, got {resamples}")
    n = len(a)
    if a.mean() == 0:
        nan = math.nan
        return {"mean": nan, "ci_low": nan, "ci_high": nan, "n": n, "undefined": "mean of A is 0"}
    rng = np.random.default_rng(seed)
    ratios = []
    for start in range(0, resamples, _BOOTSTRAP_CHUNK):
        picks = rng.integers(0, n, size=(min(_BOOTSTRAP_CHUNK, resamples - start), n))
        mean_a = a[picks].mean(axis=1)
        mean_b = b[picks].mean(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = mean_b / mean_a - 1.0
        ratios.append(np.where(mean_a > 0, ratio, np.where(mean_b > 0, math.inf, 0.0)))
    low, high = np.quantile(np.concatenate(ratios), [0.025, 0.975], method="inverted_cdf")
    point = float(b.mean() / a.mean() - 1.0)
    return {"mean": point, "ci_low": float(low), "ci_high": float(high), "n": n}


def compare(
    scenario: Scenario,
    slot: str,
    policy_a: str,
    policy_b: str,
    trials: int = 500,
    seed: int = 0,
    workers: int = 1,
    progress: bool = False,
    backend: str = "local",
    journal: Path | None = None,
) -> dict[str, Any]:
    """Plays ``trials`` paired trials of ``slot`` with ``policy_a`` and with ``policy_b``.

    Every input is checked, and both policies built once, before the first episode.

    Args:
        scenario: the scenario, every slot but ``slot`` already with the policy it keeps.
        slot: one slot of it (``blue_0``), driven by A, then by B.
        policy_a: the baseline's policy name (``fsm-clearer``); relative differences are
            against it.
        policy_b: the other policy name (``ckpt:models/clearer.pt``).
        trials: pairs to play, at least 1: trial ``k`` uses seed ``seed + k`` on both sides.
        seed: seed of the first trial.
        workers: processes to play in, at least 1; the results do not depend on it.
        progress: show a progress bar over the ``2 * trials`` episodes.
        backend: ``local`` processes or ``ray`` actors; the results do not depend on it.
        journal: a file the finished episodes are appended to (``evaluation.Journal``); the
            episodes it already holds for the same side, seeds and code are not played again.

    Returns:
        The document ``write_compare`` stores: a header (scenario, slot, policies, trials,
        seeds, time limit, the interval methods), ``summaries`` per side, ``differences`` per
        figure (``absolute`` B - A and ``relative`` (B - A) / A, each with a 95% interval) and
        one row per trial and side (``rows``).

    Raises:
        ValueError: an unknown slot or policy, trials or workers below 1; nothing is played.
    """
    from hpsp.training.progress import progress_bar

    if slot not in scenario.slot_names:
        raise ValueError(f"slot must be one of {scenario.slot_names}, got '{slot}'")
    if trials < 1:
        raise ValueError(f"trials must be at least 1, got {trials}")
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    policies = dict(zip(SIDES, (policy_a, policy_b), strict=True))
    variants = {side: with_policies(scenario, {slot: p}) for side, p in policies.items()}
    for side, variant in variants.items():
        for name, spec in variant.slot_specs():
            if spec.policy == "learned":
                raise ValueError(f"slot '{name}' is learned: give it a policy to compare {slot}")
        try:
            check_policy(policies[side], slot, variant)
        except ValueError as e:
            raise ValueError(f"policy_{side.lower()}: {e}") from e
    limit_s = scenario.time_limit_s
    kept = Journal(journal) if journal is not None else None
    bar = progress_bar(total=2 * trials, unit="episode", progress=progress, leave=False)
    rows: dict[str, list[dict]] = {}
    for side, variant in variants.items():
        bar.set_description(f"{side} {policies[side]}")
        played = run_episodes(variant, trials, seed, workers, on_episode=lambda _: bar.update(1),
                              backend=backend, journal=kept)  # fmt: skip
        rows[side] = [trial_row(k, side, e, slot) for k, e in enumerate(played)]
    bar.close()
    values = {side: figure_values(rows[side]) for side in SIDES}
    summaries = {}
    for side in SIDES:
        outcomes: dict[str, int] = {}
        for r in rows[side]:
            outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
        figures = {
            name: figure_interval(
                kind, values[side][name], limit_s if name == "task_time_s" else math.inf
            )
            for name, kind in FIGURES
        }
        summaries[side] = {"policy": policies[side], "outcomes": outcomes, "figures": figures}
    differences = {
        name: paired_differences(values["A"][name], values["B"][name], kind == "signed")
        for name, kind in FIGURES
    }
    others = {n: spec.policy for n, spec in scenario.slot_specs() if n != slot}
    return {
        "scenario": scenario.name,
        "slot": slot,
        "policies": policies,
        "other_policies": others,
        "trials": trials,
        "seeds": [seed + k for k in range(trials)],
        "time_limit_s": limit_s,
        "intervals": {
            "level": 0.95,
            "per_policy": "Student t for means (clipped at 0 and task time at the time limit), "
            "Wilson for rates",
            "absolute": "paired Student t of the per-trial differences B - A",
            "relative": f"paired bootstrap percentile, {BOOTSTRAP_RESAMPLES} resamples of "
            f"whole trials, generator seed {BOOTSTRAP_SEED}",
        },
        "task_time": "the time of a success; any other outcome counts at the time limit",
        "success_time": "the time over successes only; B - A over the trials both sides won",
        "summaries": summaries,
        "differences": differences,
        "rows": [r for side in SIDES for r in rows[side]],
    }


def write_compare(doc: dict[str, Any], out: Path) -> dict[str, Path]:
    """Writes ``out/compare.json`` (the whole document) and ``out/compare.csv`` (one row per
    trial and side), each atomically.

    Returns:
        The paths written, as ``json`` and ``csv``.
    """
    out = Path(out)
    json_path = atomic_write_text(
        out / "compare.json", json.dumps(doc, indent=2, allow_nan=True) + "\n"
    )
    buf = io.StringIO()
    w = csv.DictWriter(buf, ROW_COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(doc["rows"])
    csv_path = atomic_write_text(out / "compare.csv", buf.getvalue())
    return {"json": json_path, "csv": csv_path}


def compare_table(doc: dict[str, Any]) -> str:
    """The comparison as text: who is A and B, then per figure both sides' means with 95%
    intervals, the difference B - A and the relative difference (B - A) / A."""
    summaries = doc["summaries"]
    lines = [
        f"{doc['scenario']}, slot {doc['slot']}: {doc['trials']} paired trials from seed "
        f"{doc['seeds'][0]}, time limit {doc['time_limit_s']:g} s",
    ]
    for side in SIDES:
        outcomes = ", ".join(f"{k} {v}" for k, v in sorted(summaries[side]["outcomes"].items()))
        policy = summaries[side]["policy"]
        lines.append(f"  {side} = {policy}{acting(policy)} ({outcomes})")
    rows = []
    for name, _ in FIGURES:
        if name not in doc["differences"]:  # a compare.json written before the figure existed
            continue
        d = doc["differences"][name]
        rows.append(
            (
                name,
                *(_interval_text(summaries[side]["figures"][name]) for side in SIDES),
                _interval_text(d["absolute"], none="n/a (no trial won by both)"),
                _relative_text(d["relative"]),
            )
        )
    cols = ("figure", "A mean [95% CI]", "B mean [95% CI]", "B - A [95% CI]", "(B - A) / A")
    return "\n".join(lines) + "\n" + text_table(cols, rows)


def acting(policy: str) -> str:
    """How a learned policy acts, for a table: ", greedy" or ", sampled" (its ``ckpt:`` or
    ``model:`` or ``run:`` name's ``?MODE``); "" for any other policy."""
    if not policy.startswith(("ckpt:", "model:", "run:")):
        return ""
    return ", sampled" if "?sample" in policy else ", greedy"


def _interval_text(f: dict[str, float], none: str = "n/a (no success)") -> str:
    if f["n"] == 0:  # success_time_s without a success to time
        return none
    return f"{f['mean']:.3g} [{f['ci_low']:.3g}, {f['ci_high']:.3g}]"


def _relative_text(f: dict[str, float]) -> str:
    if math.isnan(f["mean"]):
        return f"n/a ({f['undefined']})"
    return f"{f['mean']:+.1%} [{f['ci_low']:+.1%}, {f['ci_high']:+.1%}]"


JOURNAL = "trials.partial.jsonl"  # the episodes played so far, in the output folder, until done


@dataclass(frozen=True)
class CompareSpec:
    """Paired trials of policies ``a`` (the baseline) and ``b`` in slot ``in_`` of a scenario,
    trial ``k`` on seed ``seed + k``; every other slot as ``slots`` gives it."""

    scenario: Annotated[str, POSITIONAL, SCENARIO_HELP]
    in_: Annotated[str, Arg(metavar="SLOT"), "the slot compared"]
    a: Annotated[str, Arg(metavar="POLICY"), "policy A, the baseline"]
    b: Annotated[str, Arg(metavar="POLICY"), "policy B"]
    slots: SLOTS = field(default_factory=dict)
    trials: Annotated[int, Check(1, 1_000_000), "paired trials"] = 500
    seed: Annotated[int, Check(0, 2**31 - 1), "seed of the first trial"] = 0
    workers: WORKERS = 1
    time_limit_s: TIME_LIMIT = None
    out: Annotated[Path, Arg(metavar="DIR"),
                   "output folder (none: runs/compare/SCENARIO)"] | None = None  # fmt: skip
    video: (
        Annotated[Path, Arg(metavar="DIR"), "film the first trials of both sides into DIR"] | None
    ) = None
    video_episodes: Annotated[int, Check(1, 10_000), "trials to film per side"] = 1
    video_size: VIDEO_SIZE = "640x360"
    journal: Annotated[Path, Arg(metavar="FILE"),
                       "the file finished episodes are kept in until the results are written "
                       f"(none: OUT/{JOURNAL})"] | None = None  # fmt: skip

    def __post_init__(self):
        validate_fields(self, Where("CompareSpec"))
        if self.in_ in self.slots:
            raise SpecError("slots", f"{self.in_} is the slot compared: give it a and b")
        if self.video is not None and self.video_episodes > self.trials:
            raise SpecError("video_episodes", f"films at most the {self.trials} trials played")


def compare_policies(
    spec: CompareSpec,
    backend: Backend = LOCAL,
    progress: bool = True,
    say: Callable[[str], None] = lambda _: None,
) -> dict[str, Any]:
    """Checks ``spec``, plays its paired trials and writes ``compare.json``, ``compare.csv``
    and ``compare.png`` to its folder (then the videos it asks for).

    Every input is checked and the folders created before the first episode (SpecError naming
    the field); then ``say`` is told what is played. Cut off, it goes on where it stopped when
    run again with the same folder: the finished episodes are kept in ``journal``
    (``JOURNAL`` there) until the results are written (those whose scenario, checkpoints or
    hpsp code changed are played again).

    Returns:
        ``comparison`` (``compare``'s document), the paths ``json``, ``csv``, ``figure`` and
        ``videos`` ([(side, {path, outcome, time_s})]).
    """
    from hpsp.platform.env.scenario import ScenarioError, load_scenario
    from hpsp.training.evaluation import prepare
    from hpsp.training.figures import summary_figure
    from hpsp.training.videos import parse_size, render_episodes

    size = parse_size(spec.video_size, "video_size")
    with refuse("scenario", ScenarioError):
        s = load_scenario(spec.scenario)
    if spec.in_ not in s.slot_names:
        raise SpecError("in_", f"must be one of the slots {s.slot_names}, got '{spec.in_}'")
    for name, policy in (("a", spec.a), ("b", spec.b)):
        with refuse(name, ValueError):  # make_policy's error for an unknown name
            check_policy(policy, spec.in_, s)
    # Each side checked as hpsp run checks a run (other slots, learned slots, time limit);
    # both then play with the same observation settings, the fuller if they differ.
    sides = [prepare(spec.scenario, spec.slots | {spec.in_: p}, spec.time_limit_s)
             for p in (spec.a, spec.b)]  # fmt: skip
    base = max(sides, key=lambda v: (v.observation.render, v.observation.audio))
    video = output_folder(spec.video, "video") if spec.video is not None else None
    out = output_folder(spec.out if spec.out is not None else Path("runs/compare") / s.name)
    journal = spec.journal if spec.journal is not None else out / JOURNAL
    backend.start()
    say(f"playing {spec.trials} trials with {spec.a} (A), then with {spec.b} (B), in {spec.in_}")
    if journal.is_file():
        say(f"going on from {journal}: the episodes played there before are kept")
    try:
        doc = compare(base, spec.in_, spec.a, spec.b, spec.trials, spec.seed, spec.workers,
                      progress, backend.backend, journal)  # fmt: skip
    except KeyboardInterrupt as e:
        e.journal = journal  # where the episodes played wait for the same job to go on
        raise
    paths: dict[str, Any] = write_compare(doc, out)
    labels = {f"{side}: {doc['summaries'][side]['policy']}": doc["summaries"][side]
              for side in SIDES}  # fmt: skip
    paths["figure"] = summary_figure(labels, out / "compare.png",
                                     f"{s.name}, {spec.in_}: {spec.trials} trials")  # fmt: skip
    journal.unlink(missing_ok=True)  # the results are written
    paths["videos"] = []
    if video is not None:
        for side, policy in zip(SIDES, (spec.a, spec.b), strict=True):
            variant = with_policies(base, {spec.in_: policy})
            jobs = [(k, spec.seed + k, video / f"{side}_trial{k}_seed{spec.seed + k}.mp4")
                    for k in range(spec.video_episodes)]  # fmt: skip
            films = render_episodes(variant, spec.in_, jobs, size, progress=progress)
            paths["videos"] += [(side, film) for film in films]
    return {"comparison": doc} | paths
