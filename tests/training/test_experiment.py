"""``hpsp experiment``: a small experiment file trained, evaluated and plotted by one command,
the finished steps kept on a second call, a curriculum run started from the run before it, and
malformed files refused before anything runs."""

import json
import subprocess
import sys

import pytest
import torch

from hpsp.training.experiments import ExperimentError, experiment_names, load_experiment

TINY = """
name = "tiny"
description = "Two short runs on basic, the second from the first; one comparison; one plot."

[[runs]]
name = "first"
scenario = "basic"
frames = 800
seed = 3
options = { workers = 1, envs_per_worker = 2, render = false, eval_episodes = 0 }

[[runs]]
name = "second"
label = "second (from first)"
scenario = "basic"
frames = 800
init = "run:first"
options = { workers = 1, envs_per_worker = 2, render = false, eval_episodes = 0 }

[[evaluations]]
name = "second-vs-random"
scenario = "basic"
a = "random"
b = "run:second"
trials = 2
seed = 900000

[[plots]]
name = "curves"
runs = ["first", "second"]
"""


def hpsp(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "hpsp.training.cli", *args], capture_output=True, text=True, cwd=cwd
    )


def test_an_experiment_runs_whole_then_keeps_what_is_done(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    runs, out = tmp_path / "runs", tmp_path / "docs"
    args = ("experiment", str(path), "--runs", str(runs), "--out", str(out), "--no-progress")
    first = hpsp(*args)
    assert first.returncode == 0, first.stderr
    for name in ("first", "second"):
        assert torch.load(runs / name / "latest.pt", weights_only=True)["frames"] >= 800
    second_cfg = json.loads((runs / "second" / "config.json").read_text())
    assert second_cfg["init"] == str(runs / "first" / "latest.pt"), "started from run:first"
    doc = json.loads((out / "second-vs-random" / "compare.json").read_text())
    assert doc["trials"] == 2 and doc["seeds"] == [900000, 900001]
    assert doc["policies"]["B"] == f"ckpt:{runs / 'second' / 'latest.pt'}"
    assert (out / "curves.png").stat().st_size > 0 and (out / "curves.svg").exists()
    results = (out / "results.md").read_text()
    assert "| second (from first) | basic | 800 |" in results
    assert "second-vs-random" in results and "![curves](curves.png)" in results
    stamps = {
        p: p.stat().st_mtime_ns
        for p in (runs / "first" / "latest.pt", out / "second-vs-random" / "compare.json")
    }
    again = hpsp(*args)
    assert again.returncode == 0, again.stderr
    assert again.stdout.count("done") == 3, again.stdout  # two runs and the evaluation
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps, "nothing done twice"
    more = hpsp(*args[:2], "--runs", str(runs), "--out", str(out), "--dry-run")
    assert more.returncode == 0 and "done" in more.stdout


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (('init = "run:first"', 'init = "run:nobody"'), "key 'init' must be 'run:NAME' of a run"),
        (('b = "run:second"', 'b = "run:later"'), "key 'b' must be a policy name or 'run:NAME'"),
        (('runs = ["first", "second"]', 'runs = ["third"]'), "key 'runs' must be names from"),
        (("workers = 1, envs", "workers = 0, envs"), "parameter 'workers' must be in [1, 64]"),
        (("workers = 1, envs", "seed = 1, envs"), "'seed' is the run's own key"),
        (("frames = 800\nseed = 3", "frames = -1\nseed = 3"), "key 'frames' must be"),
        (('name = "second"\n', 'name = "first"\n'), "name 'first' must be unique"),
    ],
)
def test_a_malformed_file_is_refused_naming_the_entry_and_key(tmp_path, change, message):
    path = tmp_path / "bad.toml"
    path.write_text(TINY.replace(*change, 1))
    with pytest.raises(ExperimentError) as e:
        load_experiment(path)
    assert message in str(e.value) and str(path) in str(e.value)
    out = hpsp("experiment", str(path), "--runs", str(tmp_path / "r"), "--out", str(tmp_path / "o"))
    assert out.returncode == 2 and message in out.stderr
    assert not (tmp_path / "r").exists() and not (tmp_path / "o").exists()


def test_the_shipped_experiments_load_and_an_unknown_name_lists_them():
    names = experiment_names()
    assert names, "experiments are shipped"
    for name in names:
        exp = load_experiment(name)
        assert exp.name == name and exp.runs
    out = hpsp("experiment", "nothing-such")
    assert out.returncode == 2 and "unknown experiment 'nothing-such'" in out.stderr
    assert all(n in out.stderr for n in names)
