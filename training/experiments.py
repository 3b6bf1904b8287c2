"""Experiments: training runs, paired evaluations and figures named in one file, run by one command.

An experiment file (``assets/experiments/<name>.toml``, or any ``.toml`` by path) lists

- ``[[runs]]``: training runs (scenario, frames, seed, any ``A3CConfig`` field under
  ``options``; ``init = "run:NAME"`` starts from another run of the file where it ended (its
  ``latest.pt``), a curriculum step;
  ``model = "models/NAME.pt"`` writes its weights there once trained, for a fresh clone);
- ``[[imitations]]``: warm starts by imitation (``hpsp imitate``: scenario, teacher, episodes,
  seed, a checkpoint ``init``, any ``ImitationConfig`` field under ``options``), done before
  the runs; ``run:NAME`` stands for its ``imitation.pt`` in a run's ``init`` or an evaluation;
  ``model`` as for a run;
- ``[[evaluations]]``: ``hpsp compare`` of two policies in one slot over the same seeds, where
  ``run:NAME`` stands for that run's weights (its ``best.pt``, else ``latest.pt``), acting
  greedily, ``run:NAME?sample`` sampling its actions (``?sample=T`` at temperature T,
  ``&hold=K`` its draws' noise held K steps, ``&hold=K&branches=move,turn`` on those action
  branches only),
  ``run:NAME/latest`` (``?sample``) where it ended (its ``latest.pt``: best.pt is picked on a
  few greedy episodes);
- ``[[plots]]``: learning curves of some of its runs on one figure;
- ``[defaults.runs]``, ``[defaults.imitations]``, ``[defaults.evaluations]``,
  ``[defaults.plots]``: keys every entry of that kind in the file starts from (``with_defaults``).
  An entry's own keys win; tables (``options``, ``policies``, an option's ``rewards``) are merged
  key by key at every depth, so ``options = { lr = 1e-4 }`` changes that one option of the
  shared ones. ``name`` is each entry's own; an unknown key is refused as in an entry.

``run_experiment`` does what is not done yet: a finished run is kept, an unfinished one resumed
from its checkpoint, an imitation done again only when its file's config is not the spec's (one
cut off starts over), an evaluation played again only when its inputs changed (the spec, the
frames of a run it uses, the imitation it uses or the FSM agents' code) or when asked
(``replay``; one played with an older simulator is marked, not played again unasked), and it
writes ``results.md`` beside the figures, with the time each step took here. Run folders go under
``runs/experiments/<name>/``; figures, comparisons and ``results.md`` under
``docs/experiments/<name>/``.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import time
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

from hpsp.platform.fileio import atomic_write_text
from hpsp.platform.world.tables import find_asset
from hpsp.platform.world.validation import Check, Where, build, check_fields, read_toml, schema

RUN_PREFIX = "run:"  # a policy or an init naming a run of the same experiment
LATEST = "latest"  # run:NAME/latest: where the run ended, not its best.pt
OWN_KEYS = {"scenario", "frames", "seed", "init", "model"}  # a run's keys, not among its options
IMITATION_KEYS = {"scenario", "teacher", "episodes", "seed", "init"}  # an imitation's own keys
STATE_FILE = "experiment.json"  # in the runs folder: what is done, with its inputs and time
JSON = "compare.json"  # an evaluation's table, in out/<name>/


class ExperimentError(ValueError):
    """A malformed experiment file, naming the file, the entry and the key."""


class RunFailedError(RuntimeError):
    """A training run started by ``train_parallel`` ended with an error (in its log)."""


@dataclass(frozen=True)
class RunSpec:
    """One training run (``hpsp train``)."""

    name: str
    scenario: str
    frames: Annotated[int, Check(1, 10**10)]
    seed: Annotated[int, Check(0, 2**31 - 1)] = 0
    init: str = ""  # "run:NAME" (where that run ended) or a checkpoint path; "" from scratch
    options: dict = field(default_factory=dict)  # more A3CConfig fields (memory_steps = 0)
    label: str = ""  # the name in figures and tables (default the run's name)
    model: str = ""  # where its weights go once trained (models/NAME.pt: 16-bit, weights only)


@dataclass(frozen=True)
class ImitationSpec:
    """One warm start by imitation (``hpsp imitate``); ``run:NAME`` stands for its weights."""

    name: str
    scenario: str
    episodes: Annotated[int, Check(2, 100_000)]
    teacher: str = "fsm"
    seed: Annotated[int, Check(0, 2**31 - 1)] = 500_000
    init: str = ""  # a checkpoint the student starts from ("" fresh weights)
    options: dict = field(default_factory=dict)  # more ImitationConfig fields (epochs = 2)
    label: str = ""
    model: str = ""  # as a run's

    def config(self):
        """Its ``ImitationConfig`` (ValueError naming a bad option)."""
        from hpsp.training.imitation import ImitationConfig

        own = {key: getattr(self, key) for key in IMITATION_KEYS}
        return ImitationConfig(**(self.options | own))


@dataclass(frozen=True)
class EvaluationSpec:
    """One paired comparison (``hpsp compare``): ``a`` is the baseline."""

    name: str
    scenario: str
    a: str
    b: str
    slot: str = "blue_0"
    policies: dict = field(default_factory=dict)  # the other slots' policies (red = "fsm")
    trials: Annotated[int, Check(1, 100_000)] = 30
    seed: Annotated[int, Check(0, 2**31 - 1)] = 700_000
    time_limit_s: Annotated[float, Check(0.0, 3600.0, low_open=True)] | None = None


@dataclass(frozen=True)
class PlotSpec:
    """Learning curves of some runs (``hpsp plot``)."""

    name: str
    runs: list[str]
    metrics: list[str] = field(default_factory=lambda: ["return", "kills"])
    # Runs whose final return (the mean of their last `window` episodes, over these runs) is
    # the mark: results.md gives the frames at which each run's moving average first reaches it
    # (with `mean`, also each label's mean curve).
    baseline: list[str] = field(default_factory=list)
    window: Annotated[int, Check(1, 100_000)] = 50  # episodes, for the final and the average
    # The legend's name of each run (default the runs' labels); with `mean`, the runs that
    # share one (the seeds of a configuration) are drawn as one mean curve in a band.
    labels: list[str] = field(default_factory=list)
    mean: bool = False
    # What the curves are drawn against: frames, or wall_s (each run's wall time: learning per
    # CPU-hour, for runs given the same time); the baseline's table then counts seconds.
    x: Annotated[str, Check(choices=("frames", "wall_s"))] = "frames"

    def legend(self, exp: Experiment) -> list[str]:
        """Each run's name in the legend: ``labels``, else the runs' own labels or names."""
        return self.labels or [exp.run(n).label or n for n in self.runs]


@dataclass(frozen=True)
class Experiment:
    name: str
    description: str
    runs: list[RunSpec] = field(default_factory=list)
    evaluations: list[EvaluationSpec] = field(default_factory=list)
    plots: list[PlotSpec] = field(default_factory=list)
    imitations: list[ImitationSpec] = field(default_factory=list)

    def run(self, name: str) -> RunSpec:
        return next(r for r in self.runs if r.name == name)

    def imitation(self, name: str) -> ImitationSpec | None:
        return next((m for m in self.imitations if m.name == name), None)


@dataclass(frozen=True)
class Defaults:
    """A file's ``[defaults]``: per kind of entry, the keys each of its entries starts from."""

    runs: dict = field(default_factory=dict)
    imitations: dict = field(default_factory=dict)
    evaluations: dict = field(default_factory=dict)
    plots: dict = field(default_factory=dict)


DEFAULTS = "defaults"  # the top-level table of shared keys
KINDS = {"runs": RunSpec, "imitations": ImitationSpec, "evaluations": EvaluationSpec,
         "plots": PlotSpec}  # fmt: skip


def with_defaults(raw: dict[str, Any], where: Where) -> dict[str, Any]:
    """A file's tables with ``[defaults.KIND]`` under each ``[[KIND]]`` entry: the entry's keys
    over the shared ones, tables merged key by key at every depth (``_over``). The shared keys
    are checked as an entry's are (an unknown one refused by name, under ``[defaults.KIND]``);
    ``name`` is each entry's own."""
    if DEFAULTS not in raw:
        return raw
    raw = dict(raw)
    shared = build(Defaults, raw.pop(DEFAULTS), where.within(f" [{DEFAULTS}]"))
    for kind, spec in KINDS.items():
        table = getattr(shared, kind)
        if not table:
            continue
        here = where.within(f" [{DEFAULTS}.{kind}]")
        if "name" in table:
            here.fail(f"{here.label('name')} is each entry's own, not shared")
        fields = tuple(dataclasses.replace(f, required=False) for f in schema(spec)
                       if f.name != "name")  # fmt: skip
        check_fields(table, fields, here)
        entries = raw.get(kind, [])
        if isinstance(entries, list):  # anything else is refused by build
            raw[kind] = [_over(table, e) if isinstance(e, Mapping) else e for e in entries]
    return raw


def _over(shared: Any, own: Any) -> Any:
    """``own`` over ``shared``: two tables merged key by key at every depth (a copy, the
    shared table's keys first), else ``own``."""
    if not (isinstance(shared, Mapping) and isinstance(own, Mapping)):
        return own
    out = copy.deepcopy(dict(shared))
    for key, value in own.items():
        out[key] = _over(shared[key], value) if key in shared else value
    return out


def experiment_names() -> list[str]:
    from hpsp.platform.world.tables import asset_path

    return sorted(p.stem for p in asset_path("experiments").glob("*.toml"))


def load_experiment(name_or_path: str | Path) -> Experiment:
    """A shipped experiment by name or a file by path, checked whole before anything runs.

    Raises:
        ValueError: an unknown name (listing the shipped ones) or a missing file.
        ExperimentError: a malformed file: an unknown or bad key (in an entry or in
            ``[defaults]``), a duplicate or unknown run
            name, options ``A3CConfig`` refuses, or a run that starts from a later run.
    """
    from hpsp.training.a3c.config import make_config

    path = find_asset("experiments", name_or_path, "experiment", "experiments")
    where = Where(f"experiment file '{path}'", "key", ExperimentError)
    raw = with_defaults(read_toml(path, "experiment file", ExperimentError), where)
    exp = build(Experiment, raw, where)
    names = [r.name for r in exp.runs]
    imitated = [m.name for m in exp.imitations]
    for what, entries in (("runs", exp.runs + exp.imitations), ("evaluations", exp.evaluations),
                          ("plots", exp.plots)):  # fmt: skip
        seen = [e.name for e in entries]
        for n in seen:
            if seen.count(n) > 1 or not n or "/" in n:
                where.fail(
                    f"[[{what}]] name '{n}' must be unique, not empty, without '/'"
                    + (" (among the runs and the imitations)" if what == "runs" else "")
                )
    for m in exp.imitations:
        entry = where.within(f" [[imitations]] '{m.name}'")
        for key in IMITATION_KEYS & set(m.options):
            entry.fail(f"options: '{key}' is the imitation's own key, not an option")
        if m.init.startswith(RUN_PREFIX):
            entry.bad("init", "a checkpoint's path (imitations are done before the runs)", m.init)
        try:
            m.config()
        except (TypeError, ValueError) as e:
            entry.fail(f"options: {e}")
    for k, r in enumerate(exp.runs):
        entry = where.within(f" [[runs]] '{r.name}'")
        for key in OWN_KEYS & set(r.options):
            entry.fail(f"options: '{key}' is the run's own key, not an option")
        before = imitated + names[:k]
        if r.init.startswith(RUN_PREFIX) and r.init[len(RUN_PREFIX) :] not in before:
            entry.bad("init", f"'run:NAME' of an imitation or a run listed before it ({before})",
                      r.init)  # fmt: skip
        try:
            make_config(**(r.options | {"scenario": r.scenario, "frames": r.frames}))
        except (TypeError, ValueError) as e:
            entry.fail(f"options: {e}")
    for e in exp.evaluations:
        for key in ("a", "b"):
            policy = getattr(e, key)
            run = run_of(policy)
            latest_ok = ("", LATEST) if run and run[0] in names else ("",)
            if run and (run[0] not in names + imitated or not valid_mode(run[1])
                        or run[2] not in latest_ok):  # fmt: skip
                where.within(f" [[evaluations]] '{e.name}'").bad(
                    key, f"a policy name or 'run:NAME' (or 'run:NAME?sample', "
                    f"'run:NAME?sample=T', 'run:NAME/latest', 'run:NAME/latest?sample') of a "
                    f"run in {names}, or 'run:NAME[?MODE]' of an imitation in {imitated}",
                    policy)  # fmt: skip
    for p in exp.plots:
        for key in ("runs", "baseline"):
            for run in getattr(p, key):
                if run not in names:
                    where.within(f" [[plots]] '{p.name}'").bad(key, f"names from {names}", run)
        labels = p.legend(exp)
        if len(labels) != len(p.runs):
            where.within(f" [[plots]] '{p.name}'").bad(
                "labels", f"one per run ({len(p.runs)})", p.labels
            )
        if p.mean and len(set(labels)) == len(labels):
            entry = where.within(f" [[plots]] '{p.name}'")
            entry.fail(f"{entry.label('mean')}: no two of its runs share a label; give labels, "
                       "one for the seeds of each configuration")  # fmt: skip
    return exp


@dataclass
class Plan:
    """Where an experiment's files go, and what it has done so far (its state file)."""

    exp: Experiment
    runs: Path  # runs/experiments/<name>
    out: Path  # docs/experiments/<name>
    state: dict[str, Any] = field(default_factory=dict)

    def run_dir(self, name: str) -> Path:
        return self.runs / name

    def weights(self, name: str, latest: bool = False) -> Path:
        """A run's weights for evaluation: its best.pt by greedy evaluation, else (or with
        ``latest``) latest.pt, where it ended; an imitation's imitation.pt."""
        if self.exp.imitation(name):
            return self.run_dir(name) / "imitation.pt"
        best = self.run_dir(name) / "best.pt"
        return best if best.exists() and not latest else self.run_dir(name) / "latest.pt"

    def policy(self, spec: str) -> str:
        """A policy name for ``hpsp compare``: ``run:NAME[/latest][?MODE]`` as
        ``ckpt:WEIGHTS[?MODE]``."""
        run = run_of(spec)
        if run is None:
            return spec
        name, mode, which = run
        return f"ckpt:{self.weights(name, which == LATEST)}" + (f"?{mode}" if mode else "")

    def frames_done(self, name: str) -> int:
        """Frames in the run's newest checkpoint (0 without one)."""
        import torch

        latest = self.run_dir(name) / "latest.pt"
        if not latest.exists():
            return 0
        return int(torch.load(latest, weights_only=True, map_location="cpu")["frames"])

    def run_done(self, r: RunSpec) -> bool:
        """Whether run ``r`` has trained its frames, or the wall time its options give it
        (``wall_time_s``: runs compared per CPU-hour)."""
        import torch

        latest = self.run_dir(r.name) / "latest.pt"
        if not latest.exists():
            return False
        saved = torch.load(latest, weights_only=True, map_location="cpu")
        budget = float(r.options.get("wall_time_s", 0.0))
        return saved["frames"] >= r.frames or 0 < budget <= float(saved.get("seconds", 0.0))

    def imitated(self, name: str) -> dict | None:
        """The summary of an imitation done as its spec says (its file's config is the spec's);
        None where it is not."""
        import torch

        path = self.weights(name)
        if not path.exists():
            return None
        from hpsp.training.imitation import ImitationConfig

        done = torch.load(path, weights_only=True, map_location="cpu")
        spec = dataclasses.asdict(self.exp.imitation(name).config())
        # A field the file lacks is one added since: it was made with its default.
        made = dataclasses.asdict(ImitationConfig()) | done.get("imitation", {})
        return done["summary"] if made == spec else None

    def put(self, kind: str, name: str, change: Callable[[dict], dict]) -> None:
        """Sets one record of the state file to ``change(record)``. The file is read again
        under a lock first, so two processes on one experiment (an evaluation played beside a
        run) keep each other's records."""
        import fcntl

        self.runs.mkdir(parents=True, exist_ok=True)
        with open(self.runs / f".{STATE_FILE}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            self.state = _read_state(self.runs / STATE_FILE)
            self.state[kind][name] = change(self.state[kind].get(name, {}))
            atomic_write_text(self.runs / STATE_FILE, json.dumps(self.state, indent=2) + "\n")


def _read_state(path: Path) -> dict[str, Any]:
    state = json.loads(path.read_text()) if path.exists() else {}
    for kind in ("imitations", "runs", "evaluations"):
        state.setdefault(kind, {})
    return state


def plan_for(exp: Experiment, runs: Path | None = None, out: Path | None = None) -> Plan:
    plan = Plan(exp, Path(runs or Path("runs/experiments") / exp.name),
                Path(out or Path("docs/experiments") / exp.name))  # fmt: skip
    plan.state = _read_state(plan.runs / STATE_FILE)
    return plan


def steps(plan: Plan, replay: Collection[str] = ()) -> list[tuple[str, str, str]]:
    """What the experiment would do now: (kind, name, what), in order; "done" where done. An
    evaluation in ``replay`` is played again; one done with an older simulator says so."""
    out = []
    for m in plan.exp.imitations:
        what = ("done" if plan.imitated(m.name) else f"imitate {m.teacher}: {m.episodes} "
                f"episodes of {m.scenario}")  # fmt: skip
        out.append(("imitation", m.name, what))
    for r in plan.exp.runs:
        done = plan.frames_done(r.name)
        what = ("done" if plan.run_done(r) else f"resume at {done:,} of {r.frames:,} frames"
                if done else f"train {r.frames:,} frames")  # fmt: skip
        budget = float(r.options.get("wall_time_s", 0.0))
        if budget and what != "done":
            what += f" or {budget:,.0f} s of wall time, which comes first"
        out.append(("run", r.name, what))
    for e in plan.exp.evaluations:
        what = f"compare {e.a} (A) with {e.b} (B), {e.trials} trials"
        if e.name in replay:
            what = f"play again (--replay): {what}"
        elif _fresh(plan, e):
            older = _older_simulator(plan, e.name)
            what = f"done, {older} (--replay {e.name} plays it again)" if older else "done"
        out.append(("evaluation", e.name, what))
    for p in plan.exp.plots:
        out.append(("plot", p.name, f"draw {', '.join(p.runs)}"))
    return out


def valid_mode(mode: str) -> bool:
    """Whether a ``run:NAME?MODE`` mode is "" (greedy) or one ``ckpt`` takes."""
    from hpsp.agents.mdsl.policy import mode_of

    if mode == "":
        return True
    try:
        mode_of(mode)
    except ValueError:
        return False
    return True


def run_of(spec: str) -> tuple[str, str, str] | None:
    """``run:NAME[/WHICH][?MODE]`` as (NAME, MODE, WHICH): MODE "" for greedy, WHICH "" for
    the best weights or "latest"; None for a policy name."""
    if not spec.startswith(RUN_PREFIX):
        return None
    ref, _, mode = spec[len(RUN_PREFIX) :].partition("?")
    name, _, which = ref.partition("/")
    return name, mode, which


def fsm_digest(root: Path | None = None) -> str:
    """A digest of the FSM agents' source files (``hpsp.agents.fsm``, or those under ``root``):
    the scripted clearer and defenders an evaluation plays with or against, so that one played
    before they changed is played again. The simulator's own code is not in it: a change there
    replays nothing by itself (``simulator_digest`` marks such an evaluation, ``replay`` plays
    it again)."""
    import hpsp.agents.fsm

    return _source_digest(hpsp.agents.fsm, root)


def simulator_digest(root: Path | None = None) -> str:
    """A digest of the simulator's source files (``hpsp.platform``, or those under ``root``),
    kept with each evaluation played. A change there can change what an evaluation measures (a
    killed body that stood now falls, so a learned clearer stops firing at it), but most do not,
    and an evaluation can take hours: one played before the change is marked, in the step list
    and in results.md, not played again unasked."""
    import hpsp.platform

    return _source_digest(hpsp.platform, root)


def _source_digest(package: Any, root: Path | None) -> str:
    """``source_digest`` of the files under ``root``, else under the package's own folder."""
    from hpsp.training.evaluation import source_digest

    return source_digest(Path(next(iter(package.__path__))) if root is None else root)


def _older_simulator(plan: Plan, name: str) -> str:
    """Empty where evaluation ``name`` was played with the simulator as it is now; else a
    phrase saying it was not."""
    played, now = plan.state["evaluations"].get(name, {}).get("simulator"), simulator_digest()
    if played == now:
        return ""
    if played is None:
        return "played before the simulator's digest was kept"
    return f"played with an older simulator (hpsp.platform {played}, now {now})"


def _fresh(plan: Plan, e: EvaluationSpec) -> bool:
    """Whether evaluation ``e`` was played with its inputs as they are now."""
    record = plan.state["evaluations"].get(e.name, {})
    return record.get("inputs") == _inputs(plan, e) and (plan.out / e.name / JSON).exists()


def _inputs(plan: Plan, e: EvaluationSpec) -> dict[str, Any]:
    """What an evaluation's result depends on: its spec, the frames of the runs it uses, the
    imitations it uses and the FSM agents' code."""
    used = [run[0] for run in map(run_of, (e.a, e.b)) if run]
    runs = [n for n in used if not plan.exp.imitation(n)]
    inputs = {"spec": dataclasses.asdict(e), "frames": {n: plan.frames_done(n) for n in runs},
              "fsm": fsm_digest()}  # fmt: skip
    if len(runs) < len(used):  # the key only where one is used: older records stay fresh
        inputs["imitations"] = {n: plan.imitated(n) for n in used if n not in runs}
    return inputs


def _train(plan: Plan, r: RunSpec, progress: bool) -> dict[str, Any] | None:
    """Trains (or resumes) one run to its frames; None when it was already done."""
    from hpsp.training.a3c.config import make_config
    from hpsp.training.a3c.trainer import train

    done = plan.frames_done(r.name)
    if plan.run_done(r):
        return None
    init = r.init
    if init.startswith(RUN_PREFIX):  # a curriculum goes on from where the stage before ended
        init = str(plan.weights(init[len(RUN_PREFIX) :], latest=True))
    values = r.options | {"scenario": r.scenario, "frames": r.frames, "seed": r.seed}
    cfg = make_config(**values, init="" if done else init)
    return train(cfg, plan.run_dir(r.name), resume=done > 0, progress=progress)


def _record_run(plan: Plan, name: str, seconds: float) -> None:
    plan.put("runs", name, lambda record: {"seconds": record.get("seconds", 0.0) + seconds})


def imitate_run(plan: Plan, m: ImitationSpec, progress: bool = True) -> dict[str, Any] | None:
    """Does one imitation (``hpsp imitate``) into its folder, unless it is done as its spec
    says; None when it was. One cut off (Ctrl-C) keeps nothing and starts over."""
    import shutil

    from hpsp.training.imitation import imitate

    if plan.imitated(m.name):
        return None
    folder = plan.run_dir(m.name)
    for leftover in folder.glob(".demonstrations-*"):  # of a process killed outright
        shutil.rmtree(leftover)
    started = time.perf_counter()
    summary = imitate(m.config(), folder, progress=progress)
    seconds = time.perf_counter() - started  # a new imitation's time alone, not added on
    plan.put("imitations", m.name, lambda record: {"seconds": seconds})
    return summary


def train_run(plan: Plan, r: RunSpec, progress: bool = True) -> dict[str, Any] | None:
    """Trains (or resumes) one run in this process; None when it was already done."""
    started = time.perf_counter()
    summary = _train(plan, r, progress)
    if summary is not None:
        _record_run(plan, r.name, time.perf_counter() - started)
    return summary


def _run_child(path: str, runs: str, out: str, name: str, core: int | None) -> None:
    """One run in a process of its own (``--jobs``): pinned to one core, its output in the
    run's ``experiment.log``; exit status 0 when done, 130 when stopped, 1 when it failed."""
    import os
    import sys
    import traceback

    if core is not None:
        os.sched_setaffinity(0, {core})
    os.environ.setdefault("LP_NUM_THREADS", "0")  # Mesa's own threads would leave the core
    plan = plan_for(load_experiment(path), Path(runs), Path(out))
    log_path = plan.run_dir(name) / "experiment.log"
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "a", buffering=1) as log_file:
        sys.stdout = sys.stderr = log_file
        import logging

        logging.basicConfig(stream=log_file, level=logging.INFO, force=True)
        try:
            summary = _train(plan, plan.exp.run(name), progress=False)
        except BaseException:
            traceback.print_exc()
            sys.exit(1)
    sys.exit(130 if summary is not None and summary["interrupted"] else 0)


def _frames_logged(run: Path) -> int:
    """The frames in the last row of a run's ``updates.csv`` (0 before its first update)."""
    try:
        with open(run / "updates.csv", "rb") as f:
            f.seek(0, 2)
            f.seek(max(f.tell() - 4096, 0))
            last = f.read().decode(errors="replace").strip().splitlines()[-1]
        return int(last.split(",")[1])
    except (OSError, IndexError, ValueError):
        return 0


def train_parallel(plan: Plan, jobs: int, path: str, progress: bool = True) -> None:
    """Trains the runs not yet done, ``jobs`` at a time, each in its own process pinned to its
    own core (a run that starts from another waits for it). SIGTERM or Ctrl-C stops them all
    with their checkpoints and raises KeyboardInterrupt; a failed run raises RunFailedError
    naming its log once the others have ended."""
    import multiprocessing
    import os
    import signal

    from hpsp.training.progress import progress_bar

    context = multiprocessing.get_context("spawn")
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    done_before = {r.name: plan.frames_done(r.name) for r in plan.exp.runs}
    todo = [r for r in plan.exp.runs if not plan.run_done(r)]
    to_train = list(todo)
    finished = {r.name for r in plan.exp.runs} - {r.name for r in todo}
    finished |= {m.name for m in plan.exp.imitations}  # done before the runs
    running: dict[str, tuple[Any, float, int | None]] = {}  # name: (process, start, core)
    failed: list[str] = []
    bar = progress_bar(total=sum(r.frames for r in todo), unit="frame", unit_scale=True,
               initial=sum(done_before[r.name] for r in todo), progress=progress,
               desc="runs")  # fmt: skip

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)

    def progress_of(r: RunSpec) -> int:
        if r.name in finished:
            return r.frames
        return min(r.frames, max(_frames_logged(plan.run_dir(r.name)), done_before[r.name]))

    def reap(name: str) -> int:
        process, start, _ = running.pop(name)
        process.join()
        _record_run(plan, name, time.perf_counter() - start)
        return process.exitcode

    try:
        while todo or running:
            for name in [n for n, (p, _, _) in running.items() if not p.is_alive()]:
                code = reap(name)
                if code == 0:
                    finished.add(name)
                elif code == 130:
                    raise KeyboardInterrupt
                else:
                    failed.append(name)
                    todo.clear()  # start nothing more; let the running ones finish
            ready = [r for r in todo if not r.init.startswith(RUN_PREFIX)
                     or r.init[len(RUN_PREFIX) :] in finished]  # fmt: skip
            while ready and len(running) < jobs:
                r = ready.pop(0)
                todo.remove(r)
                used = [c for _, _, c in running.values()]
                core = min(cores, key=used.count) if cores else None  # the least shared one
                process = context.Process(target=_run_child, name=f"run {r.name}",
                                          args=(path, str(plan.runs), str(plan.out), r.name,
                                                core))  # fmt: skip
                process.start()
                running[r.name] = (process, time.perf_counter(), core)
                bar.write(f"run {r.name}: {r.scenario}, {r.frames:,} frames, core {core} "
                           f"(log {plan.run_dir(r.name) / 'experiment.log'})")  # fmt: skip
            if todo and not ready and not running:
                raise RunFailedError(f"runs {[r.name for r in todo]} wait for a run that failed")
            bar.update(sum(progress_of(r) for r in to_train) - bar.n)
            time.sleep(1.0)
    except KeyboardInterrupt:
        for process, _, _ in running.values():
            if process.is_alive():
                os.kill(process.pid, signal.SIGTERM)  # each writes its checkpoint
        for name in list(running):
            reap(name)
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)
        bar.close()
    if failed:
        logs = ", ".join(str(plan.run_dir(n) / "experiment.log") for n in failed)
        raise RunFailedError(f"runs {failed} failed: see {logs}")


def publish(plan: Plan, r: RunSpec | ImitationSpec) -> Path:
    """The run's weights for evaluation (``Plan.weights``) written to ``r.model`` in 16 bits,
    weights only (a few MB, for git: a fresh clone plays ``ckpt:models/NAME.pt``)."""
    import torch

    from hpsp.agents.mdsl.policy import load_network, save_weights

    source, target = plan.weights(r.name), Path(r.model)
    frames = torch.load(source, weights_only=True, map_location="cpu").get("frames")
    stamp = {"experiment": plan.exp.name, "run": r.name, "frames": frames}
    if target.exists():
        old = torch.load(target, weights_only=True, map_location="cpu")
        if all(old.get(k) == v for k, v in stamp.items()):
            return target  # written from these weights already
    return save_weights(target, load_network(source), half=True, **stamp)


def evaluate(
    plan: Plan, e: EvaluationSpec, workers: int = 1, progress: bool = True, replay: bool = False
) -> dict:
    """Plays one evaluation (``hpsp compare``) into ``out/<name>/``, unless its inputs are as
    they were when it last ran (``replay``: whatever they are)."""
    from hpsp.training.compare import JOURNAL, CompareSpec, compare_policies, compare_table

    if _fresh(plan, e) and not replay:
        return json.loads((plan.out / e.name / JSON).read_text())
    inputs, simulator = _inputs(plan, e), simulator_digest()
    started = time.perf_counter()
    spec = CompareSpec(
        e.scenario,
        in_=e.slot,
        a=plan.policy(e.a),
        b=plan.policy(e.b),
        slots=dict(e.policies),
        trials=e.trials,
        seed=e.seed,
        workers=workers,
        time_limit_s=e.time_limit_s,
        out=plan.out / e.name,
        journal=plan.runs / f"{e.name}.{JOURNAL}",
    )  # beside the runs, not the docs
    result = compare_policies(spec, progress=progress)
    print(compare_table(result["comparison"]))
    seconds = time.perf_counter() - started
    record = {"inputs": inputs, "simulator": simulator, "seconds": seconds}
    plan.put("evaluations", e.name, lambda _: record)
    return result["comparison"]


def draw_plot(plan: Plan, p: PlotSpec) -> list[Path]:
    from hpsp.training.plots import plot_runs

    runs = [plan.run_dir(n) for n in p.runs]
    return plot_runs(runs, plan.out / f"{p.name}.png", p.metrics, labels=p.legend(plan.exp),
                     mean=p.mean, x=p.x)  # fmt: skip


def reach_table(plan: Plan, p: PlotSpec) -> list[str]:
    """Markdown rows: each run's final return and the frames its moving average took to reach
    the baseline runs' final return (the mean of theirs), also as a share of their frames; with
    ``mean``, then each label's: the mean of its runs' finals, and the frames at which the mean
    of their moving averages first reaches the mark."""
    import numpy as np

    from hpsp.training.plots import (
        final_value,
        first_reach,
        frames_to_reach,
        label_groups,
        mean_curve,
        read_run,
    )

    logs = {n: read_run(plan.run_dir(n), p.x) for n in dict.fromkeys(p.runs + p.baseline)}
    target = sum(final_value(logs[n], "return", p.window) for n in p.baseline) / len(p.baseline)
    baseline_frames = sum(logs[n].columns[p.x][-1] for n in p.baseline) / len(p.baseline)
    names = ", ".join(plan.exp.run(n).label or n for n in p.baseline)
    rows = [f"The mark: the final return of {names} (mean of the last {p.window} episodes): "
            f"{target:.3f}, after {baseline_frames:,.0f} frames. Frames to reach it: the first "
            f"episode where the mean of the last {p.window} reaches it.", "",
            "| run | final return | frames to reach the mark | share of the baseline's frames |",
            "|---|---|---|---|"]  # fmt: skip
    for n in p.runs:
        reached = frames_to_reach(logs[n], "return", target, p.window)
        frames, share = ("not reached", "-") if reached is None else (
            f"{reached:,}", f"{reached / baseline_frames:.2f}")  # fmt: skip
        final = final_value(logs[n], "return", p.window)
        rows.append(f"| {plan.exp.run(n).label or n} | {final:.3f} | {frames} | {share} |")
    if not p.mean:
        return _in_units(rows, p.x)
    rows += ["", "The same for the mean curve of each label's runs (the seeds of a "
             "configuration): the mean of their moving averages, over the frames all of them "
             "cover.", "",
             "| runs | final return, mean of the runs' | frames for the mean curve to reach the "
             "mark | share of the baseline's frames |", "|---|---|---|---|"]  # fmt: skip
    for label, indices in label_groups(p.legend(plan.exp)):
        group = [logs[p.runs[i]] for i in indices]
        final = float(np.mean([final_value(log, "return", p.window) for log in group]))
        curve = mean_curve(group, "return", [p.window] * len(group))
        at = None if curve is None else first_reach(curve[0], curve[1], target)
        frames, share = ("not reached", "-") if at is None else (
            f"{at:,.0f}", f"{at / baseline_frames:.2f}")  # fmt: skip
        rows.append(f"| {label} ({len(group)}) | {final:.3f} | {frames} | {share} |")
    return _in_units(rows, p.x)


def _in_units(rows: list[str], x: str) -> list[str]:
    """The reach table's rows in the unit of its plot's x: frames, or seconds of wall time."""
    if x == "frames":
        return rows
    return [row.replace("frames", "seconds").replace("Frames", "Seconds") for row in rows]


NOTES = "## Notes"  # a results page's hand-written section, from this heading to the end


def kept_notes(page: Path) -> str:
    """The hand-written ``## Notes`` section of an experiment's page (kept when the page is
    written again), or ""."""
    text = page.read_text(encoding="utf-8") if page.is_file() else ""
    at = text.find(f"\n{NOTES}\n")
    return "\n" + text[at + 1 :] if at >= 0 else ""


def results_markdown(plan: Plan, docs: dict[str, dict], command: str) -> str:
    """``results.md``: the runs with their frames and time, each evaluation's table, the plots."""
    from hpsp.training.compare import compare_table

    exp = plan.exp
    reproduce = f"Reproduce: `{command}` (resumes what is done). Times are this machine's."
    lines = [f"# Experiment `{exp.name}`", "", exp.description.strip(), "", reproduce, ""]
    if exp.imitations:
        lines += ["## Imitations", "", "| imitation | scenario | teacher | episodes | steps | "
                  "held-out cross-entropy | greedy action the teacher's (held out) | init | "
                  "time (h) |", "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for m in exp.imitations:
        seconds = plan.state["imitations"].get(m.name, {}).get("seconds", 0.0)
        done = plan.imitated(m.name)
        figures = ("not done",) * 3
        if done:
            figures = (f"{done['steps']:,.0f}", f"{done['held_out_cross_entropy']:.3f}",
                       f"{done['held_out_agreement']:.0%}")  # fmt: skip
        lines.append(
            f"| {m.label or m.name} | {m.scenario} | {m.teacher} | {m.episodes} | "
            f"{' | '.join(figures)} | {m.init or '-'} | {seconds / 3600:.2f} |"
        )
    if exp.runs:
        lines += [""] if exp.imitations else []
        lines += ["## Runs", "", "| run | scenario | frames | seed | init | options | time (h) |",
                  "|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in exp.runs:
        seconds = plan.state["runs"].get(r.name, {}).get("seconds", 0.0)
        options = ", ".join(f"{k}={v}" for k, v in r.options.items()) or "-"
        lines.append(
            f"| {r.label or r.name} | {r.scenario} | {plan.frames_done(r.name):,} | {r.seed} | "
            f"{r.init or '-'} | {options} | {seconds / 3600:.2f} |"
        )
    for e in exp.evaluations:
        if e.name not in docs:
            continue
        seconds = plan.state["evaluations"].get(e.name, {}).get("seconds", 0.0)
        others = ", ".join(f"{k}={v}" for k, v in e.policies.items()) or "as the scenario has"
        lines += ["", f"## {e.name}", "",
                  f"`{e.scenario}`, slot `{e.slot}`, other slots: {others}; {e.trials} paired "
                  f"trials from seed {e.seed}; played in {seconds / 60:.1f} min.", "",
                  "```", compare_table(docs[e.name]), "```", "",
                  f"![{e.name}]({e.name}/compare.png)"]  # fmt: skip
        if older := _older_simulator(plan, e.name):
            lines += ["", f"Note: {older}; `{command} --replay {e.name}` plays it again."]
    for p in exp.plots:
        lines += ["", f"## {p.name}", "", f"![{p.name}]({p.name}.png)"]
        if p.baseline:
            lines += ["", *reach_table(plan, p)]
    return "\n".join(lines) + "\n"


def check_replay(exp: Experiment, replay: Collection[str]) -> None:
    """Refuses a ``replay`` name that is not one of the experiment's evaluations."""
    names = [e.name for e in exp.evaluations]
    if unknown := sorted(set(replay) - set(names)):
        raise ExperimentError(
            f"--replay: {', '.join(map(repr, unknown))} is not an evaluation of {exp.name} "
            f"(its evaluations: {', '.join(names) or 'none'})"
        )


def run_experiment(
    name_or_path: str | Path,
    runs: Path | None = None,
    out: Path | None = None,
    workers: int = 1,
    progress: bool = True,
    jobs: int = 1,
    replay: Collection[str] = (),
) -> Plan:
    """Does every step of the experiment not done yet, then writes its ``results.md``.

    ``jobs`` > 1 trains that many runs at a time, each in a process of its own pinned to a core
    (``train_parallel``); ``workers`` is the evaluations' processes. The evaluations named in
    ``replay`` are played again whether or not their inputs changed.

    A run cut off (Ctrl-C, SIGTERM) keeps its checkpoint and raises KeyboardInterrupt: the same
    call resumes it.
    """
    exp = load_experiment(name_or_path)
    check_replay(exp, replay)
    plan = plan_for(exp, runs, out)
    plan.runs.mkdir(parents=True, exist_ok=True)
    plan.out.mkdir(parents=True, exist_ok=True)
    for m in exp.imitations:  # first: runs may start from them
        print(f"imitation {m.name}: {m.teacher} in {m.scenario}, {m.episodes} episodes")
        imitate_run(plan, m, progress)
        if m.model:
            print(f"model {m.name}: {publish(plan, m)}")
    if jobs > 1:
        train_parallel(plan, jobs, str(name_or_path), progress)
    for r in exp.runs:  # in this process (with jobs > 1 they are done by now)
        print(f"run {r.name}: {r.scenario}, {r.frames:,} frames")
        summary = train_run(plan, r, progress)
        if summary is not None and summary["interrupted"]:
            raise KeyboardInterrupt
        if r.model:
            print(f"model {r.name}: {publish(plan, r)}")
    docs = {}
    for e in exp.evaluations:
        print(f"evaluation {e.name}: {e.a} (A) against {e.b} (B) in {e.scenario}")
        docs[e.name] = evaluate(plan, e, workers, progress, e.name in replay)
    for p in exp.plots:
        print("plot:", ", ".join(str(path) for path in draw_plot(plan, p)))
    command = f"hpsp experiment {name_or_path}"
    page = plan.out / "results.md"
    written = results_markdown(plan, docs, command) + kept_notes(page)
    atomic_write_text(page, written)
    print(f"results: {plan.out / 'results.md'}")
    return plan
