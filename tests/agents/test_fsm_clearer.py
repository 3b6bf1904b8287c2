"""Staged tests of the stronger FSM clearer: quick turns to sounds behind, fighting on when hit,
holding the doorway after a kill, taking the last of the aim standing."""

from __future__ import annotations

import math
import tomllib

from hpsp.platform.env.match import Match
from hpsp.platform.env.scenario import scenario_from_dict
from hpsp.platform.env.spaces import action_from_names
from hpsp.platform.world.tables import asset_path

IDLE = action_from_names()
FIRE = action_from_names(weapon="attack")


def staged(red_policy: str, second_red: bool = False) -> Match:
    """The building-clearance building with the clearer and one red slot, in room f0_s0 of layout
    seed 0 (x 0.3-10.2, y 0.3-6.5, concrete all round but for its doorway at x 8.2, y 6.6)."""
    raw = tomllib.loads(asset_path("scenarios/building-clearance.toml").read_text())
    raw["slots"] = [
        {"name": "blue_0", "team": "blue", "policy": "fsm-clearer", "spawn": "entrance"},
        {"name": "red_0", "team": "red", "policy": red_policy, "spawn": "f0_s0"},
    ]
    if second_red:  # far off in room f0_n4, so that one down does not end the episode
        raw["slots"].append({"name": "red_1", "team": "red", "policy": "idle", "spawn": "f0_n4"})
    m = Match(scenario_from_dict(raw, render=False, audio=False))
    m.reset(1)
    return m


def yaw_error(m: Match, bearing_rad: float) -> float:
    return abs(math.remainder(m.perception("blue_0").yaw - bearing_rad, math.tau))


def test_a_shot_from_behind_turns_the_clearer_round_with_the_quick_turn():
    # The clearer faces east; a red two metres behind it, facing west, fires into the wall. The
    # keyboard turn (200 deg/s) needs eight agent steps for half a turn; the quick turn, two.
    m = staged("learned")
    m.combat.respawn(m.sim, 0, (4.0, 3.4, 0.0), 0.0)
    m.combat.respawn(m.sim, 1, (2.0, 3.4, 0.0), math.pi)
    m.step({"red_0": IDLE})
    assert yaw_error(m, 0.0) < 0.5  # not yet turned: nothing heard, nobody in view
    m.step({"red_0": FIRE})
    for _ in range(3):
        m.step({"red_0": IDLE})
    pos = m.perception("blue_0").pos
    assert yaw_error(m, math.atan2(3.4 - pos[1], 2.0 - pos[0])) < 0.45
    assert "clearer:" in m.policies["blue_0"].state


def test_a_clearer_hit_with_its_enemy_in_view_fights_on_instead_of_turning_its_back():
    # A hit that leaves the clearer under evade_health (45) used to send it running back to the
    # last room, its back to the shooter; with the enemy in view it now fights it out and wins.
    m = staged("idle")
    m.combat.respawn(m.sim, 0, (3.0, 3.4, 0.0), 0.2)
    m.combat.respawn(m.sim, 1, (8.0, 3.4, 0.0), math.pi)
    m.step({})
    assert m.policies["blue_0"].state == "clearer:engage"
    m.combat.health[0] = 40.0
    states = []
    for _ in range(60):
        m.step({})
        states.append(m.policies["blue_0"].state)
        if m.done:
            break
    assert "clearer:fallback" not in states
    assert m.outcome == "success" and m.combat.health[1] <= 0.0


def test_after_a_kill_the_clearer_holds_crouched_facing_the_doorway_the_others_will_come_by():
    # The clearer downs an idle red in room f0_s0; the shots carry, so instead of walking off to
    # where the body fell it stays where it fought, crouched, facing the room's doorway (x 8.2,
    # y 6.6), for the next defender to walk into its aim.
    m = staged("idle", second_red=True)
    m.combat.respawn(m.sim, 0, (3.0, 3.4, 0.0), 0.2)
    m.combat.respawn(m.sim, 1, (8.0, 3.4, 0.0), math.pi)
    for _ in range(40):
        m.step({})
        if m.combat.health[1] <= 0.0:
            break
    assert m.combat.health[1] <= 0.0
    fought_at = m.perception("blue_0").pos
    for _ in range(20):
        m.step({})
    p = m.perception("blue_0")
    assert m.policies["blue_0"].state == "clearer:hold"
    assert p.crouched and math.dist(p.pos[:2], fought_at[:2]) < 0.5
    assert yaw_error(m, math.atan2(6.6 - p.pos[1], 8.22 - p.pos[0])) < p.turn_step_rad / 2 + 0.05


def test_a_shot_from_behind_while_peeking_into_a_room_turns_the_clearer_to_it():
    # The clearer edges up to its peek point outside room f0_s1 (doorway x 11.7, y 6.6), its back
    # to the corridor's west end, where a red fires one round west into the stairwell. A sound
    # from behind is someone coming up the corridor: it breaks off the peek and turns to it.
    raw = tomllib.loads(asset_path("scenarios/building-clearance.toml").read_text())
    raw["slots"] = [
        {"name": "blue_0", "team": "blue", "policy": "fsm-clearer", "spawn": "entrance"},
        {"name": "red_0", "team": "red", "policy": "idle", "spawn": "f0_s0"},
        {"name": "red_1", "team": "red", "policy": "learned", "spawn": "f0_s0"},
    ]
    m = Match(scenario_from_dict(raw, render=False, audio=False))
    m.reset(1)
    m.combat.respawn(m.sim, 1, (25.0, 14.0, 0.0), 0.0)  # far off in f0_n4: one left to clear
    m.combat.respawn(m.sim, 2, (6.2, 8.0, 0.0), math.pi)
    m.combat.respawn(m.sim, 0, (7.5, 8.0, 0.0), 0.0)
    m.step({"red_1": IDLE})
    clearer = m.policies["blue_0"].behaviour
    clearer.visited = {r.name for r in clearer.rooms} - {"f0_s1"}
    clearer.target_room = ""
    clearer.machine.go("sweep", m.perception("blue_0"))
    for _ in range(60):
        if m.policies["blue_0"].state == "clearer:peek":
            break
        m.step({"red_1": IDLE})
    assert m.policies["blue_0"].state == "clearer:peek"
    m.step({"red_1": FIRE})
    states = []
    for _ in range(8):
        m.step({"red_1": IDLE})
        states.append(m.policies["blue_0"].state)
    assert states[0] == "clearer:check"
    pos = m.perception("blue_0").pos
    assert yaw_error(m, math.atan2(8.0 - pos[1], 6.2 - pos[0])) < 0.45


def test_the_last_degrees_of_aim_are_strafed_standing_and_the_shot_taken_crouched():
    # An idle red 8 m east in room f0_s0, 1.3 m to the side: once the clearer has turned to it in
    # whole steps, about 5 degrees of aim are left, under half a turn step, so strafing takes
    # them. Crouched it strafes at 1.0 m/s: the clearer before this change hit on the fifth
    # step. Standing, at 1.5 m/s, it is on after one and hits crouched on the second.
    m = staged("idle")
    for _ in range(2):  # the second time the clearer acts on the staged positions
        m.combat.respawn(m.sim, 0, (1.5, 3.4, 0.0), 0.0)
        m.combat.respawn(m.sim, 1, (9.5, 4.7, 0.0), math.pi)
        m.step({})
    stances, settled = [], None
    for i in range(30):
        shots = m.combat.counters[0].shots_fired
        yaw = m.perception("blue_0").yaw
        m.step({})
        p = m.perception("blue_0")
        if settled is None and p.enemies_in_view and abs(p.yaw - yaw) < 1e-3:
            settled = i  # no turn this step: the strafing has begun
        if settled is not None:
            stances.append((p.crouched, m.combat.counters[0].shots_fired > shots))
        if m.combat.counters[0].hits:
            break
    assert m.combat.counters[0].hits > 0 and settled is not None
    assert not stances[0][0], "strafes standing while the aim is far off"
    assert stances[-1] == (True, True), "crouched for the shot that hit"
    assert len(stances) <= 3, stances
