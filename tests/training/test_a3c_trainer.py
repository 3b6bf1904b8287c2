"""A3C training runs: their directory, resuming exactly, falling back past a corrupt
checkpoint, and a killed worker replaced while training goes on."""

import csv
import dataclasses
import json
import multiprocessing as mp
import os
import signal
import threading
import time

import pytest
import torch

from hpsp.training.a3c.config import make_config
from hpsp.training.a3c.runfolder import CsvLog, load_training_checkpoint
from hpsp.training.a3c.setup import NetworkSpec, initial_network, make_env, network_config, run_envs
from hpsp.training.a3c.trainer import LocalWorkers, make_worker, train
from hpsp.training.a3c.worker import UpdateReport
from tests.conftest import assert_same_training_state

SMALL = {"algo": "a3c", "workers": 2, "envs_per_worker": 2, "render": False, "memory_steps": 2,
         "n_steps": 10,         "eval_episodes": 1}  # fmt: skip


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_a_run_writes_its_config_logs_and_checkpoints(tmp_path):
    cfg = make_config(frames=800, checkpoint_every_frames=200, **SMALL)
    summary = train(cfg, tmp_path, progress=False)
    assert summary["frames"] >= 800 and summary["updates"] >= 10
    as_json = json.loads(json.dumps(cfg.as_dict()))  # its tuples lists
    assert json.loads((tmp_path / "config.json").read_text()) == as_json
    updates = rows(tmp_path / "updates.csv")
    assert len(updates) >= summary["updates"] and {u["worker"] for u in updates} == {"0", "1"}
    latest = torch.load(tmp_path / "latest.pt", weights_only=True)
    assert latest["frames"] == summary["frames"] and latest["updates"] == summary["updates"]
    assert (tmp_path / "previous.pt").is_file()
    assert latest["best_eval_return"] > -1e9 and len(latest["rng"]["workers"]) == 2
    best = torch.load(tmp_path / "best.pt", weights_only=True)
    assert best["eval"]["return"] == latest["best_eval_return"]
    assert best["eval"]["mode"] == "sample" and summary["eval_mode"] == "sample", "it says which"
    episodes = rows(tmp_path / "episodes.csv")
    assert episodes and {"seed", "length", "reward_hit", "reward_time"} <= set(episodes[0])
    assert all(int(e["length"]) == 88 or e["outcome"] != "timeout" for e in episodes)
    assert sum(float(e["reward_time"]) for e in episodes) < 0
    limit_s = make_env(cfg).scenario.time_limit_s  # a failure's task time, as the figures count
    for e in episodes:
        counted = float(e["episode_time_s"]) if e["outcome"] == "success" else limit_s
        assert float(e["task_time_s"]) == pytest.approx(counted)
    assert list((tmp_path / "tb").glob("events.out.tfevents.*")), "TensorBoard logs"


@pytest.mark.slow
def test_a_resumed_run_continues_from_exactly_where_its_checkpoint_stood(tmp_path):
    train(make_config(frames=300, **SMALL), tmp_path, progress=False)
    saved, _ = load_training_checkpoint(tmp_path)
    # Resuming with nothing left to do writes back the state it loaded.
    summary = train(make_config(frames=saved["frames"], **SMALL), tmp_path, resume=True,
                    progress=False)  # fmt: skip
    again = torch.load(tmp_path / "latest.pt", weights_only=True)
    assert summary["frames"] == saved["frames"]
    assert_same_training_state(saved, again)
    more = train(make_config(frames=saved["frames"] + 200, **SMALL), tmp_path, resume=True,
                 progress=False)  # fmt: skip
    assert more["frames"] >= saved["frames"] + 200 and more["updates"] > saved["updates"]


@pytest.mark.slow
def test_one_worker_repeats_its_run_from_the_seed_and_another_seed_starts_elsewhere(tmp_path):
    """The seed fixes the fresh weights too (they were drawn from the process's own random
    state before): one worker's run is the same run again, update for update."""
    one = {**SMALL, "workers": 1, "eval_episodes": 0}
    runs = {name: tmp_path / name for name in ("a", "again", "other")}
    for name, folder in runs.items():
        torch.manual_seed(1234 + len(name))  # what the process's state was must not matter
        train(make_config(frames=400, seed=7 if name != "other" else 8, **one), folder,
              progress=False)  # fmt: skip
    a, again, other = (torch.load(f / "latest.pt", weights_only=True) for f in runs.values())
    for k, v in a["model"].items():
        assert torch.equal(v, again["model"][k]), k
    losses = [[u["policy_loss"] for u in rows(f / "updates.csv")] for f in runs.values()]
    assert losses[0] == losses[1] and losses[0][0] != losses[2][0]
    assert not all(torch.equal(v, other["model"][k]) for k, v in a["model"].items())


@pytest.mark.slow
def test_a_corrupt_newest_checkpoint_falls_back_to_the_one_before(tmp_path, caplog):
    train(make_config(frames=300, checkpoint_every_frames=100, **SMALL), tmp_path, progress=False)
    previous = torch.load(tmp_path / "previous.pt", weights_only=True)
    (tmp_path / "latest.pt").write_bytes(b"not a checkpoint")
    payload, path = load_training_checkpoint(tmp_path)
    assert path.name == "previous.pt" and payload["frames"] == previous["frames"]
    assert "latest.pt is unreadable" in caplog.text
    (tmp_path / "previous.pt").write_bytes(b"")
    with pytest.raises(ValueError, match="has no readable checkpoint"):
        load_training_checkpoint(tmp_path)


@pytest.mark.slow
def test_a_killed_worker_is_replaced_and_training_finishes(tmp_path):
    killed = []

    def kill_one():
        deadline = time.time() + 60
        while time.time() < deadline and not killed:
            updates = tmp_path / "updates.csv"
            if updates.exists() and len(rows(updates)) >= 4:
                victim = mp.active_children()[0]
                os.kill(victim.pid, signal.SIGKILL)
                killed.append(victim.pid)
            time.sleep(0.2)

    thread = threading.Thread(target=kill_one)
    thread.start()
    summary = train(make_config(frames=1200, **SMALL), tmp_path, progress=False)
    thread.join()
    assert killed, "a worker was killed"
    assert summary["restarts"] >= 1 and summary["frames"] >= 1200
    assert int(rows(tmp_path / "updates.csv")[-1]["restarts"]) >= 1


def test_a_network_spec_holds_a_runs_choices_and_defaults_to_a3cs():
    assert NetworkSpec.of(make_config()) == NetworkSpec()
    cfg = make_config(actions="branches", memory_stride=3, use_audio=False, encoders="enc",
                      freeze_encoders=True)  # fmt: skip
    assert NetworkSpec.of(cfg) == NetworkSpec(actions="branches", memory_stride=3,
                                              use_audio=False, encoders="enc",
                                              freeze_encoders=True)  # fmt: skip


@pytest.mark.slow
def test_a_run_can_start_from_another_runs_weights(tmp_path):
    first = tmp_path / "first"
    train(make_config(frames=200, **SMALL), first, progress=False)
    saved = torch.load(first / "latest.pt", weights_only=True)["model"]
    cfg = make_config(frames=200, init=str(first / "latest.pt"), **SMALL)
    env = make_env(cfg)
    net = initial_network(NetworkSpec.of(cfg), env)
    for k, v in saved.items():
        assert torch.equal(net.state_dict()[k], v), k
    # Remembered steps further apart: every weight keeps its shape, so they all carry over.
    init = str(first / "latest.pt")
    strided = make_config(frames=200, init=init, **(SMALL | {"memory_stride": 4}))
    net = initial_network(NetworkSpec.of(strided), env)
    assert net.cfg.memory_stride == 4 and net.cfg.memory_span == 4 * SMALL["memory_steps"]
    for k, v in saved.items():
        assert torch.equal(net.state_dict()[k], v), k
    other = make_config(frames=200, init=str(first / "latest.pt"), **(SMALL | {"memory_steps": 3}))
    with pytest.raises(ValueError, match=r"another network: memory_steps 2 \(this run 3\)"):
        initial_network(NetworkSpec.of(other), env)
    env.close()


@pytest.mark.slow
def test_pretrained_encoders_start_the_run_and_frozen_stay_as_they_were(tmp_path):
    from hpsp.agents.mdsl.autoencoder import Autoencoder, save_encoders

    cfg = make_config(frames=300, **SMALL)
    env = make_env(cfg)
    torch.manual_seed(7)
    pretrained = Autoencoder(network_config(NetworkSpec.of(cfg), env))
    save_encoders(tmp_path / "enc" / "encoders.pt", pretrained)
    env.close()
    frozen = make_config(frames=300, encoders=str(tmp_path / "enc"), freeze_encoders=True,
                         **SMALL)  # fmt: skip
    torch.manual_seed(3)  # the run's fresh layers start as ``start``'s
    train(frozen, tmp_path / "run", progress=False)
    saved = torch.load(tmp_path / "run" / "latest.pt", weights_only=True)
    assert saved["updates"] >= 3
    for k, v in pretrained.image.state_dict().items():
        assert torch.equal(saved["model"][f"encoders.rgb.{k}"], v), k
    for k, v in pretrained.audio.state_dict().items():
        assert torch.equal(saved["model"][f"encoders.audio.{k}"], v), k
    torch.manual_seed(3)
    start = initial_network(NetworkSpec.of(frozen), make_env(frozen))
    learnt = start.state_dict()["decision.rgb.weight"]
    assert not torch.equal(saved["model"]["decision.rgb.weight"], learnt), "the rest learns"
    assert torch.equal(start.state_dict()["encoders.rgb.fc.1.weight"],
                       pretrained.image.state_dict()["fc.1.weight"])  # fmt: skip
    tuned = make_config(frames=300, encoders=str(tmp_path / "enc"), **SMALL)
    train(tuned, tmp_path / "tuned", progress=False)
    again = torch.load(tmp_path / "tuned" / "latest.pt", weights_only=True)["model"]
    assert not torch.equal(
        again["encoders.rgb.fc.1.weight"], pretrained.image.state_dict()["fc.1.weight"]
    )


def test_a_log_resumed_by_a_newer_hpsp_keeps_the_columns_it_started_with(tmp_path):

    path = tmp_path / "updates.csv"
    path.write_text("update,frames\n1,40\n")  # written before a column was added
    log = CsvLog(path, ("update", "frames", "kickstart"))
    log.write({"update": 2, "frames": 80, "kickstart": 0.5})
    log.close()
    assert path.read_text().splitlines() == ["update,frames", "1,40", "2,80"]
    old = tmp_path / "episodes.csv"  # task_time_s held the episode's own time then
    old.write_text("frames,task_time_s\n40,3.5\n")
    log = CsvLog(old, ("frames", "task_time_s", "episode_time_s"),
                 former={"task_time_s": "episode_time_s"})  # fmt: skip
    log.write({"frames": 80, "task_time_s": 10.0, "episode_time_s": 4.5})
    log.close()
    assert old.read_text().splitlines() == ["frames,task_time_s", "40,3.5", "80,4.5"]
    fresh = CsvLog(tmp_path / "new.csv", ("update", "kickstart"))
    fresh.write({"update": 1, "kickstart": 0.5})
    fresh.close()
    assert (tmp_path / "new.csv").read_text().splitlines() == ["update,kickstart", "1,0.5"]


@pytest.mark.slow
def test_a_run_trains_against_the_policies_it_names_and_keeps_them_in_its_config(tmp_path):
    cfg = make_config(scenario="basic", slots={"target": "random"}, **SMALL)
    env = make_env(cfg)
    assert dict(env.scenario.slot_specs())["target"].policy == "random"
    env.close()
    with pytest.raises(ValueError, match="parameter 'slots' must be a policy of"):
        make_config(scenario="basic", slots={"target": "nonsense"})
    train(make_config(**(cfg.as_dict() | {"frames": 100, "workers": 1})), tmp_path / "run",
          progress=False)  # fmt: skip
    saved = json.loads((tmp_path / "run" / "config.json").read_text())
    assert saved["slots"] == {"target": "random"}


def test_a_runs_reward_weights_override_the_scenarios_and_leave_the_rest():
    plain = make_env(make_config(scenario="basic", **SMALL))
    shaped = make_env(make_config(scenario="basic", rewards={"timeout": -2.0, "kill": 3.0},
                                  **SMALL))  # fmt: skip
    expected = dataclasses.replace(plain.scenario.rewards, timeout=-2.0, kill=3.0)
    assert shaped.scenario.rewards == expected and plain.scenario.rewards.timeout == 0.0
    plain.close()
    shaped.close()


@pytest.mark.slow
def test_a_mixed_run_plays_each_scenario_on_every_worker_and_logs_which(tmp_path):
    cfg = make_config(frames=3600, scenario="basic", mix=("shooting-range",), **SMALL)
    with run_envs(cfg) as envs:
        worker = make_worker(cfg, network_config(NetworkSpec.of(cfg), envs[0]), seed=1)
    assert [e.unwrapped.scenario.name for e in worker.envs] == ["basic", "shooting-range"]
    worker.close()
    train(cfg, tmp_path, progress=False)
    # Workers go at their own pace, so a loaded machine may leave one without a finished
    # shooting-range episode (700 frames of its own): the run's log holds both.
    episodes = rows(tmp_path / "episodes.csv")
    assert {e["scenario"] for e in episodes} == {"basic", "shooting-range"}
    # Each scenario's own reward terms have their columns, filled where it was played.
    assert {"reward_hit", "reward_time"} <= set(episodes[0])
    assert json.loads((tmp_path / "config.json").read_text())["mix"] == ["shooting-range"]


def test_a_mix_whose_inputs_differ_is_refused_before_anything_is_written(tmp_path):
    cfg = make_config(scenario="basic", mix=("building-one-defender",), **SMALL)
    refusal = ("parameter 'mix': scenario 'building-one-defender' has another route hint "
               r"\(objective\) than 'basic' \(differing: True against False\)")  # fmt: skip
    with pytest.raises(ValueError, match=refusal):
        train(cfg, tmp_path / "run", progress=False)
    assert list((tmp_path / "run").iterdir()) == []


class StoppedWhileReading(LocalWorkers):
    """Workers whose driver gets SIGTERM in the middle of reading their messages: after it has
    taken an update off the queue and before it has logged it."""

    def receive(self, timeout_s: float) -> list:
        messages = super().receive(timeout_s)
        if any(isinstance(m, UpdateReport) for m in messages) and not self.shared.stop.is_set():
            os.kill(os.getpid(), signal.SIGTERM)
        return messages


@pytest.mark.slow
def test_a_stop_that_lands_while_messages_are_read_loses_none_of_them(tmp_path):
    cfg = make_config(frames=10**7, **SMALL)
    summary = train(cfg, tmp_path, progress=False, pool=StoppedWhileReading)
    assert summary["interrupted"]
    latest = torch.load(tmp_path / "latest.pt", weights_only=True)
    assert latest["frames"] == summary["frames"] and latest["updates"] == summary["updates"]
    # Every update the global model took is in the log (a read message dropped by the stop
    # would leave one out), and so are its frames.
    updates = rows(tmp_path / "updates.csv")
    assert summary["updates"] >= 1 and len(updates) >= summary["updates"]
    assert max(int(u["frames"]) for u in updates) == summary["frames"]


def test_snapshots_are_kept_every_so_many_frames_and_play_as_policies(tmp_path):
    from hpsp.agents.mdsl.policy import load_network

    cfg = make_config(frames=2000, keep_every_frames=500, **SMALL | {"eval_episodes": 0})
    train(cfg, tmp_path, progress=False)
    kept = sorted((tmp_path / "snapshots").iterdir())
    frames = [torch.load(p, weights_only=True)["frames"] for p in kept]
    assert [p.name for p in kept] == [f"frames-{n:011d}.pt" for n in frames]
    # One at each crossing of a multiple of 500, at most one however many an update carries past.
    assert 2 <= len(kept) <= 4 and frames == sorted(frames) and frames[0] >= 500
    assert len({n // 500 for n in frames}) == len(frames)
    net = load_network(kept[-1])
    assert net.cfg.memory_steps == 2
    assert not (tmp_path / "snapshots" / "frames-00000000000.pt").exists()
    untouched = tmp_path / "none"
    train(make_config(frames=600, **SMALL | {"eval_episodes": 0}), untouched, progress=False)
    assert not (untouched / "snapshots").exists()
