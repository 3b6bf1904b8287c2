"""examples/rllib_ppo.py: RLlib's PPO trains arena-easy's learned slot against its FSM agents."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from hpsp.platform.env.scenario import load_scenario
from hpsp.platform.timebase import step_s

# Without the rllib extra, ray.rllib is there (ray ships it) but fails with an ImportError that
# is not ModuleNotFoundError (ray.tune's dependencies are missing), which pytest 9 skips only
# when told.
pytest.importorskip("ray.rllib", reason="the rllib extra is not installed", exc_type=ImportError)
import torch
from ray.rllib.core.columns import Columns
from ray.rllib.core.rl_module.rl_module import RLModule

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "rllib_ppo.py"
SCENARIO = "arena-easy"
# 8 s episodes of 70 agent steps (frame skip 4), 36-pixel images: three whole episodes in each
# iteration's batch of 210 steps.
OVERRIDES = {"time_limit_s": 8.0, "width": 36, "height": 36}
BATCH = 210


@pytest.fixture(scope="module")
def example():
    spec = importlib.util.spec_from_file_location("rllib_ppo", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    sys.modules["rllib_ppo"] = module  # RLlib pickles the module class by its module's name
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop("rllib_ppo", None)


def weights(module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


@pytest.mark.slow
def test_two_ppo_iterations_train_the_learned_slot_and_the_checkpoint_restores_it(
    example, ray_cluster, tmp_path
):
    config = example.ppo_config(
        scenario=SCENARIO,
        overrides=OVERRIDES,
        seed=0,
        train_batch=BATCH,
        minibatch=70,
        epochs=2,
        lr=3e-4,
        env_runners=0,
    )
    algo = example.build(config)
    try:
        initial = weights(algo.get_module(example.POLICY))
        lines = []
        rows = example.train(algo, 2, tmp_path, log=lines.append)
        trained = weights(algo.get_module(example.POLICY))
    finally:
        algo.stop()

    scenario = load_scenario(SCENARIO, **OVERRIDES)
    episode_steps = round(scenario.time_limit_s / step_s(scenario.frame_skip))
    assert episode_steps * 3 == BATCH
    assert [r["iter"] for r in rows] == [1, 2]
    assert [r["timesteps"] for r in rows] == [BATCH, 2 * BATCH]
    assert [r["episodes"] for r in rows] == [3, 6]  # each ended at the time limit
    # Every iteration has its episode means, each episode the whole time limit long.
    for r in rows:
        assert r["length_mean"] == episode_steps
        assert math.isfinite(r["return_mean"])
        assert math.isfinite(r["policy_loss"]) and math.isfinite(r["vf_loss"])
        # The seven branches' entropy: positive, at most that of uniform choices.
        assert 0 < r["entropy"] <= sum(math.log(n) for n in (3, 3, 3, 3, 4, 2, 3))
    assert "return_mean" in lines[0] and len(lines) == 3

    assert any(not torch.equal(initial[k], trained[k]) for k in trained), "PPO changed nothing"
    path = tmp_path / example.CHECKPOINT / "learner_group" / "learner" / "rl_module"
    restored = RLModule.from_checkpoint(path / example.POLICY)
    assert all(torch.equal(v, trained[k]) for k, v in weights(restored).items())

    # The restored policy reads the env's own observation and acts in its action space.
    env = example.make_env({"scenario": SCENARIO, "overrides": OVERRIDES})
    try:
        assert env.possible_agents == ["blue_0"]  # the FSM opponents stay inside the env
        obs, _ = env.reset(seed=1)
        batch = {k: torch.as_tensor(v[None]) for k, v in obs["blue_0"].items()}
        with torch.no_grad():
            logits = restored.forward_inference({Columns.OBS: batch})[Columns.ACTION_DIST_INPUTS]
        dist = restored.get_inference_action_dist_cls().from_logits(logits)
        action = dist.to_deterministic().sample()[0].numpy().astype(np.int64)
        assert env.action_space["blue_0"].contains(action)
        obs, reward, *_ = env.step({"blue_0": action})
        assert math.isfinite(reward["blue_0"])
    finally:
        env.close()


def test_bad_options_are_refused_by_name_before_anything_is_written(example, tmp_path, capsys):
    out = tmp_path / "run"
    assert example.main(["--train-batch", "200", "--minibatch", "500", "--out", str(out)]) == 2
    assert "--minibatch must be in [1, 200], got 500" in capsys.readouterr().err
    assert example.main(["--scenario", "nowhere", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "--scenario" in err and "arena-easy" in err  # names the shipped scenarios
    assert not out.exists()
    out.mkdir()
    (out / "kept.txt").write_text("an earlier run")
    assert example.main(["--out", str(out)]) == 2
    assert "is not empty" in capsys.readouterr().err
    assert (out / "kept.txt").read_text() == "an earlier run"


def test_help_names_the_options(example, capsys):
    with pytest.raises(SystemExit) as exit_:
        example.main(["--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    for option in ("--scenario", "--iterations", "--seed", "--out", "--train-batch"):
        assert option in text
