"""Scenario files and policies: validated on load, swappable per slot, found by name."""

import dataclasses

import numpy as np
import pytest

from hpsp.platform.env.match import Match
from hpsp.platform.env.policies import PolicyContext, available_policies, make_policy
from hpsp.platform.env.scenario import ScenarioError, load_scenario, scenario_names
from hpsp.platform.timebase import TICK_S
from tests.conftest import MINIMAL_SCENARIO

MINIMAL = MINIMAL_SCENARIO


def test_shipped_scenarios_load():
    assert scenario_names() == [
        "arena-deathmatch",
        "arena-duel",
        "arena-easy",
        "arena-fighter-1",
        "arena-fighter-2",
        "arena-fighter-3",
        "arena-hunt",
        "basic",
        "building-clearance",
        "building-clearance-kept",
        "building-clearance-varied",
        "building-floor",
        "building-ground-floor",
        "building-ground-three",
        "building-one-defender",
        "building-one-defender-kept",
        "building-one-floor",
        "shooting-range",
        "vizdoom-basic",
        "vizdoom-deathmatch",
    ]
    for name in scenario_names():
        s = load_scenario(name)
        assert s.name == name and len(s.learned_slots) == 1


def test_a_file_extends_another_its_tables_merged_key_by_key(tmp_path):
    """``extends``: the base's keys, this file's over them; [observation], [world_params] and
    [rewards] merged key by key, [[slots]] replaced; a file beside it by its .toml name."""
    base = load_scenario("building-clearance")
    kept = load_scenario("building-clearance-kept")
    assert kept.observation.objective_target == "kept" and base.observation.objective_target
    assert kept.observation == dataclasses.replace(base.observation, objective_target="kept")
    assert (kept.world_params, kept.rewards, kept.slots) == (base.world_params, base.rewards,
                                                             base.slots)  # fmt: skip
    (tmp_path / "mine.toml").write_text(MINIMAL)
    (tmp_path / "more.toml").write_text(
        'extends = "mine.toml"\nname = "more"\ntime_limit_s = 9.0\n'
        '[rewards]\nkill = 2.0\n[[slots]]\nname = "solo"\nteam = "blue"\npolicy = "learned"\n'
    )
    more = load_scenario(tmp_path / "more.toml")
    mine = load_scenario(tmp_path / "mine.toml")
    assert (more.name, more.time_limit_s, more.world) == ("more", 9.0, mine.world)
    assert more.rewards.kill == 2.0 and more.slot_names == ["solo"]


@pytest.mark.parametrize(
    ("extends", "message"),
    [
        ('"nowhere"', "key 'extends': .*nowhere"),
        ("3", "key 'extends' names a shipped scenario or a .toml file, got 3"),
        ('"loop.toml"', "key 'extends' goes more than 8 files deep"),
    ],
)
def test_a_bad_extends_is_refused_by_name(tmp_path, extends, message):
    path = tmp_path / "loop.toml"
    path.write_text(f"extends = {extends}\n" + MINIMAL)
    with pytest.raises(ScenarioError, match=message):
        load_scenario(path)


def test_a_users_file_by_path_and_overrides(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(MINIMAL)
    s = load_scenario(path, time_limit_s=9.0, width=32, policies={"bot_1": "idle"})
    assert s.time_limit_s == 9.0 and s.observation.width == 32
    assert s.slot_names == ["me", "bot_0", "bot_1"]
    assert [sp.policy for _, sp in s.slot_specs()] == ["learned", "random", "idle"]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (MINIMAL + "colour = 1\n", "unknown key 'colour'"),
        (MINIMAL.replace('world = "arena"', 'world = "moon"'), "key 'world' must be one of"),
        (
            MINIMAL.replace("time_limit_s = 5.0", "time_limit_s = -1.0"),
            r"key 'time_limit_s' must be in \(0, 3600\]",
        ),
        (
            MINIMAL.replace("time_limit_s = 5.0", 'time_limit_s = "long"'),
            r"key 'time_limit_s' must be a number in \(0, 3600\], got 'long'",
        ),
        (
            MINIMAL + "[observation]\naudio_rate = 16000\n",
            r"supported rates \[11025, 22050, 44100\]",
        ),
        (MINIMAL + "[rewards]\nkil = 1.0\n", r"\[rewards\]: unknown key 'kil'"),
        (
            MINIMAL.replace("count = 2", "count = 2\nspeed = 3"),
            r"\[\[slots\]\] #1: unknown key 'speed'",
        ),
        (MINIMAL.replace('name = "mine"\n', ""), "missing key 'name'"),
        ("name = [", "is not valid TOML"),
    ],
)
def test_bad_files_name_the_key(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=message):
        load_scenario(path)


def test_unknown_names_are_refused_with_the_known_ones():
    with pytest.raises(ScenarioError, match=r"unknown scenario 'nope'; shipped scenarios: \["):
        load_scenario("nope")
    with pytest.raises(ScenarioError, match="unknown override 'colour'"):
        load_scenario("shooting-range", colour=1)
    with pytest.raises(ScenarioError, match="unknown slot 'green'"):
        load_scenario("shooting-range", policies={"green": "idle"})
    with pytest.raises(ValueError, match=r"unknown policy 'genius' for slot 'target'; policies: "):
        Match(load_scenario("shooting-range", policies={"target": "genius"}))


def test_builtin_policies_act_in_the_action_space():
    m = Match(
        load_scenario(
            "arena-deathmatch", policies={"red_0": "random", "red_1": "idle", "red_2": "strafe"}
        )
    )
    m.reset(seed=0)
    for _ in range(30):
        m.step({"blue_0": np.zeros(7, np.int64)})
    assert {"idle", "random", "scripted", "strafe"} <= set(available_policies())


def test_policies_from_other_packages_plug_in_through_entry_points(install_policies):
    install_policies(
        "myagents",
        "import numpy as np\n"
        "class Spinner:\n"
        "    reads = 'perception'\n"
        "    def reset(self, seed=None): pass\n"
        "    def act(self, p): return np.array([0, 0, 1, 0, 0, 0, 0])\n"
        "def make(arg, context): return Spinner()\n",
        {"spinner": "myagents:make"},
    )
    assert "spinner" in available_policies()
    ctx = PolicyContext("red_0", "red", "arena-deathmatch", TICK_S, 4)
    assert make_policy("spinner", ctx).act(None)[2] == 1
    m = Match(load_scenario("arena-deathmatch", policies={"red_0": "spinner"}))
    m.reset(seed=0)
    yaw0 = m.sim.data.qpos[m.world.agents[1].qpos["yaw"]]
    for _ in range(5):
        m.step({"blue_0": np.zeros(7, np.int64)})
    assert m.sim.data.qpos[m.world.agents[1].qpos["yaw"]] > yaw0 + 0.5
