"""examples/aim_in_view.py (what a clearer sees of its enemies, how far off it fires) and
examples/correct_prior.py (a balanced imitation's base rates given back)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from hpsp.agents.mdsl.policy import load_network

MODEL = Path(__file__).resolve().parents[2] / "models" / "clearer-bc-one-defender.pt"


def test_a_bodys_image_width_falls_with_distance(load_example):
    example = load_example("aim_in_view")
    # 84 px across 75 degrees: 0.96 px a degree at the centre (42 px / tan 37.5 degrees a
    # radian); a body 0.5 m wide at 10 m spans 2.86 degrees.
    assert example.image_width_px(10.0, 84, 75.0) == pytest.approx(2.74, abs=0.01)
    assert example.image_width_px(2.0, 84, 75.0) > 4.9 * example.image_width_px(10.0, 84, 75.0)
    assert example.image_width_px(0.0, 84, 75.0) == example.image_width_px(0.25, 84, 75.0)


def test_the_fsm_agent_fires_at_what_it_sees(load_example, capsys):
    """The FSM agent shoots only at an enemy in view, and near the centre of its view."""
    example = load_example("aim_in_view")
    rec = example.play("fsm", "arena-duel", {}, [5, 6])
    row = example.summary(rec)
    assert row["steps"] == len(rec["steps"]) > 0 and 0 < row["in view"] < 1
    assert row["steps fired"] > 0 and row["fired, none in view"] == 0
    assert row["fired: |azimuth| deg (median)"] < 5
    assert 0 <= row["hits per round"] <= 1
    assert example.main(["fsm", "--scenario", "arena-duel", "--episodes", "1"]) == 0
    assert "fired, none in view" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        example.main(["fsm", "--episodes", "0"])
    assert "parameter 'episodes'" in capsys.readouterr().err


def test_a_killed_enemy_stays_in_sight_where_perception_no_longer_shows_it(load_example):
    """The body of a killed agent lies where it fell; the FSM agent that killed it still has
    it in sight (the diagnostic counts rounds fired at such bodies)."""
    from hpsp.platform.env.gym_env import HpspEnv
    from hpsp.training.a3c.worker import learned_slot_policy

    example = load_example("aim_in_view")
    env = HpspEnv("arena-duel", time_limit_s=30.0)
    policy = learned_slot_policy(env, "fsm")
    env.reset(seed=5)
    policy.reset(5)
    match, slot = env.match, env.slot
    me = match.perception(slot).index
    before = []
    while all(match.sim.alive):
        before.append(example.fallen_in_sight(match, me))
        env.step(policy.act(match.perception(slot)))
    assert before and not any(before), "no one has fallen yet"
    assert example.fallen_in_sight(match, me) and not match.perception(slot).enemies_in_view
    env.close()


def test_the_frames_fired_blind_are_kept_and_only_those(load_example, tmp_path):
    """Random play fires at nothing; the FSM agent never does."""
    example = load_example("aim_in_view")
    rec = example.play("random", "arena-easy", {}, [3], frames=tmp_path / "blind", most=3)
    kept = sorted((tmp_path / "blind").glob("random-3-*.png"))
    assert len(kept) == 3 and all(p.stat().st_size > 0 for p in kept)
    assert example.summary(rec)["fired, none in view"] > 0.5
    example.play("fsm", "arena-duel", {}, [5], frames=tmp_path / "fsm")
    assert not (tmp_path / "fsm").exists()


def test_the_weapon_bias_alone_is_moved_by_the_log_of_the_shares(load_example, tmp_path, capsys):
    example = load_example("correct_prior")
    out = tmp_path / "corrected.pt"
    assert example.main([str(MODEL), str(out), "--share", "weapon=0.99,0.01,0"]) == 0
    before, after = load_network(str(MODEL)).state_dict(), load_network(str(out)).state_dict()
    assert [k for k in before if not torch.equal(before[k], after[k])] == ["policy.6.bias"]
    shift = (after["policy.6.bias"] - before["policy.6.bias"]).numpy()
    np.testing.assert_allclose(shift, [0, np.log(0.01 / 0.99), 0], atol=1e-2)  # 16-bit weights
    assert out.stat().st_size < 1.1 * MODEL.stat().st_size, "kept in 16 bits, as it came"
    refusals = ((["--share", "fire=1"], "a branch of"),
                (["--share", "weapon=1,1"], "weapon takes 3 shares"),
                (["--share", "weapon=1,0,0", "--strength", "0"], "'strength'"))  # fmt: skip
    for bad, message in refusals:
        with pytest.raises(SystemExit):
            example.main([str(MODEL), str(tmp_path / "no.pt"), *bad])
        assert message in capsys.readouterr().err
    assert not (tmp_path / "no.pt").exists()
