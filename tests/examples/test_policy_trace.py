"""examples/policy_trace.py: where a learned policy goes in an episode, what it was about to do,
and the longest stretch it stood still."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

MODEL = Path(__file__).resolve().parents[2] / "models" / "clearer-one-floor.pt"


def test_the_longest_still_stretch_is_found_among_moves(load_example):
    example = load_example("policy_trace")
    walk = np.array([[x, 0.0, 0.0] for x in (0, 1, 2, 2.1, 2.2, 2.3, 2.2, 3.5, 3.6)])
    assert example.longest_still(walk) == (2, 5)
    assert example.longest_still(walk[:1]) == (0, 1)


def test_an_episode_is_traced_with_its_rooms_route_and_probabilities(
    load_example, tmp_path, capsys
):
    example = load_example("policy_trace")
    png = tmp_path / "view.png"
    args = ["--seed", "810000", "--every", "20", "--view", f"10:{png}",
            "--slot", "red_0=fsm-defender:easy"]  # fmt: skip
    assert example.main([str(MODEL), "building-one-floor", *args]) == 0
    out = capsys.readouterr().out
    assert "Longest stretch standing still" in out and "move there: none" in out
    assert "f1_" not in out and "target" in out, "one floor: rooms of floor 0 only"
    assert png.stat().st_size > 0
    rows = example.trace(str(MODEL), "building-one-floor", 810000, every=10_000)
    assert rows[0]["step"] == 0 and rows[-1]["step"] == len(rows) - 1
    for row in rows[:5]:
        assert all(abs(p.sum() - 1) < 1e-5 for p in row["probs"])
        assert row["target"].startswith("f0_"), "the objective's room"


def test_bad_options_are_refused_by_name(load_example, capsys):
    example = load_example("policy_trace")
    for bad, option in ((["--slot", "red"], "--slot"), (["--view", "ten:x.png"], "--view"),
                        (["--every", "0"], "--every"), (["--sample", "0"], "--sample"),
                        (["--sample", "-1"], "--sample")):  # fmt: skip
        with pytest.raises(SystemExit) as stop:
            example.main([str(MODEL), "building-one-floor", *bad])
        assert stop.value.code == 2 and option in capsys.readouterr().err


def test_sample_takes_a_temperature_and_passes_it_on_as_the_ckpt_mode(load_example, monkeypatch):
    example = load_example("policy_trace")
    seen = []

    def fake_trace(checkpoint, scenario, seed, mode, *rest):
        seen.append(mode)
        return [{"step": 0, "time_s": 0.0, "feet": (0.0, 0.0, 0.0), "room": "-",
                 "target": "-", "path_m": 0.0, "probs": [np.full(3, 1 / 3)]}]  # fmt: skip

    monkeypatch.setattr(example, "trace", fake_trace)
    for extra in ([], ["--sample"], ["--sample", "0.5"]):
        assert example.main([str(MODEL), "building-one-floor", *extra]) == 0
    assert seen == ["greedy", "sample=1.0", "sample=0.5"]
