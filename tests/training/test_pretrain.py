"""Pretraining the encoders (paper Algorithm 1): a walk that covers ground, a collection of each
layout's walk with its end held out, a held-out loss that falls, and ``hpsp pretrain`` as a user
runs it."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from hpsp.agents.mdsl.autoencoder import Autoencoder, load_encoders
from hpsp.agents.mdsl.network import MemoryDecisionNetwork
from hpsp.platform.env.features import FEATURE_INDEX
from hpsp.platform.env.gym_env import HpspEnv
from hpsp.training.a3c.setup import NetworkSpec, network_config
from hpsp.training.cli import main
from hpsp.training.pretrain import PretrainConfig, RandomWalk, collect, pretrain

OUTPUTS = {"config.json", "encoders.pt", "loss.csv", "loss.png", "loss.svg",
           "reconstructions.png"}  # fmt: skip


def walk_cells_and_pitch(env, seed: int, walk: bool, steps: int = 300) -> tuple[int, float]:
    """2 m cells of the floor visited and the mean |pitch| of the view over ``steps`` steps."""
    rng = np.random.default_rng(seed)
    walker = RandomWalk(rng)
    obs, _ = env.reset(seed=seed)
    cells, pitch = set(), []
    for _ in range(steps):
        action = walker.act(obs) if walk else rng.integers(0, env.action_space.nvec)
        obs, _, terminated, truncated, _ = env.step(action)
        f = obs["features"]
        cells.add((int(f[FEATURE_INDEX["pos_x"]] // 2), int(f[FEATURE_INDEX["pos_y"]] // 2)))
        pitch.append(abs(f[FEATURE_INDEX["pitch"]]))
        assert not (terminated or truncated)
    return len(cells), float(np.mean(pitch))


def test_the_random_walk_covers_more_ground_than_random_buttons_and_keeps_the_view_level():
    env = HpspEnv("arena-deathmatch", layout_seed=3, render=False, audio=False,
                  policies={"red": "idle"})  # fmt: skip
    walked = [walk_cells_and_pitch(env, seed, walk=True) for seed in (1, 2)]
    pressed = [walk_cells_and_pitch(env, seed, walk=False) for seed in (1, 2)]
    env.close()
    assert sum(c for c, _ in walked) >= 1.4 * sum(c for c, _ in pressed), (walked, pressed)
    assert max(p for _, p in walked) < 0.35 < min(p for _, p in pressed), (walked, pressed)


def test_a_collection_keeps_every_step_of_each_layout_and_holds_out_the_end_of_each():
    cfg = PretrainConfig(scenario="basic", frames=402, seeds=2)  # 101 observations at skip 4
    env = HpspEnv("basic")
    ae = Autoencoder(network_config(NetworkSpec(), env))
    data = collect(cfg, ae, env)
    assert len(data) == 101 and data.rgb.shape == (101, 84, 84, 3)
    assert data.audio.shape == (101, 2, 72) and np.abs(data.audio).max() > 0.05, "shots heard"
    assert data.layout.tolist() == [0] * 51 + [1] * 50
    held = [np.flatnonzero(data.heldout & (data.layout == k)).tolist() for k in (0, 1)]
    assert held == [list(range(45, 51)), list(range(96, 101))], "the last tenth of each walk"
    first, second = (data.rgb[data.layout == k].mean(axis=0) for k in (0, 1))
    assert np.abs(first - second).mean() > 5, "two layouts look different"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("pretrain")
    cfg = PretrainConfig(scenario="basic", frames=800, seeds=2, epochs=4, batch_size=32)
    return out, pretrain(cfg, out, progress=False)


@pytest.mark.slow
def test_pretraining_lowers_the_loss_on_held_out_frames(run):
    _, summary = run
    assert summary["observations"] == 200 and summary["heldout"] == 20
    for key in ("image_mse", "audio_mse"):
        assert summary["final"][key] < 0.7 * summary["initial"][key], (key, summary)


@pytest.mark.slow
def test_a_run_folder_holds_its_files_and_its_encoders_fit_the_network_hpsp_train_builds(run):
    out, summary = run
    assert {p.name for p in out.iterdir()} == OUTPUTS
    assert not list(out.glob(".*")), "no temporary file left behind"
    config = json.loads((out / "config.json").read_text())
    assert config["layout_seeds"] == [0, 1] and config["pretrain"]["frames"] == 800
    rows = list(csv.DictReader((out / "loss.csv").open()))
    held = [r for r in rows if r["split"] == "heldout"]
    assert len(held) == 5 and len(rows) == 5 + summary["steps"]
    payload = torch.load(out / "encoders.pt", weights_only=True)
    assert payload["epoch"] == 4
    assert payload["heldout_image_mse"] == pytest.approx(float(held[-1]["image_mse"]))
    for name in ("loss.png", "reconstructions.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    env = HpspEnv("basic")
    net = MemoryDecisionNetwork(network_config(NetworkSpec(), env))
    env.close()
    load_encoders(net, out / "encoders.pt")
    assert torch.equal(net.image.state_dict()["fc.1.weight"], payload["image"]["fc.1.weight"])


@pytest.mark.slow
def test_hpsp_pretrain_writes_its_folder(tmp_path):
    out = tmp_path / "enc"
    done = subprocess.run(
        [sys.executable, "-m", "hpsp.training.cli", "pretrain", "basic",
         "--frames", "80", "--seeds", "1", "--epochs", "1", "--batch-size", "16",
         "--no-progress", "--out", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "held-out image MSE" in done.stdout and "encoders:" in done.stdout
    assert {p.name for p in out.iterdir()} == OUTPUTS


TWO_LEARNERS = """
name = "two"
world = "arena"
[[slots]]
name = "me"
team = "blue"
policy = "learned"
count = 2
"""


def test_bad_options_and_an_occupied_folder_are_refused_before_anything_runs(tmp_path, capsys):
    two = tmp_path / "two.toml"
    two.write_text(TWO_LEARNERS)
    out = tmp_path / "r"
    for args, message in [
        (("--frames", "0"), "--frames: PretrainConfig: parameter 'frames' must be in [1, "),
        (("--frames", "40"), "--frames: parameter 'frames' must be at least 160 for 4 layouts"),
        (("--seeds", "0"), "--seeds: PretrainConfig: parameter 'seeds' must be in [1, 1000]"),
        (("--epochs", "0"), "--epochs: PretrainConfig: parameter 'epochs' must be in"),
        (("--batch-size", "0"), "--batch-size: PretrainConfig: parameter 'batch_size' must"),
        (("--lr", "-1"), "--lr: PretrainConfig: parameter 'lr' must be in (0.0, 1.0]"),
        (("--seed", "-1"), "--seed: PretrainConfig: parameter 'seed' must be in"),
        (("nowhere",), "scenario: unknown scenario 'nowhere'"),
        ((str(two),), "scenario: scenario 'two' has 2 learned slots"),
    ]:
        assert main(["pretrain", *args, "--out", str(out)]) == 2, args
        said = capsys.readouterr()
        assert message in said.err and said.out == "", (args, said)
    assert not out.exists(), "nothing written"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["pretrain", "--out", str(out)]) == 2
    assert f"--out: '{out}' is not empty" in capsys.readouterr().err
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
