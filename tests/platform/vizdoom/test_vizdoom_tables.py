"""ViZDoom's tables and its absence: what runs without the engine installed."""

import sys

import gymnasium as gym
import pytest

import hpsp.platform.env  # noqa: F401  (registers the ids)
from hpsp.platform.env.scenario import load_scenario
from hpsp.platform.vizdoom import mapping


def test_without_vizdoom_a_vizdoom_scenario_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "vizdoom", None)  # import vizdoom now fails
    load_scenario("vizdoom-deathmatch")  # loading needs no engine
    with pytest.raises(ImportError, match=r"pip install 'hpsp\[vizdoom\]'"):
        gym.make("hpsp/VizdoomDeathmatch-v0")


def test_every_feature_has_one_conversion_and_every_branch_value_one_button():
    from hpsp.platform.env.features import FEATURE_NAMES
    from hpsp.platform.env.spaces import ACTION_BRANCHES

    assert tuple(mapping.FEATURE_CONVERSIONS) == FEATURE_NAMES
    pressed = {(p.branch, p.value) for p in mapping.PRESSES}
    assert pressed == {(b, v) for b, values in ACTION_BRANCHES for v in values[1:]}
    # hpsp's bodies turn 200 degrees a second: a step of 4 tics turns 22.86 degrees.
    assert pytest.approx(200 * 4 / 35) == 4 * mapping.TURN_DEG_PER_TIC
