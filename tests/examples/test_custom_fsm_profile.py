"""examples/custom_fsm_profile.py and cautious.toml: an FSM agent on a profile file of one's own."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from hpsp.agents.fsm import FsmPolicy, load_profile, profile_names
from hpsp.platform.env.backend import make_backend
from hpsp.platform.env.scenario import load_scenario

CAUTIOUS = Path(__file__).resolve().parents[2] / "examples" / "cautious.toml"


def fields(profile) -> dict:
    return {k: v for k, v in dataclasses.asdict(profile).items() if k != "name"}


def test_the_profile_file_is_a_profile_of_its_own():
    cautious = load_profile(CAUTIOUS)
    assert cautious.name == "cautious"
    assert (cautious.aim_error_deg, cautious.burst_rounds, cautious.evade_health) == (0.8, 2, 70.0)
    assert all(fields(cautious) != fields(load_profile(n)) for n in profile_names())


def test_fsm_path_gives_the_slot_that_profile(monkeypatch):
    monkeypatch.chdir(CAUTIOUS.parent)  # a relative path, read from the working directory
    scenario = load_scenario("arena-deathmatch", policies={"blue_0": "fsm:cautious.toml"})
    match = make_backend(scenario)
    try:
        policy = match.policies["blue_0"]
        assert isinstance(policy, FsmPolicy) and policy.profile == load_profile(CAUTIOUS)
    finally:
        match.close()


def test_the_example_plays_the_profile_against_the_bots(load_example, capsys, tmp_path):
    example = load_example("custom_fsm_profile")
    quiet = {"log": lambda *_: None, "audio": False}
    results = example.play(CAUTIOUS, episodes=2, seed=1, time_limit_s=8.0, **quiet)
    assert len(results) == 2
    for m in results:
        assert m["outcome"] == "timeout" and m["task_time_s"] == pytest.approx(8.0, abs=0.12)
        assert m["bot_kills"] == m["deaths"] - m["left_world"]  # every death of blue_0 a bot's
    assert sum(m["shots"] for m in results) > 0  # it fought

    assert example.main(["--episodes", "1", "--time-limit", "3"]) == 0
    out = capsys.readouterr().out
    assert "profile 'cautious':" in out and "aim_error_deg    0.8" in out
    assert "episode 0 (seed 0): kills " in out and "total over 1 episodes: kills " in out

    bad = tmp_path / "bad.toml"
    bad.write_text(CAUTIOUS.read_text().replace("aim_error_deg = 0.8", "aim_error_deg = 99.0"))
    assert example.main([str(bad)]) == 2
    assert "aim_error_deg" in capsys.readouterr().err
