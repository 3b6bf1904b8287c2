"""ViZDoom behind hpsp's contract: spaces, the action table, features, audio, rewards, metrics."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import hpsp.platform.env  # noqa: F401  (registers the ids)
from hpsp.platform.env.features import FEATURE_INDEX as K
from hpsp.platform.env.gym_env import HpspEnv
from hpsp.platform.env.scenario import load_scenario
from hpsp.platform.env.spaces import action_from_names
from hpsp.platform.vizdoom import mapping

IDS = ("hpsp/VizdoomDeathmatch-v0", "hpsp/VizdoomBasic-v0")


vizdoom = pytest.importorskip(
    "vizdoom", reason="ViZDoom is not installed: pip install 'hpsp[vizdoom]'"
)


def audible() -> bool:
    import ctypes.util

    return ctypes.util.find_library("openal") is not None


@pytest.fixture(scope="module")
def deathmatch():
    env = HpspEnv("vizdoom-deathmatch")
    yield env
    env.close()


@pytest.fixture(scope="module")
def basic():
    """ViZDoom's basic room with every action (its scenario's [actions] lifted)."""
    env = HpspEnv("vizdoom-basic", actions={})
    yield env
    env.close()


def test_an_action_basic_lacks_is_played_as_none():
    env = HpspEnv("vizdoom-basic")  # basic.cfg's buttons: strafe left and right, attack
    f = env.reset(seed=1)[0]["features"]
    for _ in range(3):  # ZDoom ignores turning in a map's first tics
        f = env.step(action_from_names())[0]["features"]
    turned = env.step(action_from_names(turn="left", move="forward"))[0]["features"]
    assert turned[K["yaw"]] == pytest.approx(f[K["yaw"]]) and turned[K["pos_x"]] == f[K["pos_x"]]
    moved = env.step(action_from_names(strafe="left"))[0]["features"]
    assert abs(moved[K["pos_y"]] - f[K["pos_y"]]) > 0.1, "a strafe acts"
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_spaces_and_names_equal_the_arenas(env_id):
    env, arena = gym.make(env_id), gym.make("hpsp/ArenaDeathmatch-v0")
    assert env.observation_space == arena.observation_space
    assert env.action_space == arena.action_space
    assert env.unwrapped.feature_names == arena.unwrapped.feature_names
    assert env.unwrapped.action_names == arena.unwrapped.action_names
    env.close()
    arena.close()


def test_a_random_policy_runs_1000_steps_inside_the_spaces(deathmatch):
    env = deathmatch
    obs, _ = env.reset(seed=5)
    rng = np.random.default_rng(0)
    deaths = 0
    for _ in range(1000):
        obs, reward, term, trunc, info = env.step(rng.integers(0, env.action_space.nvec))
        assert env.observation_space.contains(obs) and math.isfinite(reward)
        deaths += info["died"]
        if term or trunc:
            obs, _ = env.reset()
    assert obs["features"][K["time_left_s"]] < 120.0
    assert obs["rgb"].std() > 0  # a picture, not a blank screen


def test_moving_forward_moves_along_the_heading_and_turning_turns_as_hpsp(basic):
    env = basic  # one seed, one episode: nothing in the way
    f = env.reset(seed=1)[0]["features"]
    for _ in range(3):  # ZDoom ignores turning in a map's first tics
        f = env.step(action_from_names())[0]["features"]
    turned = env.step(action_from_names(turn="left"))[0]["features"]
    step_deg = math.degrees(turned[K["yaw"]] - f[K["yaw"]])
    assert step_deg == pytest.approx(4 * mapping.TURN_DEG_PER_TIC, abs=0.1)  # left is +yaw
    start = turned
    for _ in range(5):
        moved = env.step(action_from_names(move="forward"))[0]["features"]
    dx, dy = moved[K["pos_x"]] - start[K["pos_x"]], moved[K["pos_y"]] - start[K["pos_y"]]
    distance = math.hypot(dx, dy)
    assert 0.5 < distance < 8.0 * 5 * 4 / 35  # metres: moved, at no more than 8 m/s
    heading = math.atan2(dy, dx)
    assert abs(math.remainder(heading - start[K["yaw"]], 2 * math.pi)) < 0.02
    assert math.hypot(moved[K["vel_x"]], moved[K["vel_y"]]) > 1.0  # m/s, still moving
    looked = env.step(action_from_names(look="up"))[0]["features"]
    assert math.degrees(looked[K["pitch"]]) == pytest.approx(4 * mapping.LOOK_DEG_PER_TIC, abs=0.1)


def test_one_shot_takes_one_round_and_is_heard(basic):
    env = basic  # a quiet room
    env.reset(seed=2)
    for _ in range(5):  # the pistol is raised at spawn before it can fire
        obs = env.step(action_from_names())[0]
    ammo = obs["features"][K["ammo"]]
    quiet = np.abs(obs["audio"]).max()
    steps = [env.step(action_from_names(weapon="attack"))]
    for _ in range(10):  # the pistol's refire is past: no second round
        steps.append(env.step(action_from_names()))
    obs = steps[-1][0]
    assert obs["features"][K["ammo"]] == ammo - 1
    assert obs["features"][K["magazine"]] == ammo - 1
    weight = env.scenario.rewards.shots
    assert sum(info["reward_shots"] for *_, info in steps) == pytest.approx(weight * 1)
    loud = max(np.abs(o["audio"]).max() for o, *_ in steps[:3])
    # With the vizdoom extra installed, silence is a failure: `make` installs OpenAL
    # (scripts/system-deps.sh), and without it ViZDoom's audio is silent.
    assert audible(), "OpenAL (libopenal.so.1) is missing: apt-get install libopenal1"
    assert quiet < 1e-3  # nothing has fired yet: silence but for a bit of noise
    assert loud > 0.05


def test_a_kill_counts_up_kills_rewards_it_and_ends_basic_in_success(basic):
    env = basic
    obs = env.reset(seed=1)[0]
    assert obs["features"][K["kills"]] == 0
    for n in range(200):  # sweep the far wall, firing
        side = "left" if (n // 12) % 2 == 0 else "right"
        obs, _, term, trunc, info = env.step(action_from_names(strafe=side, weapon="attack"))
        if term or trunc:
            break
    assert term and not trunc
    assert obs["features"][K["kills"]] == 1
    assert info["reward_kill"] == env.scenario.rewards.kill
    assert info["reward_success"] == env.scenario.rewards.success
    m = info["metrics"]
    assert (m["outcome"], m["kills"], m["deaths"], m["survived"]) == ("success", 1, 0, True)
    assert m["shots"] == 50 - obs["features"][K["ammo"]] and m["hits"] >= 1
    assert env.match.metrics("target")["deaths"] == 1


def test_the_same_seed_plays_the_same_episode(basic):
    def play(seed):
        env = basic
        env.reset(seed=seed)
        rng, out = np.random.default_rng(3), []
        for _ in range(20):
            obs, r, term, trunc, _ = env.step(rng.integers(0, env.action_space.nvec))
            out.append((r, obs["features"].tobytes()))
            if term or trunc:
                break
        return out

    assert play(7) == play(7)


def test_a_perception_policy_for_the_player_is_refused_by_name():
    from hpsp.platform.env.backend import make_backend

    s = load_scenario("vizdoom-basic", policies={"blue_0": "scripted"})
    with pytest.raises(ValueError, match="reads hpsp's Perception"):
        make_backend(s)
    s = load_scenario("vizdoom-basic", policies={"target": "random"})
    with pytest.raises(ValueError, match="slot 'target' has policy 'random'"):
        make_backend(s)


def test_the_objective_is_refused_by_name_where_there_is_no_navigation_graph():
    from hpsp.platform.env.backend import make_backend

    s = load_scenario("vizdoom-basic", objective=True)
    with pytest.raises(ValueError, match=r"objective = true is not available in ViZDoom"):
        make_backend(s)


def test_the_pettingzoo_and_dm_env_faces_run_vizdoom():
    import dm_env
    from pettingzoo.test import parallel_api_test

    from hpsp.platform.env import parallel_env
    from hpsp.platform.env.dm import HpspDmEnv

    env = parallel_env("vizdoom-basic")
    parallel_api_test(env, num_cycles=20)
    env.close()
    dm = HpspDmEnv("vizdoom-basic")
    first = dm.reset()
    step = dm.step(np.zeros(7, np.int64))
    assert first.step_type == dm_env.StepType.FIRST and step.observation["rgb"].shape == (84, 84, 3)
    dm.close()
