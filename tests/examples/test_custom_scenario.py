"""examples/custom_scenario.py and my_arena.toml: a scenario extending arena-deathmatch."""

from __future__ import annotations

from pathlib import Path

import pytest

from hpsp.platform.env.scenario import load_scenario
from hpsp.platform.timebase import step_s

MY_ARENA = Path(__file__).resolve().parents[2] / "examples" / "my_arena.toml"


def test_the_file_changes_what_it_names_and_keeps_the_rest_of_its_base():
    base, mine = load_scenario("arena-deathmatch"), load_scenario(MY_ARENA)
    assert mine.name == "my-arena" and mine.world == "arena"
    assert mine.time_limit_s == 45.0 != base.time_limit_s
    assert mine.world_params == {"size": 16.0, "pillars": 4}
    assert (mine.observation.width, mine.observation.height) == (64, 64)
    assert mine.observation.audio_rate == base.observation.audio_rate  # merged, not replaced
    assert [(n, s.team, s.policy) for n, s in mine.slot_specs()] == [
        ("blue_0", "blue", "learned"),
        ("red_0", "red", "fsm:easy"),
        ("red_1", "red", "fsm:easy"),
    ]
    assert mine.rewards.kill == 2.0 and base.rewards.kill == 1.0
    assert mine.rewards.death == base.rewards.death == -1.0  # the base's other weights kept
    assert mine.rewards.shots == base.rewards.shots
    assert (mine.respawn, mine.frame_skip) == (base.respawn, base.frame_skip)


def test_an_episode_of_the_file_plays_with_its_slots(load_example, capsys):
    example = load_example("custom_scenario")
    m = example.play(MY_ARENA, seed=2, time_limit_s=2.0, width=16, height=16, audio=False)
    assert m["scenario"] == "my-arena"
    assert m["slots"] == ["blue_0", "red_0", "red_1"]
    assert m["outcome"] == "timeout" and m["steps"] == pytest.approx(2.0 / step_s(4), abs=1)
    # The shots' term is the file's base weight times the rounds fired.
    assert m["reward_terms"].get("reward_shots", 0.0) == pytest.approx(-0.005 * m["shots"])
    out = capsys.readouterr().out
    assert "one episode of 'my-arena' (seed 2)" in out and "kills" in out

    assert example.main(["--time-limit", "1"]) == 0
    out = capsys.readouterr().out
    assert "scenario 'my-arena'" in out and "red_1 (red: fsm:easy)" in out


def test_a_bad_key_is_named(load_example, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(f'extends = "{MY_ARENA}"\ntime_limit_s = -5.0\n')
    assert load_example("custom_scenario").main([str(bad)]) == 2
    assert "time_limit_s" in capsys.readouterr().err
