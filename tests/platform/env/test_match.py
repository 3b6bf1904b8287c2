"""Teleport tests of the match: rewards, terminations, errors, blow-ups, with exact outcomes."""

import math

import numpy as np
import pytest

from hpsp.platform.env.match import Match
from hpsp.platform.env.scenario import load_scenario
from hpsp.platform.env.spaces import action_from_names

IDLE = action_from_names()
FIRE = action_from_names(weapon="attack")


def range_match(**overrides):
    overrides.setdefault("policies", {"target": "idle"})
    return Match(load_scenario("shooting-range", **overrides))


def place(m: Match, slot: str, x: float, y: float, yaw: float) -> None:
    m.combat.respawn(m.sim, m.index[slot], (x, y, 0.0), yaw)


def test_positive_advantage_only_when_the_enemy_shows_its_back():
    m = range_match(rewards={"advantage": 0.25})
    m.reset(seed=0)
    place(m, "blue_0", 3.0, 5.0, 0.0)
    place(m, "target", 9.0, 5.0, 0.0)  # facing away: blue sees its back
    _, _, _, _, info = m.step({"blue_0": IDLE})
    assert info["blue_0"]["reward_advantage"] == 0.25
    assert m.positive_advantage(m.index["blue_0"])
    place(m, "target", 9.0, 5.0, math.pi)  # face to face: no advantage
    _, _, _, _, info = m.step({"blue_0": IDLE})
    assert info["blue_0"]["reward_advantage"] == 0.0
    assert not m.positive_advantage(m.index["blue_0"])
    place(m, "blue_0", 3.0, 5.0, math.pi)  # blue looks away: it sees nobody
    m.step({"blue_0": IDLE})
    assert not m.positive_advantage(m.index["blue_0"])


def test_hit_reward_fires_on_the_step_the_round_lands():
    m = range_match(rewards={"hit": 1.0, "shots": -0.1})
    m.reset(seed=0)
    place(m, "blue_0", 4.0, 5.0, 0.0)
    place(m, "target", 10.0, 5.0, math.pi)
    _, r0, _, _, info0 = m.step({"blue_0": IDLE})
    assert info0["blue_0"]["reward_hit"] == 0.0 and r0["blue_0"] == pytest.approx(
        m.scenario.rewards.time * m.step_s
    )
    _, _, _, _, info = m.step({"blue_0": FIRE})
    shots = [e for e in info["blue_0"]["events"] if e.kind == "shot"]
    hits = [e for e in info["blue_0"]["events"] if e.kind == "hit" and e.source == 0]
    assert shots and len(hits) >= 1
    assert info["blue_0"]["reward_hit"] == pytest.approx(len(hits))
    assert info["blue_0"]["reward_shots"] == pytest.approx(-0.1 * len(shots))


def test_killing_every_target_is_success_and_terminates():
    m = range_match()
    m.reset(seed=0)
    place(m, "blue_0", 4.0, 5.0, 0.0)
    place(m, "target", 10.0, 5.0, math.pi)
    for _ in range(20):
        _, _, term, trunc, info = m.step({"blue_0": FIRE})
        if term["blue_0"]:
            break
    assert term["blue_0"] and not trunc["blue_0"]
    metrics = info["blue_0"]["metrics"]
    assert metrics["outcome"] == "success" and metrics["kills"] == 1
    assert info["blue_0"]["reward_success"] == m.scenario.rewards.success
    with pytest.raises(RuntimeError, match="call reset"):
        m.step({"blue_0": IDLE})


def test_time_limit_truncates_and_death_terminates():
    m = range_match(time_limit_s=1.0)
    m.reset(seed=0)
    for i in range(9):
        _, _, term, trunc, info = m.step({"blue_0": IDLE})
        assert not term["blue_0"]
        assert trunc["blue_0"] == (i == 8)  # 9 steps of 4/35 s reach 1 s
    assert info["blue_0"]["metrics"]["outcome"] == "timeout"
    m.reset(seed=0)
    m.combat.kill(m.sim, m.index["blue_0"], killer=m.index["target"])
    _, _, term, trunc, info = m.step({"blue_0": IDLE})
    assert term["blue_0"] and not trunc["blue_0"]
    assert info["blue_0"]["metrics"]["outcome"] == "failure"


def test_the_timeout_term_is_charged_on_the_last_step_only_and_not_with_a_death():
    m = range_match(time_limit_s=1.0, rewards={"timeout": -2.0})
    m.reset(seed=0)
    charged = []
    for _ in range(9):
        _, reward, _, trunc, info = m.step({"blue_0": IDLE})
        charged.append(info["blue_0"]["reward_timeout"])
    assert trunc["blue_0"] and charged == [0.0] * 8 + [-2.0]
    assert reward["blue_0"] == pytest.approx(
        sum(v for k, v in info["blue_0"].items() if k.startswith("reward_"))
    )
    m.reset(seed=0)  # killed on the step the time runs out: a failure, not a timeout too
    for _ in range(8):
        m.step({"blue_0": IDLE})
    m.combat.kill(m.sim, m.index["blue_0"], killer=m.index["target"])
    _, _, _, _, info = m.step({"blue_0": IDLE})
    assert info["blue_0"]["metrics"]["outcome"] == "failure"
    assert info["blue_0"]["reward_timeout"] == 0.0


def test_bad_actions_raise_and_change_nothing():
    m = range_match()
    m.reset(seed=0)
    m.step({"blue_0": action_from_names(move="forward")})
    qpos, tick = m.sim.data.qpos.copy(), m.sim.tick
    for bad, message in [
        (np.array([3, 0, 0, 0, 0, 0, 0]), r"outside the action space: move=3 \(0-2\)"),
        (np.zeros(6, np.int64), "must be 7 integers"),
        (np.full(7, 0.5), "must be 7 integers"),
        ("forward", "must be 7 integers"),
    ]:
        with pytest.raises(ValueError, match=message):
            m.step({"blue_0": bad})
    with pytest.raises(ValueError, match="no action for learned slot 'blue_0'"):
        m.step({})
    with pytest.raises(ValueError, match="'target' is not a learned slot"):
        m.step({"blue_0": IDLE, "target": IDLE})
    assert m.sim.tick == tick
    np.testing.assert_array_equal(m.sim.data.qpos, qpos)


def test_a_physics_blow_up_truncates_with_the_reason(caplog):
    m = range_match()
    m.reset(seed=0)
    a = m.world.agents[0]
    m.sim.data.qvel[a.dof["x"]] = 1e30  # a numerical explosion
    _, _, term, trunc, info = m.step({"blue_0": IDLE})
    assert trunc["blue_0"] and not term["blue_0"]
    assert "mjWARN_BADQVEL" in info["blue_0"]["blowup"]
    assert info["blue_0"]["metrics"]["outcome"] == "blowup"
    assert m.blowups == 1 and "physics blow-up" in caplog.text


def test_rooms_are_cleared_by_entering_them_with_no_enemy_inside():
    m = Match(
        load_scenario("building-clearance", policies={"red": "idle"}, audio=False, render=False)
    )
    m.reset(seed=0)
    blue = m.index["blue_0"]
    rooms = [r for r in m.plan.rooms if r.kind == "room"]
    occupied = {
        r.name
        for r in rooms
        for j in range(1, len(m.slot_names))
        if r.contains(*m.position(j)[:2]) and abs(m.position(j)[2] - r.z) < 1
    }
    empty = next(r for r in rooms if r.name not in occupied)
    held = next(r for r in rooms if r.name in occupied)
    m.combat.respawn(m.sim, blue, empty.center, 0.0)
    _, _, _, _, info = m.step({"blue_0": IDLE})
    assert info["blue_0"]["reward_room_cleared"] == pytest.approx(m.scenario.rewards.room_cleared)
    m.step({"blue_0": IDLE})
    assert m.metrics("blue_0")["rooms_cleared"] == 1, "a room is cleared once"
    defender = next(
        j
        for j in range(1, len(m.slot_names))
        if held.contains(*m.position(j)[:2]) and abs(m.position(j)[2] - held.z) < 1
    )
    x, y, _ = m.position(defender)
    m.combat.respawn(m.sim, blue, (x + 0.8, y, held.z), 0.0)
    _, _, _, _, info = m.step({"blue_0": IDLE})
    assert info["blue_0"]["reward_room_cleared"] == 0.0, "a defender still holds it"
    m.combat.kill(m.sim, defender, killer=blue)
    _, _, _, _, info = m.step({"blue_0": IDLE})
    assert info["blue_0"]["reward_room_cleared"] == pytest.approx(m.scenario.rewards.room_cleared)
    assert m.metrics("blue_0")["kills"] == 1


def test_defenders_start_in_rooms_and_the_learner_at_the_entrance():
    m = Match(load_scenario("building-clearance", audio=False, render=False))
    m.reset(seed=3)
    assert np.allclose(m.position(0)[:2], m.plan.spawn("entrance").pos[:2], atol=0.05)
    rooms = [r for r in m.plan.rooms if r.kind == "room"]
    for j in range(1, len(m.slot_names)):
        x, y, z = m.position(j)
        assert any(r.contains(x, y) and abs(z - r.z) < 0.1 for r in rooms)
    first = [m.position(j) for j in range(1, len(m.slot_names))]
    m.reset(seed=4)
    assert [m.position(j) for j in range(1, len(m.slot_names))] != first, "posts vary by seed"


def test_a_perception_hears_the_shot_of_its_step_and_refuses_to_be_read_later():
    m = range_match()
    m.reset(seed=0)
    place(m, "blue_0", 3.0, 5.0, math.pi)  # fires away from the target, which faces it
    place(m, "target", 9.0, 5.0, math.pi)
    m.step({"blue_0": FIRE})
    p = m.perception("target")
    shots = [h for h in p.heard if h.kind == "shot"]
    assert shots and not shots[0].own and abs(shots[0].azimuth_rad) < math.radians(30)
    late = m.perception("target")
    m.step({"blue_0": IDLE})
    with pytest.raises(RuntimeError, match=r"read Perception\.heard in the step"):
        late.heard  # noqa: B018


def test_features_read_what_their_names_say():
    from hpsp.platform.env.spaces import FEATURE_NAMES

    m = range_match()
    m.reset(seed=0)
    place(m, "blue_0", 3.0, 5.0, 0.5)
    for _ in range(3):  # the crouch takes a few ticks
        m.step({"blue_0": action_from_names(stance="crouch", zoom="on")})
    f = dict(zip(FEATURE_NAMES, m.observation("blue_0")["features"].tolist(), strict=True))
    i = m.index["blue_0"]
    w = m.combat.weapon(i)
    assert f["pos_x"] == pytest.approx(3.0, abs=0.05) and f["pos_y"] == pytest.approx(5.0, abs=0.05)
    assert f["yaw"] == pytest.approx(0.5, abs=0.05) and f["roll"] == 0.0
    assert f["health"] == m.combat.health[i] and f["ammo"] == w.ammo_left
    assert f["magazine"] == w.magazine and f["zoomed"] == 1.0 and f["crouched"] == 1.0
    assert f["time_left_s"] == pytest.approx(m.time_left_s(), abs=1e-3)
    assert f["kills"] == f["deaths"] == f["hits"] == 0.0
