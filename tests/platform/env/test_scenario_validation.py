"""Malformed scenario files and overrides: refused on load with the file, key and value named."""

import math

import pytest

from hpsp.platform.env.scenario import WORLD_PARAMS, ScenarioError, load_scenario
from hpsp.platform.world import WORLD_KINDS
from tests.conftest import MINIMAL_SCENARIO

MINIMAL = MINIMAL_SCENARIO
TOP = "time_limit_s = 5.0\n"  # top-level keys go in before the first [[slots]]


def _load(tmp_path, text):
    path = tmp_path / "mine.toml"
    path.write_text(text)
    return load_scenario(path)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            MINIMAL.replace('team = "blue"', "team = 1"),
            r"mine\.toml \[\[slots\]\] #0: key 'team' must be a string, got 1",
        ),
        (
            MINIMAL.replace('name = "me"', "name = 7"),
            r"mine\.toml \[\[slots\]\] #0: key 'name' must be a string, got 7",
        ),
        (
            MINIMAL.replace('name = "mine"', "name = 123"),
            r"mine\.toml: key 'name' must be a string, got 123",
        ),
        (
            MINIMAL.replace(TOP, TOP + "world_params = []\n"),
            r"mine\.toml: key 'world_params' must be a table, got \[\]",
        ),
        (
            MINIMAL.replace(TOP, TOP + 'world_params = "big"\n'),
            r"mine\.toml: key 'world_params' must be a table, got 'big'",
        ),
        (
            MINIMAL.replace(TOP, TOP + "weapons = 5\n"),
            r"mine\.toml: key 'weapons' must be a list of 1 or more strings, got 5",
        ),
        (
            MINIMAL.replace(TOP, TOP + 'weapons = "rifle"\n'),
            r"mine\.toml: key 'weapons' must be a list of 1 or more strings, got 'rifle'",
        ),
        (
            MINIMAL.replace(TOP, TOP + 'weapons = ["rifle", "shotgun"]\n'),
            r"mine\.toml: key 'weapons' must be names from \['pistol', 'rifle'.*got 'shotgun'",
        ),
        (
            MINIMAL.replace(TOP, TOP + "weapons = []\n"),
            r"mine\.toml: key 'weapons' must be a list of 1 or more strings, got \[\]",
        ),
        (
            MINIMAL + "[rewards]\nkill = nan\n",
            r"mine\.toml \[rewards\]: key 'kill' must be a finite number, got nan",
        ),
        (
            MINIMAL + "[rewards]\ndeath = -inf\n",
            r"mine\.toml \[rewards\]: key 'death' must be a finite number, got -inf",
        ),
        (
            MINIMAL.replace("time_limit_s = 5.0", "time_limit_s = nan"),
            r"key 'time_limit_s' must be a number in \(0, 3600\], got nan",
        ),
        (
            MINIMAL.replace("count = 2", "count = true"),
            r"#1: key 'count' must be an integer in \[1, 32\], got True",
        ),
        (
            MINIMAL + "[observation]\naudio = 1\n",
            r"\[observation\]: key 'audio' must be true or false, got 1",
        ),
        (
            MINIMAL.replace(TOP, TOP + "[world_params]\nsize = 10.0\n"),
            r"mine\.toml \[world_params\]: parameter 'size' must be in \[14.0, 60.0\], got 10.0",
        ),
        (
            MINIMAL.replace(TOP, TOP + "[world_params]\nfloors = 4\n"),
            r"mine\.toml \[world_params\]: unknown parameter 'floors'; known parameters: \[",
        ),
        (
            MINIMAL.replace('world = "arena"', 'world = "building"').replace(
                TOP, TOP + '[world_params]\nfloors = "4"\n'
            ),
            r"\[world_params\]: parameter 'floors' must be an integer in \[1, 8\], got '4'",
        ),
        (
            MINIMAL.replace('world = "arena"', 'world = "building"').replace(
                TOP, TOP + "[world_params]\ndoor_density = nan\n"
            ),
            r"parameter 'door_density' must be a number in \[0.0, 1.0\], got nan",
        ),
    ],
)
def test_a_malformed_value_is_refused_naming_file_key_and_value(tmp_path, text, message):
    with pytest.raises(ScenarioError, match=message):
        _load(tmp_path, text)


def test_the_world_kinds_are_those_of_the_world_package(tmp_path):
    with pytest.raises(ScenarioError) as err:
        _load(tmp_path, MINIMAL.replace('world = "arena"', 'world = "moon"'))
    assert f"must be one of {list(WORLD_PARAMS)}, got 'moon'" in str(err.value)
    assert list(WORLD_PARAMS) == [*WORLD_KINDS, "vizdoom"], "the MuJoCo worlds, then ViZDoom"


def test_every_world_kind_has_its_parameters_checked_on_load():
    assert set(WORLD_PARAMS) == set(WORLD_KINDS) | {"vizdoom"}


def test_integers_stand_for_floats_and_lists_for_tuples(tmp_path):
    s = _load(tmp_path, MINIMAL.replace("time_limit_s = 5.0", "time_limit_s = 5"))
    assert s.time_limit_s == 5.0 and isinstance(s.time_limit_s, float)
    assert s.weapons == ("rifle",)


def test_a_deeply_nested_file_is_one_scenario_error_naming_it(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ScenarioError, match=r"deep\.toml"):
        load_scenario(path)


def test_a_directory_is_one_scenario_error_naming_it(tmp_path):
    folder = tmp_path / "folder.toml"
    folder.mkdir()
    with pytest.raises(ScenarioError, match=r"folder\.toml.*not a file"):
        load_scenario(folder)


def test_a_directory_without_the_toml_suffix_is_named_as_one(tmp_path):
    with pytest.raises(ScenarioError, match=r"scenario '.*' is a directory, not a \.toml file"):
        load_scenario(tmp_path)


def test_a_binary_file_is_one_scenario_error_naming_it(tmp_path):
    path = tmp_path / "blob.toml"
    path.write_bytes(b'name = "\xff\xfe\x00"\n')
    with pytest.raises(ScenarioError, match=r"blob\.toml.*UTF-8"):
        load_scenario(path)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"world_params": []}, r"key 'world_params' must be a table, got \[\]"),
        ({"world_params": "big"}, r"key 'world_params' must be a table, got 'big'"),
        (
            {"world_params": {"targets": 99}},
            r"\[world_params\]: parameter 'targets' must be in \[1, 8\], got 99",
        ),
        ({"rewards": 5}, r"key 'rewards' must be a table, got 5"),
        ({"rewards": {"kill": math.nan}}, r"\[rewards\]: key 'kill' must be a finite number"),
        ({"weapons": "rifle"}, r"key 'weapons' must be a list of 1 or more strings, got 'rifle'"),
        ({"name": 123}, r"key 'name' must be a string, got 123"),
        ({"time_limit_s": math.inf}, r"key 'time_limit_s' must be a number in \(0, 3600\]"),
        ({"width": "wide"}, r"\[observation\]: key 'width' must be an integer in \[8, 1024\]"),
        ({"policies": "idle"}, r"policies must be a table of \{slot: policy\}, got 'idle'"),
    ],
)
def test_overrides_follow_the_same_rules(overrides, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario("shooting-range", **overrides)


def test_good_overrides_merge_into_the_file():
    s = load_scenario("shooting-range", world_params={"targets": 2}, rewards={"kill": 2})
    assert s.world_params == {"length": 16.0, "width": 10.0, "targets": 2}
    assert s.rewards.kill == 2.0 and s.rewards.hit == 0.3


@pytest.mark.parametrize(
    ("line", "overrides", "message"),
    [
        ("observation = 5", {"width": 64}, r"key 'observation' must be a table, got 5"),
        ('world_params = "big"', {"world_params": {"size": 20.0}}, r"'world_params' must be"),
    ],
)
def test_an_override_does_not_hide_a_bad_table_in_the_file(tmp_path, line, overrides, message):
    path = tmp_path / "mine.toml"
    path.write_text(MINIMAL.replace(TOP, TOP + line + "\n"))
    with pytest.raises(ScenarioError, match=message):
        load_scenario(path, **overrides)


def test_a_negative_layout_seed_is_refused_with_its_bound(tmp_path):
    with pytest.raises(ScenarioError, match=r"key 'layout_seed' must be >= 0, got -1"):
        _load(tmp_path, MINIMAL.replace(TOP, TOP + "layout_seed = -1\n"))
    with pytest.raises(ScenarioError, match=r"key 'layout_seed' must be an integer >= 0, got 1.5"):
        _load(tmp_path, MINIMAL.replace(TOP, TOP + "layout_seed = 1.5\n"))
