"""examples/gym_loop.py: the Gymnasium loop with random actions, and its printed metrics."""

from __future__ import annotations

import pytest

from hpsp.platform.timebase import step_s

LIMIT_S = 2.0  # 18 agent steps of 4 ticks


def test_the_loop_plays_whole_episodes_and_prints_the_spaces_and_metrics(load_example, capsys):
    example = load_example("gym_loop")
    args = ["--episodes", "2", "--time-limit", str(LIMIT_S), "--width", "16", "--height", "12"]
    assert example.main(args) == 0
    out = capsys.readouterr().out
    assert "scenario 'arena-deathmatch'" in out
    assert "rgb        shape (12, 16, 3)" in out and "audio      shape (2, 2520)" in out
    assert "features   shape (20,)" in out
    assert "episode 0 (seed 0)" in out and "episode 1 (seed 1)" in out
    assert "kills" in out and "outcome        timeout" in out

    quiet = {"log": lambda *_: None, "audio": False}
    results = example.play(episodes=1, seed=5, time_limit_s=LIMIT_S, width=16, height=12, **quiet)
    (m,) = results
    # The deathmatch respawns: only the time limit ends it, after the whole of it.
    assert m["outcome"] == "timeout"
    assert (m["steps"] - 1) * step_s(4) < LIMIT_S <= m["steps"] * step_s(4)
    assert m["task_time_s"] == pytest.approx(m["steps"] * step_s(4))
    assert m["shots"] > 0  # random actions pull the trigger a third of the time
    assert m["episode_return"] == pytest.approx(m["return"])  # the rewards add up to the return


def test_help(load_example, capsys):
    with pytest.raises(SystemExit) as exit_:
        load_example("gym_loop").main(["--help"])
    assert exit_.value.code == 0
    assert "--time-limit" in capsys.readouterr().out
