"""Policies cross between worlds unchanged: trained in hpsp's arena, they play ViZDoom; trained
in ViZDoom, they play hpsp's building (the paper's train-in-Doom, deploy-in-MuJoCo route)."""

import math

import numpy as np
import pytest
import torch

from hpsp.agents.mdsl.policy import action_table, env_actions, load_network
from hpsp.platform.env.backend import make_backend
from hpsp.platform.env.features import FEATURE_NAMES
from hpsp.platform.env.scenario import load_scenario
from hpsp.training.a3c.config import make_config
from hpsp.training.a3c.trainer import train
from hpsp.training.evaluation import play_episode

pytest.importorskip("vizdoom", reason="ViZDoom is not installed: pip install 'hpsp[vizdoom]'")

TINY = {
    "algo": "a3c",
    "workers": 1,
    "render": True,
    "memory_steps": 2,
    "n_steps": 10,
    "eval_episodes": 1,
}


def trained(scenario: str, run) -> str:
    """A checkpoint of a few updates' training in ``scenario``, rendering on."""
    summary = train(make_config(scenario=scenario, frames=400, **TINY), run, progress=False)
    assert summary["frames"] >= 400
    return str(run / "latest.pt")


def play(scenario: str, slot: str, checkpoint: str, time_limit_s: float = 3.0):
    """One episode of the checkpoint, greedy, in ``slot`` of ``scenario``; every step's
    observation, memory and action as its policy saw and played them."""
    s = load_scenario(scenario, time_limit_s=time_limit_s, policies={slot: f"ckpt:{checkpoint}"})
    backend = make_backend(s)
    steps = []
    try:
        policy = backend.policies[slot]
        act_batch = policy.batch.act_batch

        def recorded(requests):
            (_, obs), memory = requests[0], policy.memory
            actions = act_batch(requests)
            steps.append(({k: np.array(v) for k, v in obs.items()}, memory, actions[0].copy()))
            return actions

        policy.batch.act_batch = recorded
        episode = play_episode(backend, 0, 0)
    finally:
        backend.close()
    assert episode.steps == math.ceil(time_limit_s / (s.frame_skip / 35) - 1e-9)
    assert episode.slots[slot]["policy"] == f"ckpt:{checkpoint}"
    return episode, steps


def assert_played_by_its_network(checkpoint: str, steps: list) -> None:
    """Every action is the transferred network's greedy answer to what the other world showed
    it, and that world moved: a policy cut off from the observations, one fed another world's
    keys, or actions played through a wrong mapping fail this."""
    net = load_network(checkpoint).eval()
    table = action_table(net.cfg)
    assert len(steps) > 10
    with torch.no_grad():
        for obs, memory, action in steps:
            batch = {k: torch.as_tensor(obs[k])[None] for k in net.cfg.keys}
            out = net(batch, memory)
            picks = torch.stack([x.argmax(dim=1) for x in out.logits], dim=1).numpy()
            assert np.array_equal(env_actions(table, picks)[0], action)
    frames = np.stack([obs["rgb"] for obs, _, _ in steps])
    assert frames.std() > 0 and (frames[1:] != frames[:-1]).any(), "a view that changes"
    time_left = [obs["features"][FEATURE_NAMES.index("time_left_s")] for obs, _, _ in steps]
    assert time_left[-1] < time_left[0], "the other world's clock, in hpsp's features"


@pytest.mark.slow
def test_a_policy_trained_in_the_arena_plays_vizdoom_deathmatch(tmp_path):
    checkpoint = trained("arena-deathmatch", tmp_path / "arena")
    episode, steps = play("vizdoom-deathmatch", "blue_0", checkpoint)
    assert episode.outcome == "timeout"
    assert_played_by_its_network(checkpoint, steps)


@pytest.mark.slow
def test_a_policy_trained_in_vizdoom_plays_the_building(tmp_path):
    checkpoint = trained("vizdoom-deathmatch", tmp_path / "doom")
    episode, steps = play("building-clearance", "blue_0", checkpoint)
    assert episode.slots["blue_0"]["survival_s"] > 0
    assert_played_by_its_network(checkpoint, steps)
