"""Evaluation on Ray: episodes and paired trials as Ray actor tasks give exactly the local
backend's results for the same seeds, from Python and from the command line."""

import importlib.util
import json
import subprocess
import sys
from dataclasses import asdict

import pytest

from hpsp.platform.env.scenario import load_scenario
from hpsp.training.compare import compare
from hpsp.training.evaluation import run_episodes

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("ray") is None, reason="Ray is not installed: pip install 'hpsp[ray]'"
)
SLOW = pytest.mark.slow  # a case make test-quick leaves out


@pytest.mark.slow
def test_episodes_on_ray_are_the_local_episodes_for_the_same_seeds(ray_cluster):
    shooting = load_scenario("shooting-range", render=False, audio=False, time_limit_s=3.0,
                             policies={"blue_0": "scripted"})  # fmt: skip
    here = run_episodes(shooting, 4, seed=7, workers=1)
    on_ray = run_episodes(shooting, 4, seed=7, workers=2, backend="ray")
    assert on_ray == here  # every slot's kills, shots, hits, damage, survival, shot for shot
    assert [e.seed for e in on_ray] == [7, 8, 9, 10]
    assert sum(s["shots"] for e in here for s in e.slots.values()) > 0  # something to differ


@pytest.mark.slow
def test_paired_trials_on_ray_are_the_local_ones(ray_cluster):
    basic = load_scenario("basic", render=False, audio=False)
    here = compare(basic, "blue_0", "random", "scripted", trials=3, seed=4)
    on_ray = compare(basic, "blue_0", "random", "scripted", trials=3, seed=4, backend="ray")
    assert on_ray["rows"] == here["rows"] and on_ray["differences"] == here["differences"]


def test_an_unknown_backend_is_refused_before_any_episode():
    basic = load_scenario("basic", render=False, audio=False, policies={"blue_0": "random"})
    played = []
    with pytest.raises(ValueError, match=r"backend must be one of \('local', 'ray'\)"):
        run_episodes(basic, 2, backend="mpi", on_episode=played.append)
    assert played == []


def hpsp(*args):
    return subprocess.run(
        [sys.executable, "-m", "hpsp.training.cli", *args], capture_output=True, text=True
    )


@pytest.mark.slow
def test_hpsp_run_on_ray_writes_the_episodes_the_local_backend_plays(tmp_path):
    from hpsp.training.evaluation import prepare

    out = hpsp("run", "shooting-range", "--episodes", "2", "--seed", "3", "--time-limit-s", "3",
               "--slot", "blue_0=scripted", "--quiet", "--no-progress", "--out", str(tmp_path),
               "--backend", "ray", "--workers", "2")  # fmt: skip
    assert out.returncode == 0, out.stderr
    doc = json.loads((tmp_path / "results.json").read_text())
    here = run_episodes(prepare("shooting-range", {"blue_0": "scripted"}, 3.0), 2, seed=3)
    assert doc["episodes"] == json.loads(json.dumps([asdict(e) for e in here]))


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--address", "auto"], "--address: give it with backend ray"),
        pytest.param(
            ["--backend", "ray", "--address", "nowhere"],
            "--address: address must be 'auto' or",
            marks=SLOW,
        ),
        pytest.param(
            ["--backend", "ray", "--address", "127.0.0.1:1999"],
            "no Ray cluster answers at",
            marks=SLOW,
        ),
    ],
)
def test_a_bad_address_is_refused_by_option_before_any_episode(tmp_path, extra, message):
    out = hpsp("run", "basic", "--slot", "blue_0=random", "--out", str(tmp_path), *extra)
    assert out.returncode == 2 and message in out.stderr
    assert not (tmp_path / "results.json").exists()
