"""The remote env: a scenario stepped in a Ray actor behind the Gymnasium API passes check_env,
plays exactly the episodes the in-process env plays, and the cluster hpsp starts stays on
loopback."""

import importlib.util

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from hpsp.platform.env.gym_env import HpspEnv

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("ray") is None, reason="Ray is not installed: pip install 'hpsp[ray]'"
)


@pytest.mark.slow
def test_the_remote_env_passes_check_env(ray_cluster):
    from hpsp.platform.env.remote import RemoteEnv

    env = RemoteEnv("basic", render_mode="rgb_array", time_limit_s=2.0)
    try:
        check_env(env, skip_render_check=False)
    finally:
        env.close()


@pytest.mark.slow
def test_the_remote_env_plays_the_same_episode_as_the_env_in_this_process(ray_cluster):
    from hpsp.platform.env.remote import RemoteEnv

    remote, here = RemoteEnv("basic", time_limit_s=3.0), HpspEnv("basic", time_limit_s=3.0)
    try:
        assert remote.observation_space == here.observation_space
        assert remote.action_space == here.action_space
        assert remote.feature_names == here.feature_names
        actions = np.random.default_rng(3).integers(0, here.action_space.nvec, (40, 7))
        obs_r, info_r = remote.reset(seed=12)
        obs_h, info_h = here.reset(seed=12)
        assert info_r == info_h
        steps = 0
        for action in actions:
            assert all(np.array_equal(obs_r[k], obs_h[k]) for k in obs_h)  # pixels and sound
            obs_r, *rest_r = remote.step(action)
            obs_h, *rest_h = here.step(action)
            assert rest_r[:3] == rest_h[:3]  # reward, terminated, truncated
            steps += 1
            if rest_h[1] or rest_h[2]:
                break
        assert steps >= 10 and rest_r[3].get("metrics") == rest_h[3].get("metrics")
    finally:
        remote.close()
        here.close()


def test_a_bad_scenario_is_refused_with_the_scenarios_own_error(ray_cluster):
    from hpsp.platform.env.remote import RemoteEnv
    from hpsp.platform.env.scenario import ScenarioError

    with pytest.raises(ScenarioError, match="no-such-scenario"):
        RemoteEnv("no-such-scenario")


def test_the_cluster_hpsp_starts_listens_on_loopback_only(ray_cluster):
    gcs = ray_cluster.get_runtime_context().gcs_address
    assert gcs.startswith("127.")
    assert all(node["NodeManagerAddress"] == "127.0.0.1" for node in ray_cluster.nodes())


def test_a_malformed_address_is_refused_before_ray_is_asked():
    from hpsp.platform.env.remote import init_ray

    with pytest.raises(ValueError, match=r"address must be 'auto' or HOST:PORT"):
        init_ray("not an address")
