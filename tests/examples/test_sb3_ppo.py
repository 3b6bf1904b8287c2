"""examples/sb3_ppo.py: Stable-Baselines3's PPO trains on hpsp/Basic-v0 and its model acts."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

pytest.importorskip("stable_baselines3", reason="the sb3 extra is not installed")
import torch
from stable_baselines3 import PPO

# 36-pixel images (NatureCNN's smallest), 1 s episodes of 9 steps, two rollouts of 32 steps.
TINY = [
    *("--size", "36", "--time-limit", "1"),
    *("--n-steps", "32", "--batch-size", "32", "--epochs", "1", "--timesteps", "64"),
    *("--eval-episodes", "2"),
]


@pytest.fixture
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_ppo_trains_saves_and_the_saved_model_acts_in_the_action_space(
    load_example, tmp_path, capsys, one_thread
):
    example = load_example("sb3_ppo")
    path = tmp_path / "basic.zip"
    assert example.main([*TINY, "--device", "cpu", "--save", str(path)]) == 0
    out = capsys.readouterr().out
    assert "trained 64 steps on hpsp/Basic-v0 (observation keys ['features', 'rgb'])" in out
    mean = re.search(r"evaluation over 2 episodes: mean reward (\S+) ", out)
    assert mean and math.isfinite(float(mean.group(1)))

    model = PPO.load(path, device="cpu")
    assert model.num_timesteps == 64
    assert sorted(model.observation_space.spaces) == ["features", "rgb"]
    # Two PPO updates moved the weights away from where the same seed starts them.
    tiny = {"n_steps": 32, "batch_size": 32, "device": "cpu", "verbose": 0}
    start = example.train(timesteps=0, keys=("features", "rgb"), width=36, height=36, **tiny)
    before, after = start.policy.state_dict(), model.policy.state_dict()
    assert before.keys() == after.keys()
    assert any(not torch.equal(before[k], after[k]) for k in after), "PPO changed nothing"

    env = example.make_env(width=36, height=36, time_limit_s=1.0)
    try:
        obs, _ = env.reset(seed=3)
        assert sorted(obs) == ["features", "rgb"] and obs["rgb"].shape == (36, 36, 3)
        action, _ = model.predict(obs, deterministic=True)
        assert env.action_space.contains(np.asarray(action, dtype=np.int64))
        _, reward, *_ = env.step(action)
        assert math.isfinite(reward)
    finally:
        env.close()


def test_unknown_keys_are_refused(load_example):
    with pytest.raises(ValueError, match="--keys must name some of"):
        load_example("sb3_ppo").make_env(keys=("rgb", "sound"))


def test_help(load_example, capsys):
    with pytest.raises(SystemExit) as exit_:
        load_example("sb3_ppo").main(["--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert "--timesteps" in text and "--keys" in text
