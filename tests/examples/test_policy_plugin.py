"""examples/policy_plugin: the "spinner" policy, found by name through the hpsp.policies entry
points as it is once installed (the test registers the entry point itself: nothing is
installed)."""

from __future__ import annotations

import re
import sys
import tomllib
from importlib.metadata import EntryPoint, EntryPoints
from pathlib import Path

import numpy as np
import pytest

from hpsp.platform.env import policies
from hpsp.platform.env.backend import make_backend
from hpsp.platform.env.scenario import load_scenario

PLUGIN = Path(__file__).resolve().parents[2] / "examples" / "policy_plugin"


@pytest.fixture
def spinner(monkeypatch):
    """The plugin's module, its entry point registered as its pyproject.toml declares it."""
    declared = tomllib.loads((PLUGIN / "pyproject.toml").read_text())["project"]["entry-points"]
    group = policies.ENTRY_POINT_GROUP
    entry = EntryPoint("spinner", declared[group]["spinner"], group)
    installed = policies.entry_points

    def entry_points(**selection):
        found = installed(**selection)
        if selection.get("group") == group:
            return EntryPoints([*found, entry])
        return found

    # make_policy and available_policies look the group up through this module's name.
    monkeypatch.setattr(policies, "entry_points", entry_points)
    monkeypatch.syspath_prepend(str(PLUGIN))
    yield entry.load().__module__
    sys.modules.pop("hpsp_spinner", None)


def test_a_slot_named_spinner_is_driven_by_the_plugin(spinner):
    module = sys.modules[spinner]
    assert "spinner" in policies.available_policies()
    small = {"time_limit_s": 3.0, "audio": False, "width": 16, "height": 16}
    scenario = load_scenario("arena-deathmatch", policies={"blue_0": "spinner:3"}, **small)
    match = make_backend(scenario)
    try:
        policy = match.policies["blue_0"]
        assert isinstance(policy, module.SpinnerPolicy) and policy.every == 3
        assert match.learned == []  # every slot on its policy
        match.reset(4)
        yaw = match.perception("blue_0").yaw
        match.step({})
        assert np.cos(match.perception("blue_0").yaw - yaw) < np.cos(0.1)  # it turned
        while not match.done:
            match.step({})
        m = match.metrics("blue_0")
    finally:
        match.close()
    assert m["outcome"] == "timeout"
    assert m["shots"] > 0  # it fired
    assert policy.last_metrics["shots"] == m["shots"]  # on_episode_end was called with them


def test_the_example_plays_it_by_name_and_a_bad_argument_is_named(spinner, capsys):
    example = sys.modules[spinner]
    assert example.main(["--every", "2", "--time-limit", "2", "--seed", "1"]) == 0
    out = capsys.readouterr().out
    assert "not installed" not in out  # found through the entry point
    assert "spinner in blue_0 of arena-deathmatch, 2 s (seed 1):" in out
    assert int(re.search(r"shots (\d+),", out).group(1)) > 0
    with pytest.raises(ValueError, match=r"policy 'spinner' for slot 'red_0'.*got 'spinner:x'"):
        make_backend(load_scenario("arena-deathmatch", policies={"red_0": "spinner:x"}))
