"""A3C on Ray: two worker actors around a parameter server give a run folder like a local one,
a killed worker actor is restarted and counted, and a run resumes across backends."""

import csv
import importlib.util
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import torch

from hpsp.training.a3c.config import make_config
from hpsp.training.a3c.ray_backend import train as train_on_ray
from hpsp.training.a3c.runfolder import load_training_checkpoint
from hpsp.training.a3c.trainer import train
from tests.conftest import assert_same_training_state

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("ray") is None, reason="Ray is not installed: pip install 'hpsp[ray]'"
)
SMALL = {"algo": "a3c", "workers": 2, "envs_per_worker": 2, "render": False, "memory_steps": 2,
         "n_steps": 10,         "eval_episodes": 1}  # fmt: skip


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def worker_actor_pids() -> list[int]:
    """The processes of live worker actors (Ray names each process after its actor)."""
    pids = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                cmdline = (proc / "cmdline").read_bytes()
            except OSError:
                continue
            if cmdline.startswith(b"ray::WorkerActor"):
                pids.append(int(proc.name))
    return pids


@pytest.mark.slow
def test_a_ray_run_with_two_workers_writes_a_run_folder_like_a_local_one(tmp_path, ray_cluster):
    cfg = make_config(frames=800, checkpoint_every_frames=200, **SMALL)
    summary = train_on_ray(cfg, tmp_path, progress=False)
    assert summary["frames"] >= 800 and summary["updates"] >= 10 and summary["restarts"] == 0
    updates = rows(tmp_path / "updates.csv")
    assert len(updates) == summary["updates"] and {u["worker"] for u in updates} == {"0", "1"}
    # The parameter server counts every push: the logged counters climb one update at a time.
    assert sorted(int(u["update"]) for u in updates) == list(range(1, len(updates) + 1))
    assert all(int(u["frames"]) == 80 * int(u["update"]) for u in updates)
    latest = torch.load(tmp_path / "latest.pt", weights_only=True)
    assert latest["frames"] == summary["frames"] and latest["updates"] == summary["updates"]
    assert (tmp_path / "previous.pt").is_file() and len(latest["rng"]["workers"]) == 2
    assert all(r is not None for r in latest["rng"]["workers"])
    best = torch.load(tmp_path / "best.pt", weights_only=True)
    assert best["eval"]["return"] == latest["best_eval_return"]
    # The global model moved: a checkpoint's weights are the parameter server's, not the start.
    previous = torch.load(tmp_path / "previous.pt", weights_only=True)
    assert any(not torch.equal(v, previous["model"][k]) for k, v in latest["model"].items())
    episodes = rows(tmp_path / "episodes.csv")
    assert episodes and {"seed", "length", "reward_hit", "reward_time"} <= set(episodes[0])


@pytest.mark.slow
def test_a_ray_run_resumes_where_its_checkpoint_stood_and_locally_too(tmp_path, ray_cluster):
    one = SMALL | {"workers": 1}
    train_on_ray(make_config(frames=300, **one), tmp_path, progress=False)
    saved, _ = load_training_checkpoint(tmp_path)
    again = train_on_ray(make_config(frames=saved["frames"], **one), tmp_path, resume=True,
                         progress=False)  # fmt: skip
    reloaded = torch.load(tmp_path / "latest.pt", weights_only=True)
    assert again["frames"] == saved["frames"]
    assert_same_training_state(saved, reloaded)
    more = train(make_config(frames=saved["frames"] + 200, **one), tmp_path, resume=True,
                 progress=False)  # fmt: skip
    assert more["frames"] >= saved["frames"] + 200 and more["updates"] > saved["updates"]


@pytest.mark.slow
def test_a_killed_worker_actor_is_restarted_counted_and_both_train_on(tmp_path, ray_cluster):
    killed, trained_on = [], []

    def trained_after_restart() -> set[str]:
        return {u["worker"] for u in rows(tmp_path / "updates.csv") if u.get("restarts") == "1"}

    def kill_one_then_stop():
        # Kills a worker actor once updates flow; then stops the run (SIGTERM, a clean stop)
        # once both workers have pushed updates after the restart. The run's frames are more
        # than it can reach first: how soon Ray brings the actor back depends on the load.
        deadline = time.time() + 600
        updates = tmp_path / "updates.csv"
        while time.time() < deadline and not killed:
            pids = worker_actor_pids()
            if updates.exists() and len(rows(updates)) >= 2 and pids:
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])
            time.sleep(0.2)
        while time.time() < deadline and not trained_on:
            if trained_after_restart() == {"0", "1"}:
                trained_on.append(True)
            time.sleep(0.2)
        os.kill(os.getpid(), signal.SIGTERM)

    thread = threading.Thread(target=kill_one_then_stop)
    thread.start()
    summary = train_on_ray(make_config(frames=10**7, **SMALL), tmp_path, progress=False)
    thread.join()
    assert killed, "a worker actor was killed"
    assert trained_on, "both workers pushed updates after the restart"
    assert summary["restarts"] == 1 and summary["interrupted"]
    updates = rows(tmp_path / "updates.csv")
    assert int(updates[-1]["restarts"]) == 1
    latest = torch.load(tmp_path / "latest.pt", weights_only=True)
    assert latest["restarts"] == 1 and sorted(latest["incarnations"]) == [0, 1]
    assert latest["frames"] == summary["frames"] and latest["updates"] == summary["updates"]


def test_hpsp_train_refuses_an_address_without_the_ray_backend_before_any_work(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "hpsp.training.cli", "train", "--frames", "100", "--no-render",
         "--out", str(tmp_path / "run"), "--address", "auto"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert out.returncode == 2 and "--address: give it with backend ray" in out.stderr
    assert not (tmp_path / "run" / "config.json").exists()


@pytest.mark.slow
def test_a_ppo_run_on_ray_pushes_each_minibatch_and_resumes_locally(tmp_path, ray_cluster):
    ppo = SMALL | {"algo": "ppo", "n_steps": 8, "minibatches": 2}
    summary = train_on_ray(make_config(frames=300, **ppo), tmp_path, progress=False)
    updates = rows(tmp_path / "updates.csv")
    assert {u["worker"] for u in updates} == {"0", "1"}
    assert all(int(u["gradients"]) == 4 for u in updates), "2 epochs of 2 minibatches"
    # The parameter server counts every minibatch's push.
    assert summary["updates"] == sum(int(u["gradients"]) for u in updates)
    more = train(make_config(frames=summary["frames"] + 200, **ppo), tmp_path, resume=True,
                 progress=False)  # fmt: skip
    assert more["updates"] > summary["updates"]
