"""Smoke tests of ``hpsp run``: episodes with any mix of policies, tables, JSON and CSV, and
bad slot, policy and profile names refused before anything runs."""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

SLOW = pytest.mark.slow  # a case make test-quick leaves out


def hpsp(*args):
    return subprocess.run(
        [sys.executable, "-m", "hpsp.training.cli", *args], capture_output=True, text=True
    )


@pytest.mark.slow
def test_run_plays_episodes_prints_tables_and_writes_json_and_csv(tmp_path):
    out = hpsp(
        "run", "building-clearance", "--episodes", "2", "--seed", "5", "--time-limit-s", "30",
        "--slot", "blue_0=fsm", "--slot", "red=fsm:hard", "--slot", "red_2=idle",
        "--out", str(tmp_path), "--workers", "2",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "episode 0 (seed 5)" in out.stdout and "episode 1 (seed 6)" in out.stdout
    assert "summary over 2 episodes" in out.stdout and "95% CI" in out.stdout
    assert str(tmp_path / "results.json") in out.stdout
    doc = json.loads((tmp_path / "results.json").read_text())
    assert doc["policies"]["blue_0"] == "fsm" and doc["policies"]["red_0"] == "fsm:hard"
    assert doc["policies"]["red_2"] == "idle"
    assert [e["seed"] for e in doc["episodes"]] == [5, 6]
    rows = list(csv.DictReader((tmp_path / "episodes.csv").open()))
    assert len(rows) == 2 * 4 and {r["slot"] for r in rows} >= {"blue_0", "red_2"}
    assert all(float(r["task_time_s"]) <= 30.0 + 4 / 35 for r in rows)  # within a step
    # The summary, recomputed from the CSV a user gets: per episode, sums over the team's slots.
    for team, size in (("blue", 1), ("red", 3)):
        figures = doc["summary"]["teams"][team]["figures"]
        mine = [[r for r in rows if r["team"] == team and r["episode"] == e] for e in ("0", "1")]
        assert [len(m) for m in mine] == [size, size]
        per_episode = {
            "kills": [sum(int(r["kills"]) for r in m) for m in mine],
            "deaths": [sum(int(r["deaths"]) for r in m) for m in mine],
            "ammo_used": [sum(int(r["ammo_used"]) for r in m) for m in mine],
            "survival_s": [sum(float(r["survival_s"]) for r in m) / size for m in mine],
            "task_time_s": [float(m[0]["task_time_s"]) for m in mine],
        }
        for name, values in per_episode.items():
            f = figures[name]
            half = stats.t.ppf(0.975, 1) * np.std(values, ddof=1) / np.sqrt(2)
            assert f["mean"] == pytest.approx(np.mean(values), abs=1e-3), name
            assert f["ci_low"] == pytest.approx(max(0.0, np.mean(values) - half), abs=1e-2), name
            assert f["ci_high"] == pytest.approx(np.mean(values) + half, abs=1e-2), name
        wins = sum(m[0]["winner"] == team for m in mine)
        ci = stats.binomtest(wins, 2).proportion_ci(method="wilson")
        assert figures["win"]["mean"] == wins / 2
        assert (figures["win"]["ci_low"], figures["win"]["ci_high"]) == pytest.approx(
            (ci.low, ci.high), abs=1e-9
        )


@pytest.mark.slow
def test_the_same_seeds_give_the_same_results_with_one_or_two_workers(tmp_path):
    docs = []
    for workers in ("1", "2"):
        out = hpsp(
            "run", "building-clearance", "--episodes", "2", "--time-limit-s", "20", "--quiet",
            "--slot", "blue_0=fsm", "--out", str(tmp_path / workers), "--workers", workers,
            "--no-progress",
        )  # fmt: skip
        assert out.returncode == 0, out.stderr
        docs.append(json.loads((tmp_path / workers / "results.json").read_text()))
    assert docs[0]["episodes"] == docs[1]["episodes"]


@pytest.mark.parametrize(
    ("slot", "message"),
    [
        ("blue_0=wizard", "unknown policy 'wizard'"),
        pytest.param(
            "red=fsm:expert",
            "unknown FSM profile 'expert'; profiles: ['easy', 'hard', 'normal']",
            marks=SLOW,
        ),
        pytest.param("green_0=fsm", "unknown slot 'green_0'", marks=SLOW),
        pytest.param("blue_0", "--slot must be SLOT=POLICY", marks=SLOW),
    ],
)
def test_unknown_names_are_refused_before_anything_runs(tmp_path, slot, message):
    out = hpsp("run", "building-clearance", "--slot", slot, "--out", str(tmp_path / "r"))
    assert out.returncode == 2
    assert message in out.stderr
    if "policy" in message:
        assert "fsm-clearer" in out.stderr and "scripted" in out.stderr
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_a_learned_slot_without_a_policy_is_refused(tmp_path):
    out = hpsp("run", "building-clearance", "--out", str(tmp_path / "r"))
    assert out.returncode == 2 and "give it a policy, e.g. blue_0=fsm" in out.stderr
    assert not (tmp_path / "r").exists()
