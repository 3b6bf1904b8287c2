"""ViZDoom scenarios through the user's commands: hpsp train, hpsp run and hpsp compare."""

import json
import subprocess
import sys

import pytest

pytest.importorskip("vizdoom", reason="ViZDoom is not installed: pip install 'hpsp[vizdoom]'")


def hpsp(*args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "hpsp.training.cli", *args]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return done


@pytest.mark.slow
def test_hpsp_train_on_vizdoom_writes_a_checkpoint_that_hpsp_run_and_compare_play(tmp_path):
    run = tmp_path / "run"
    hpsp("train", "vizdoom-basic", "--out", str(run), "--workers", "1",
         "--envs-per-worker", "2", "--frames", "400", "--eval-episodes", "1",
         "--no-progress")  # fmt: skip
    ckpt = f"ckpt:{run / 'latest.pt'}"
    out = tmp_path / "played"
    hpsp("run", "vizdoom-basic", "--slot", f"blue_0={ckpt}", "--episodes", "2",
         "--time-limit-s", "2", "--out", str(out), "--no-progress", "--quiet")  # fmt: skip
    results = json.loads((out / "results.json").read_text())
    assert results["policies"] == {"blue_0": ckpt, "target": "doom-bot"}
    assert len(results["episodes"]) == 2
    cmp = tmp_path / "cmp"
    hpsp("compare", "vizdoom-basic", "--in", "blue_0", "--a", "random", "--b", ckpt,
         "--trials", "2", "--time-limit-s", "2", "--out", str(cmp), "--no-progress")  # fmt: skip
    assert (cmp / "compare.json").is_file()


@pytest.mark.slow
def test_trails_of_a_vizdoom_run_are_refused_before_any_episode(tmp_path):
    cmd = [sys.executable, "-m", "hpsp.training.cli", "run", "vizdoom-basic", "--slot",
           "blue_0=random", "--trails", str(tmp_path / "t"),
           "--out", str(tmp_path / "o")]  # fmt: skip
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 2 and "--trails: vizdoom-basic runs in ViZDoom" in done.stderr
    assert not (tmp_path / "o").exists() and not (tmp_path / "t").exists()
