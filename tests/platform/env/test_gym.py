"""The Gymnasium, PettingZoo and dm_env faces of the scenarios."""

import hashlib
import subprocess
import sys

import dm_env
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

import hpsp.platform.env as E
from hpsp.platform.env.dm import HpspDmEnv
from hpsp.platform.env.spaces import (
    ACTION_NAMES,
    FEATURE_NAMES,
    NO_ROOM_LEFT,
    OBJECTIVE_NAMES,
    CategoricalActions,
)


@pytest.mark.parametrize("env_id", sorted(E.ENV_IDS))
def test_check_env_passes_for_every_registered_id(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


@pytest.mark.slow
def test_make_with_module_prefix_works_in_a_fresh_process():
    code = (
        "import gymnasium, sys\n"
        "env = gymnasium.make('hpsp.platform.env:hpsp/ShootingRange-v0', audio=False)\n"
        "obs, _ = env.reset(seed=0)\n"
        "assert 'hpsp.platform.env' in sys.modules and obs['rgb'].shape == (84, 84, 3)\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_make_with_module_prefix_takes_overrides(tmp_path):
    env = gym.make("hpsp.platform.env:hpsp/ShootingRange-v0", width=64, height=48, audio=False)
    obs, _ = env.reset(seed=1)
    assert obs["rgb"].shape == (48, 64, 3)
    assert not obs["audio"].any()
    env.close()


def test_parallel_api_test_passes():
    env = E.parallel_env("arena-deathmatch", policies={"red": "learned"}, time_limit_s=10.0)
    assert env.possible_agents == ["blue_0", "red_0", "red_1", "red_2", "red_3"]
    parallel_api_test(env, num_cycles=100)


def test_every_registered_id_has_one_observation_and_action_space():
    """One observation API: every world and backend gives the same keys and spaces, the
    objective included ("no room left" where there are no rooms to clear)."""
    envs = {env_id: gym.make(env_id) for env_id in sorted(E.ENV_IDS)}
    arena, building = envs["hpsp/ArenaDeathmatch-v0"], envs["hpsp/BuildingClearance-v0"]
    for env_id, env in envs.items():
        assert env.observation_space == arena.observation_space, env_id
        assert env.action_space == arena.action_space, env_id
    assert list(arena.observation_space.spaces) == sorted(arena.observation_space.spaces)
    assert "objective" in arena.observation_space.spaces
    assert np.array_equal(arena.reset(seed=0)[0]["objective"], NO_ROOM_LEFT)
    hint = building.reset(seed=0)[0]["objective"]
    assert hint[OBJECTIVE_NAMES.index("no_room_left")] == 0.0 and hint[2] > 0  # a route
    assert arena.unwrapped.feature_names == building.unwrapped.feature_names == FEATURE_NAMES
    assert arena.unwrapped.action_names == ACTION_NAMES
    for name in (
        "kills",
        "hits",
        "health",
        "armor",
        "ammo",
        "pos_x",
        "pos_y",
        "pos_z",
        "yaw",
        "pitch",
        "roll",
        "vel_x",
        "vel_y",
        "vel_z",
    ):
        assert name in FEATURE_NAMES  # the paper's Table 4 plus ammunition
    for env in envs.values():
        env.close()


def digest(obs) -> str:
    h = hashlib.sha256()
    for key in sorted(obs):
        h.update(key.encode())
        h.update(np.ascontiguousarray(obs[key]).tobytes())
    return h.hexdigest()


def rollout(env_id, steps, seed):
    env = gym.make(env_id)
    actions = np.random.default_rng(seed).integers(0, env.action_space.nvec, (steps, 7))
    obs, _ = env.reset(seed=seed)
    trace = [digest(obs)]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        events = [(e.tick, e.kind, e.source, e.target, e.pos) for e in info["events"]]
        terms = sorted((k, v) for k, v in info.items() if k.startswith("reward_"))
        trace.append((digest(obs), r, term, trunc, events, terms))
        if term or trunc:
            obs, _ = env.reset()
            trace.append(digest(obs))
    env.close()
    return trace


@pytest.mark.slow
@pytest.mark.parametrize("env_id", ["hpsp/ArenaDeathmatch-v0", "hpsp/BuildingClearance-v0"])
def test_same_seed_and_actions_give_identical_episodes(env_id):
    a = rollout(env_id, 500, seed=7)
    b = rollout(env_id, 500, seed=7)
    assert a == b
    c = rollout(env_id, 30, seed=8)
    assert a[:31] != c, "another seed gives another episode"


def test_categorical_wrapper_maps_onto_the_multidiscrete_actions():
    env = CategoricalActions(gym.make("hpsp/ShootingRange-v0"))
    assert isinstance(env.action_space, gym.spaces.Discrete)
    env.reset(seed=0)
    env.step(1)  # forward
    np.testing.assert_array_equal(env.action(10), [1, 0, 0, 0, 0, 0, 1])
    with pytest.raises(ValueError, match="action must be an integer in"):
        env.action(len(env.combos))
    env.close()


def test_rgb_array_render_is_a_third_person_view():
    env = gym.make("hpsp/ShootingRange-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.std() > 5
    env.close()


def test_dm_env_adapter():
    env = HpspDmEnv("shooting-range", seed=3, time_limit_s=1.0)
    step = env.reset()
    assert step.first() and set(step.observation) == {"audio", "features", "objective", "rgb"}
    assert env.action_spec().shape == (7,)
    spec = env.observation_spec()
    assert spec["rgb"].shape == (84, 84, 3)
    n = 0
    while not step.last():
        step = env.step(np.zeros(7, np.int64))
        n += 1
    assert n == 9 and step.discount == 1.0  # truncated by the time limit, not terminated
    assert isinstance(step, dm_env.TimeStep)
    env.close()
