"""examples/imitation_fit.py: checkpoints' fit on fresh teacher episodes, cold and warm."""

from __future__ import annotations

import pytest

from hpsp.agents.mdsl.policy import save_weights
from hpsp.training.imitation import ImitationConfig, student


def test_each_checkpoint_is_measured_with_both_memories_on_the_same_episodes(
    load_example, capsys, tmp_path
):
    example = load_example("imitation_fit")
    cfg = ImitationConfig(scenario="shooting-range", teacher="scripted", episodes=2,
                          time_limit_s=3.0, balance="weapon")  # fmt: skip
    path = str(save_weights(tmp_path / "fresh.pt", student(cfg)))
    rows = example.fit([path], cfg, progress=False)
    assert rows["steps"] > 16
    cold, warm = rows[path, "cold"], rows[path, "warm"]
    assert cold["cross_entropy"] > 0 and 0 <= warm["agreement"] <= 1
    assert cold["cross_entropy"] != warm["cross_entropy"], "the memories differ"
    assert example.main([path, "--scenario", "shooting-range", "--teacher", "scripted",
                         "--episodes", "2", "--time-limit", "3", "--no-progress"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert f"| {path} | cold |" in out and f"| {path} | warm |" in out


def test_bad_options_are_refused_by_name(load_example, capsys, tmp_path):
    example = load_example("imitation_fit")
    path = str(save_weights(tmp_path / "fresh.pt", student(ImitationConfig(scenario="basic"))))
    for bad, name in (([str(tmp_path / "none.pt")], "checkpoints"),
                      ([path, "--episodes", "1"], "episodes"),
                      ([path, "--balance", "fire"], "balance")):  # fmt: skip
        with pytest.raises(SystemExit) as stop:
            example.main([*bad, "--scenario", "basic", "--teacher", "scripted"])
        assert stop.value.code == 2 and name in capsys.readouterr().err
