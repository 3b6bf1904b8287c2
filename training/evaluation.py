"""Evaluation: run N episodes of a scenario for any mix of policies; summaries with intervals.

``run_episodes`` plays episodes ``seed, seed + 1, ...`` (in worker processes if asked; the
results do not depend on how many), ``summarise`` turns them into per-team means with 95%
confidence intervals (Student t for means, Wilson for rates), and ``write_json`` /
``write_csv`` store them. The same functions serve learned-vs-FSM evaluation.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from hpsp.platform.env.metrics import counted_task_time_s as counted_time
from hpsp.platform.env.scenario import Scenario
from hpsp.platform.fileio import atomic_write_text
from hpsp.training.workers import run_in_workers

# Per-slot metrics copied from Match.metrics, in table order.
SLOT_METRICS = (
    "kills",
    "deaths",
    "survived",
    "survival_s",
    "shots",
    "hits",
    "accuracy",
    "damage_dealt",
    "damage_taken",
    "ammo_used",
    "rooms_cleared",
    "return",  # the slot's rewards summed (slots that read observations; 0 for the others)
)
# Per-team figures of an episode that the summary reports, as (name, kind).
TEAM_FIGURES = (
    ("win", "rate"),
    ("kills", "mean"),
    ("deaths", "mean"),
    ("task_time_s", "mean"),
    ("survival_s", "mean"),
    ("survival_rate", "rate"),
    ("ammo_used", "mean"),
    ("accuracy", "mean"),
    ("rooms_cleared", "mean"),
)
# Two-sided 95% quantiles of Student's t for 1-30 degrees of freedom (then t975's expansion).
_T975 = (
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
    2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
)  # fmt: skip
Z975 = 1.959963984540054  # the standard normal's 97.5% quantile


@dataclass
class Episode:
    """One episode's result: its outcome (for the first team) and every slot's metrics."""

    episode: int
    seed: int
    outcome: str
    task_time_s: float
    steps: int
    slots: dict[str, dict[str, Any]]  # slot -> team, policy and SLOT_METRICS
    winner: str  # the team that won, or "" (timeout, blow-up)
    time_limit_s: float = math.inf  # the scenario's


def prepare(scenario: str, slots: dict[str, str], time_limit_s: float | None = None) -> Scenario:
    """The scenario with its policies, checked before anything runs.

    Every slot's policy is built once, so that an unknown slot, policy or profile is refused
    here with the names that exist. Rendering and audio mixing are turned off when no policy
    reads observations.

    Raises:
        SpecError: an unknown scenario (field ``scenario``), slot, policy or profile
            (``slots``), a learned slot left without a policy, or a bad time limit.
    """
    from hpsp.platform.env.policies import make_policy, policy_context
    from hpsp.platform.env.scenario import ScenarioError, load_scenario
    from hpsp.training.specs import SpecError, refuse

    with refuse("scenario", ScenarioError):
        load_scenario(scenario)
    overrides: dict[str, Any] = {}
    if time_limit_s is not None:
        overrides["time_limit_s"] = time_limit_s
        with refuse("time_limit_s", ScenarioError):
            load_scenario(scenario, **overrides)
    overrides["policies"] = slots
    with refuse("slots", ScenarioError):
        s = load_scenario(scenario, **overrides)
    reads = set()
    for name, spec in s.slot_specs():
        if spec.policy == "learned":
            continue
        ctx = policy_context(s, name)
        with refuse("slots", ValueError):  # make_policy's error for an unknown name
            reads.add(make_policy(spec.policy, ctx).reads)
    learned = s.learned_slots
    if learned:
        raise SpecError("slots", f"slot '{learned[0]}' of scenario '{s.name}' is learned: give "
                        f"it a policy, e.g. {learned[0]}=fsm (slots: {s.slot_names})")  # fmt: skip
    if reads == {"perception"}:
        s = load_scenario(scenario, render=False, audio=False, **overrides)
    return s


def counted_task_time_s(e: Episode) -> float:
    """The episode's task time as the figures count it (a failure at the time limit)."""
    return counted_time(e.outcome, e.task_time_s, e.time_limit_s)


def play_episode(backend, episode: int, seed: int) -> Episode:
    """Plays one episode of a backend whose slots all have policies (no learned slots).

    The episode's index picks its layout, so the result does not depend on who plays it.
    """
    backend.reset(seed, episode=episode)
    steps = 0
    while not backend.done:
        backend.step({})
        steps += 1
    specs = backend.scenario.slot_specs()
    teams = list(dict.fromkeys(spec.team for _, spec in specs))
    slots = {}
    for name, spec in specs:
        m = backend.metrics(name)
        slots[name] = {"team": spec.team, "policy": spec.policy} | {k: m[k] for k in SLOT_METRICS}
    last = backend.metrics(specs[0][0])
    outcome = last["outcome"]
    first = teams[0]
    if outcome == "success":
        winner = first
    elif outcome == "failure":
        rest = [t for t in teams if t != first]
        winner = rest[0] if len(rest) == 1 else ""
    else:
        winner = ""
    time_s, limit_s = float(last["task_time_s"]), float(backend.scenario.time_limit_s)
    return Episode(episode, seed, outcome, time_s, steps, slots, winner, limit_s)


def _new_match(scenario: Scenario):
    from hpsp.platform.env.backend import make_backend

    return make_backend(scenario)


def _play(match, job: tuple[int, int]) -> Episode:
    return play_episode(match, *job)


def source_digest(root: Path) -> str:
    """A digest of the Python files under ``root``, their paths and bytes."""
    digest = hashlib.sha256()
    for path in sorted(Path(root).rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:16]


def episode_key(scenario: Scenario) -> str:
    """What an episode of ``scenario`` depends on besides its index and seed: the scenario (its
    slots' policies among it), the bytes of the checkpoints those policies play and hpsp's own
    code (``hpsp.platform``, ``hpsp.agents``, ``hpsp.training``). A journal's episode is reused
    only under the same key, so a change to any of them plays it again."""
    import hpsp.agents
    import hpsp.platform
    import hpsp.training

    digest = hashlib.sha256(json.dumps(asdict(scenario), sort_keys=True, default=str).encode())
    from hpsp.agents.mdsl.models import model_path

    for _, spec in scenario.slot_specs():
        kind, _, argument = spec.policy.partition(":")
        if kind in ("ckpt", "model"):
            name = argument.partition("?")[0]
            try:
                path = Path(name) if kind == "ckpt" else model_path(name)
            except ValueError:
                path = Path("")
            digest.update(path.read_bytes() if path.is_file() else b"no file")
    for package in (hpsp.platform, hpsp.agents, hpsp.training):
        digest.update(source_digest(Path(next(iter(package.__path__)))).encode())
    return digest.hexdigest()[:16]


class Journal:
    """Episodes appended to a JSON-lines file as they finish, each under its key
    (``episode_key``), so that an evaluation cut off (Ctrl-C, a lost machine) goes on where it
    stopped: ``run_episodes`` plays only the episodes the file does not hold under the key."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def episodes(self, key: str) -> dict[int, Episode]:
        """The episodes held under ``key``, by index (a line cut off mid-write is skipped)."""
        found: dict[int, Episode] = {}
        if not self.path.is_file():
            return found
        for line in self.path.read_text(encoding="utf-8").splitlines():
            try:
                record = json.loads(line)
                if record["key"] == key:
                    e = Episode(**record["episode"])
                    found[e.episode] = e
            except (json.JSONDecodeError, KeyError, TypeError):
                continue
        return found

    def add(self, key: str, e: Episode) -> None:
        line = json.dumps({"key": key, "episode": asdict(e)}, default=_plain) + "\n"
        with open(self.path, "a+b") as f:
            if f.tell() and (f.seek(-1, 2), f.read(1))[1] != b"\n":
                line = "\n" + line  # after a line cut off mid-write
            f.write(line.encode("utf-8"))


def _plain(value):
    """A numpy scalar as the Python number it holds (for json)."""
    return value.item()


def run_episodes(
    scenario: Scenario,
    episodes: int,
    seed: int = 0,
    workers: int = 1,
    on_episode: Callable[[Episode], None] | None = None,
    backend: str = "local",
    journal: Journal | None = None,
) -> list[Episode]:
    """Plays ``episodes`` episodes with seeds ``seed .. seed + episodes - 1``.

    Args:
        scenario: a scenario without learned slots.
        episodes: how many, at least 1.
        seed: seed of the first episode.
        workers: processes to play them in (``hpsp.training.workers``: spawned, each pinned to
            one core); 1 plays here. The episodes do not depend on it.
        on_episode: called with each episode as it finishes (in finishing order).
        backend: ``local`` processes or ``ray`` actors (``run_in_workers``); the episodes do
            not depend on it either.
        journal: where finished episodes are kept; those it already holds for this scenario
            (``episode_key``) and seeds are taken from it, not played.

    Returns:
        The episodes in episode order.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes}")
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    if scenario.learned_slots:
        raise ValueError(
            f"slots {scenario.learned_slots} are learned: give each a policy to evaluate"
        )
    key = episode_key(scenario) if journal is not None else ""
    kept = journal.episodes(key) if journal is not None else {}
    done = [kept[k] for k in range(episodes) if k in kept and kept[k].seed == seed + k]
    played = {e.episode for e in done}
    jobs = [(k, seed + k) for k in range(episodes) if k not in played]
    for episode in done:
        if on_episode is not None:
            on_episode(episode)
    for _, episode in run_in_workers(_play, jobs, workers, _new_match, (scenario,), backend):
        if journal is not None:
            journal.add(key, episode)
        done.append(episode)
        if on_episode is not None:
            on_episode(episode)
    return sorted(done, key=lambda e: e.episode)


def t975(df: int) -> float:
    """The two-sided 95% quantile of Student's t with ``df`` degrees of freedom (at least 1).

    The table to 30, then the Cornish-Fisher expansion about the normal quantile (Abramowitz
    and Stegun 26.7.5), within 3e-8 of the exact value there; the normal's alone is 4% short
    at 31 and still 0.1% at 1000.
    """
    if df < 1:
        raise ValueError(f"df must be at least 1, got {df}")
    if df <= len(_T975):
        return _T975[df - 1]
    z, v = Z975, float(df)
    return (
        z
        + (z**3 + z) / (4 * v)
        + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * v**2)
        + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * v**3)
        + (79 * z**9 + 776 * z**7 + 1482 * z**5 - 1920 * z**3 - 945 * z) / (92160 * v**4)
    )


def mean_interval(values: Iterable[float]) -> dict[str, float]:
    """Mean, standard deviation and a 95% Student-t confidence interval of the mean."""
    v = [float(x) for x in values]
    n = len(v)
    mean = sum(v) / n if n else math.nan
    sd = math.sqrt(sum((x - mean) ** 2 for x in v) / (n - 1)) if n > 1 else 0.0
    half = t975(n - 1) * sd / math.sqrt(n) if n > 1 else 0.0
    return {"mean": mean, "sd": sd, "ci_low": mean - half, "ci_high": mean + half, "n": n}


def rate_interval(successes: int, n: int) -> dict[str, float]:
    """A proportion with its 95% Wilson score interval."""
    if n == 0:
        return {"mean": math.nan, "ci_low": math.nan, "ci_high": math.nan, "n": 0}
    p = successes / n
    z2 = Z975**2
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = Z975 * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return {
        "mean": p,
        # Exact at the ends (rounding left 5.6e-17 for none of three).
        "ci_low": 0.0 if successes == 0 else max(0.0, centre - half),
        "ci_high": 1.0 if successes == n else min(1.0, centre + half),
        "n": n,
    }


def team_figures(e: Episode) -> dict[str, dict[str, float]]:
    """Per team, this episode's figures (TEAM_FIGURES): sums over its slots, means of rates."""
    out: dict[str, dict[str, float]] = {}
    for team in dict.fromkeys(s["team"] for s in e.slots.values()):
        rows = [s for s in e.slots.values() if s["team"] == team]
        shots = sum(r["shots"] for r in rows)
        out[team] = {
            "win": float(e.winner == team),
            "kills": float(sum(r["kills"] for r in rows)),
            "deaths": float(sum(r["deaths"] for r in rows)),
            "task_time_s": counted_task_time_s(e),
            "survival_s": sum(r["survival_s"] for r in rows) / len(rows),
            "survival_rate": sum(bool(r["survived"]) for r in rows) / len(rows),
            "ammo_used": float(sum(r["ammo_used"] for r in rows)),
            "accuracy": sum(r["hits"] for r in rows) / shots if shots else 0.0,
            "rooms_cleared": float(max(r["rooms_cleared"] for r in rows)),
        }
    return out


def summarise(episodes: list[Episode]) -> dict[str, Any]:
    """Per team: each figure's mean with a 95% confidence interval; outcome counts."""
    per_episode = [team_figures(e) for e in episodes]
    teams = list(per_episode[0]) if per_episode else []
    summary: dict[str, Any] = {"episodes": len(episodes), "outcomes": {}, "teams": {}}
    for e in episodes:
        summary["outcomes"][e.outcome] = summary["outcomes"].get(e.outcome, 0) + 1
    for team in teams:
        rows = [f[team] for f in per_episode]
        figures = {}
        for name, kind in TEAM_FIGURES:
            values = [r[name] for r in rows]
            if kind == "rate" and name == "win":
                figures[name] = rate_interval(int(sum(values)), len(values))
            else:
                figures[name] = f = mean_interval(values)
                f["ci_low"] = max(0.0, f["ci_low"])  # every figure is a count, a time or a share
                if kind == "rate" or name == "accuracy":  # fractions stay within [0, 1]
                    f["ci_high"] = min(1.0, f["ci_high"])
        policies = sorted(
            {s["policy"] for e in episodes for s in e.slots.values() if s["team"] == team}
        )
        summary["teams"][team] = {"policies": policies, "figures": figures}
    return summary


def episode_table(e: Episode) -> str:
    """One episode as a text table, one row per slot."""
    head = f"episode {e.episode} (seed {e.seed}): {e.outcome}"
    head += f", winner {e.winner}" if e.winner else ""
    head += f", {e.task_time_s:.1f} s"
    cols = ("slot", "policy", "kills", "deaths", "alive", "survival_s", "shots", "hits", "rooms")
    rows = [
        (
            name,
            s["policy"],
            str(s["kills"]),
            str(s["deaths"]),
            "yes" if s["survived"] else "no",
            f"{s['survival_s']:.1f}",
            str(s["shots"]),
            str(s["hits"]),
            str(s["rooms_cleared"]),
        )
        for name, s in e.slots.items()
    ]
    return head + "\n" + text_table(cols, rows)


def summary_table(summary: dict[str, Any]) -> str:
    """The summary as a text table: one row per team and figure, mean [95% CI]."""
    lines = [
        f"summary over {summary['episodes']} episodes: "
        + ", ".join(f"{k} {v}" for k, v in sorted(summary["outcomes"].items()))
    ]
    rows = []
    for team, t in summary["teams"].items():
        for name, _ in TEAM_FIGURES:
            f = t["figures"][name]
            rows.append(
                (
                    team,
                    name,
                    f"{f['mean']:.3g}",
                    f"[{f['ci_low']:.3g}, {f['ci_high']:.3g}]",
                )
            )
    return lines[0] + "\n" + text_table(("team", "figure", "mean", "95% CI"), rows)


def text_table(cols: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    widths = [
        max(len(c), *(len(r[i]) for r in rows)) if rows else len(c) for i, c in enumerate(cols)
    ]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join(
        [fmt.format(*cols), fmt.format(*("-" * w for w in widths))] + [fmt.format(*r) for r in rows]
    )


def write_json(path: Path, header: dict[str, Any], episodes: list[Episode], summary: dict) -> Path:
    """The run's header (scenario, seeds, policies), every episode and the summary, as JSON."""
    doc = header | {"summary": summary, "episodes": [asdict(e) for e in episodes]}
    return atomic_write_text(Path(path), json.dumps(doc, indent=2, allow_nan=True) + "\n")


def write_csv(path: Path, episodes: list[Episode]) -> Path:
    """One row per episode and slot: episode, seed, outcome, winner, the episode's time, its
    task time as the figures count it (``counted_task_time_s``), slot metrics."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        [
            "episode",
            "seed",
            "outcome",
            "winner",
            "episode_time_s",
            "task_time_s",
            "slot",
            "team",
            "policy",
            *SLOT_METRICS,
        ]
    )
    for e in episodes:
        for name, s in e.slots.items():
            w.writerow(
                [
                    e.episode,
                    e.seed,
                    e.outcome,
                    e.winner,
                    f"{e.task_time_s:.4f}",
                    f"{counted_task_time_s(e):.4f}",
                    name,
                    s["team"],
                    s["policy"],
                    *(s[k] for k in SLOT_METRICS),
                ]
            )
    return atomic_write_text(Path(path), buf.getvalue())
