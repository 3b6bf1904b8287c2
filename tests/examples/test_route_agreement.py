"""examples/route_agreement.py: how often the route hint names the FSM clearer's own target."""

from __future__ import annotations

import pytest


def test_the_kept_hint_changes_room_only_when_its_room_is_cleared(load_example, capsys):
    """One short episode of the four-storey building: both rules count the same steps (the
    clearer's play does not depend on the hint); here the kept hint changes room less often
    than the nearest one and names the clearer's room more often; the table names both."""
    example = load_example("route_agreement")
    seeds, policies = [500001], {"red_0": "fsm-defender:normal"}
    nearest = example.agreement("building-one-defender", "nearest", seeds, policies)
    kept = example.agreement("building-one-defender", "kept", seeds, policies)
    assert nearest["steps"] == kept["steps"] > 100
    assert nearest["teacher_changes"] == kept["teacher_changes"] >= 2
    assert 0 <= kept["other_floor"] <= kept["same"] <= kept["steps"]
    assert kept["hint_changes"] < nearest["hint_changes"] and kept["same"] > nearest["same"]
    assert example.main(["building-one-defender", "--episodes", "1", "--seed", "500001",
                         "--slot", "red_0=fsm-defender:normal"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "| nearest |" in out and "| kept |" in out


def test_bad_options_are_refused_by_name(load_example, capsys):
    example = load_example("route_agreement")
    for bad, option in ((["--episodes", "0"], "--episodes"), (["--slot", "red"], "--slot")):
        with pytest.raises(SystemExit) as stop:
            example.main(["building-one-floor", *bad])
        assert stop.value.code == 2 and option in capsys.readouterr().err
