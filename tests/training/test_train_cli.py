"""``hpsp train`` as a user runs it: a short run, its checkpoint as a policy, clear refusals."""

import contextlib
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch


def hpsp(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "hpsp.training.cli", *args], capture_output=True, text=True, cwd=cwd
    )


def rows(path):
    if not path.exists():
        return []
    with open(path) as f:
        return list(csv.DictReader(f))


def printed_config(result) -> dict:
    """The config a ``hpsp train`` prints before it starts."""
    return json.loads(result.stdout[: result.stdout.index("\n}\n") + 2])


@pytest.mark.slow
def test_a_short_run_trains_and_its_checkpoint_drives_a_slot(tmp_path):
    run = tmp_path / "run"
    out = hpsp("train", "basic", "--workers", "2", "--frames", "300",
               "--no-render", "--no-progress", "--out", str(run))  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "sample evaluation" in out.stdout and (run / "latest.pt").is_file()
    assert torch.load(run / "latest.pt", weights_only=True)["frames"] >= 300
    again = hpsp("train", "basic", "--frames", "300", "--out", str(run))
    assert again.returncode == 2 and "already holds a run" in again.stderr
    played = hpsp("run", "basic", "--episodes", "1", "--slot", f"blue_0=ckpt:{run}/latest.pt",
                  "--out", str(tmp_path / "eval"), "--no-progress", "--quiet")  # fmt: skip
    assert played.returncode == 0, played.stderr
    assert (tmp_path / "eval" / "episodes.csv").is_file()
    mismatched = hpsp("train", "basic", "--memory-steps", "3", "--no-render",
                      "--init", str(run / "latest.pt"), "--out", str(tmp_path / "b"))  # fmt: skip
    assert mismatched.returncode == 2 and "--init: init checkpoint" in mismatched.stderr
    assert "memory_steps 5 (this run 3)" in mismatched.stderr


@pytest.mark.slow
def test_bad_options_are_refused_before_anything_starts(tmp_path):
    for args, message in [
        (("--workers", "0"), "--workers: A3CConfig: parameter 'workers' must be in [1, 64]"),
        (("--lr", "-1"), "--lr: A3CConfig: parameter 'lr' must be in"),
        (("nowhere",), "scenario: unknown scenario 'nowhere'"),
        (("--resume",), "--resume: run"),
        (("--envs-per-worker", "0"), "--envs-per-worker: A3CConfig: parameter 'envs_per_worker'"),
        (("--init", str(tmp_path / "none.pt")), "--init: checkpoint"),
        (("--encoders", str(tmp_path)), "--encoders: "),
        (("--freeze-encoders",), "--freeze-encoders: give the pretrained encoders"),
        (("--image-encoder", "huge"), "--image-encoder: invalid choice: 'huge'"),
        (
            ("--image-encoder", "small", "--encoders", str(tmp_path)),
            "--image-encoder: pretrained encoders (encoders DIR) are the paper's",
        ),
        (("--slot", "target"), "--slot must be SLOT=POLICY"),
        (("--slot", "nobody=fsm"), "--slot: "),
        (("--slot", "target=nonsense"), "--slot: A3CConfig: parameter 'slots' must be a"),
        (("--slot", "blue_0=fsm"), "'basic' has 0 learned slots"),
        (("--reward", "timeout"), "--reward must be TERM=WEIGHT"),
        (("--reward", "timeout=lots"), "--reward must be TERM=WEIGHT"),
        (("--reward", "bravery=1"), "--reward: A3CConfig: parameter 'rewards' takes"),
        (("--reward", "kill=nan"), "--reward: A3CConfig: parameter 'rewards' takes"),
        (("--kickstart-floor", "2"), "--kickstart-floor: A3CConfig: parameter 'kickstart_floor'"),
        (("--mix", "nowhere"), "--mix: unknown scenario 'nowhere'"),
        (("--mix", "basic"), "--mix: A3CConfig: parameter 'mix' must name scenarios other than"),
        (
            ("--mix", "arena-easy", "--envs-per-worker", "1"),
            "--mix: A3CConfig: parameter 'mix' gives 2 scenarios for envs_per_worker 1",
        ),
        (
            ("--mix", "building-one-defender"),
            "--mix: A3CConfig: parameter 'mix': scenario "
            "'building-one-defender' has another route hint (objective) than 'basic'",
        ),
    ]:
        out = hpsp("train", *args, "--out", str(tmp_path / "r"))
        assert out.returncode == 2 and message in out.stderr, (args, out.stderr)
        assert "Traceback" not in out.stderr
    assert not (tmp_path / "r" / "latest.pt").exists()


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.slow
def test_ctrl_c_or_sigterm_writes_a_checkpoint_and_exits_cleanly(tmp_path, stop):
    run = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "hpsp.training.cli", "train", "basic", "--workers",
         "2", "--frames", "100000000", "--no-render", "--no-progress", "--out", str(run)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        # As from a terminal: pytest started in the background (nohup, &) hands its children
        # SIGINT ignored, and Python then never turns it into KeyboardInterrupt.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    try:
        deadline = time.time() + 240
        while time.time() < deadline and len(rows(run / "updates.csv")) < 5:
            time.sleep(0.5)
        if stop == signal.SIGINT:  # as a terminal's Ctrl-C: every process of the group
            os.killpg(proc.pid, signal.SIGINT)
        else:  # as a scheduler's stop: the main process only
            proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=180)
    finally:  # nothing left running when the test fails
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "interrupted" in stdout
    saved = torch.load(run / "latest.pt", weights_only=True)
    assert saved["frames"] >= 5 * 20 * 4 and saved["updates"] >= 5
    again = hpsp("train", "--resume", "--frames", str(saved["frames"] + 200), "--no-progress",
                 "--eval-episodes", "0", "--out", str(run))  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert torch.load(run / "latest.pt", weights_only=True)["frames"] >= saved["frames"] + 200
    # It says what it runs: the run's own config (no render, 2 workers), not the defaults.
    as_json = json.loads(json.dumps(saved["config"]))  # its lists are tuples in the checkpoint
    assert printed_config(again) == as_json | {"frames": saved["frames"] + 200}
    # Resumed without --frames, it trains to its own frames, not to the option's default (1M).
    done = hpsp("train", "--resume", "--no-progress", "--eval-episodes", "0", "--out", str(run))
    assert done.returncode == 0, done.stderr
    assert printed_config(done)["frames"] == saved["frames"] + 200


@pytest.mark.slow
def test_workers_stop_when_the_main_process_is_killed(tmp_path):
    run = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "hpsp.training.cli", "train", "basic", "--workers",
         "2", "--frames", "100000000", "--no-render", "--no-progress", "--out", str(run)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    deadline = time.time() + 240
    while time.time() < deadline and len(rows(run / "updates.csv")) < 3:
        time.sleep(0.5)
    children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
    workers = [int(c) for c in children if "spawn_main" in Path(f"/proc/{c}/cmdline").read_text()]
    assert len(workers) == 2
    proc.kill()
    proc.wait()
    deadline = time.time() + 60
    while time.time() < deadline and any(Path(f"/proc/{w}").exists() for w in workers):
        time.sleep(0.5)
    assert not any(Path(f"/proc/{w}").exists() for w in workers), "orphaned workers train on"


def test_a_preset_gives_its_values_and_an_option_overrides_one():
    import argparse

    from hpsp.training.a3c.config import rollout_steps
    from hpsp.training.commands.train import config_from_args, register

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())
    cfg = config_from_args(parser.parse_args(["train", "--preset", "paper", "--lr", "2e-5"]))
    assert (cfg.optimizer, cfg.lr, cfg.n_steps, cfg.envs_per_worker) == ("rmsprop", 2e-5, 20, 1)
    default = config_from_args(parser.parse_args(["train"]))
    assert (default.optimizer, default.algo, rollout_steps(default)) == ("adam", "ppo", 32)
    assert default.epochs == 2
    a3c = config_from_args(parser.parse_args(["train", "--algo", "a3c"]))
    assert (a3c.algo, rollout_steps(a3c)) == ("a3c", 5)
    assert default.rewards == {} and default.kickstart_floor == 0.0
    shaped = config_from_args(parser.parse_args(["train", "--reward", "timeout=-2",
                                                 "--reward", "kill=3"]))  # fmt: skip
    assert shaped.rewards == {"timeout": -2.0, "kill": 3.0}
