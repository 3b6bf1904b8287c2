"""Policies cross between worlds unchanged: trained in hpsp's arena, they play ViZDoom; trained
in ViZDoom, they play hpsp's building (the paper's train-in-Doom, deploy-in-MuJoCo route)."""

import math

import pytest

from hpsp.platform.env.backend import make_backend
from hpsp.platform.env.scenario import load_scenario
from hpsp.training.a3c.config import make_config
from hpsp.training.a3c.trainer import train
from hpsp.training.evaluation import play_episode

pytest.importorskip("vizdoom", reason="ViZDoom is not installed: pip install 'hpsp[vizdoom]'")

TINY = {"workers": 1, "render": True, "memory_steps": 2, "n_steps": 10, "eval_episodes": 1}


def trained(scenario: str, run) -> str:
    """A checkpoint of a few updates' training in ``scenario``, rendering on."""
    summary = train(make_config(scenario=scenario, frames=400, **TINY), run, progress=False)
    assert summary["frames"] >= 400
    return str(run / "latest.pt")


def play(scenario: str, slot: str, checkpoint: str, time_limit_s: float = 3.0):
    s = load_scenario(scenario, time_limit_s=time_limit_s, policies={slot: f"ckpt:{checkpoint}"})
    backend = make_backend(s)
    try:
        episode = play_episode(backend, 0, 0)
    finally:
        backend.close()
    assert episode.steps == math.ceil(time_limit_s / (s.frame_skip / 35) - 1e-9)
    assert episode.slots[slot]["policy"] == f"ckpt:{checkpoint}"
    return episode


@pytest.mark.slow
def test_a_policy_trained_in_the_arena_plays_vizdoom_deathmatch(tmp_path):
    checkpoint = trained("arena-deathmatch", tmp_path / "arena")
    episode = play("vizdoom-deathmatch", "blue_0", checkpoint)
    assert episode.outcome == "timeout" and episode.slots["blue_0"]["survival_s"] > 0


@pytest.mark.slow
def test_a_policy_trained_in_vizdoom_plays_the_building(tmp_path):
    checkpoint = trained("vizdoom-deathmatch", tmp_path / "doom")
    episode = play("building-clearance", "blue_0", checkpoint)
    assert episode.slots["blue_0"]["survival_s"] > 0
