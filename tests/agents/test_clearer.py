"""Tests of the FSM clearer: it sweeps every room, fights defenders, and keeps to its body."""

from __future__ import annotations

import collections
import math
import tomllib

import pytest

from hpsp.platform.env.match import Match
from hpsp.platform.env.scenario import load_scenario, scenario_from_dict
from hpsp.platform.world import body as B
from hpsp.platform.world.tables import asset_path
from hpsp.training.evaluation import run_episodes


def empty_building(layout_seed: int) -> Match:
    """The building-clearance building (4 floors, 32 rooms) with the clearer and nobody else."""
    raw = tomllib.loads(asset_path("scenarios/building-clearance.toml").read_text())
    raw["slots"] = [
        {"name": "blue_0", "team": "blue", "policy": "fsm-clearer", "spawn": "entrance"}
    ]
    raw["layout_seed"] = layout_seed
    return Match(scenario_from_dict(raw, render=False, audio=False))


@pytest.mark.slow
def test_the_clearer_visits_every_room_of_an_empty_building_in_time():
    times = []
    for seed in range(10):
        m = empty_building(seed)
        m.reset(seed)
        total = m.metrics("blue_0")["rooms_total"]
        while not m.done and len(m.rooms.cleared) < total:
            m.step({})
        assert len(m.rooms.cleared) == total == 32, (seed, m.rooms.cleared)
        assert m.sim.time_s < m.scenario.time_limit_s
        times.append(m.sim.time_s)
    print("time to visit all 32 rooms (s):", [round(t, 1) for t in times])


def test_an_empty_magazine_out_of_a_fight_is_reloaded_where_the_clearer_is():
    # Its own magazine empties only in fights, which reload; a student it labels in imitation
    # empties one anywhere, and the label there must be the reload, not walking on dry.
    m = empty_building(0)
    m.reset(0)
    for _ in range(20):
        m.step({})
    clearer = m.policies["blue_0"]
    assert clearer.state in ("clearer:sweep", "clearer:peek", "clearer:enter"), clearer.state
    weapon = m.combat.weapon(0)
    weapon.magazine = 0
    states = []
    for _ in range(60):
        m.step({})
        states.append(clearer.state)
        if weapon.magazine == weapon.spec.magazine_size:
            break
    assert states[0] == "clearer:reload", states[:5]
    assert weapon.magazine == weapon.spec.magazine_size, f"not reloaded: {states}"


def test_the_clearer_engages_an_enemy_in_view():
    m = empty_building(0)
    raw_slots = [
        {"name": "blue_0", "team": "blue", "policy": "fsm-clearer", "spawn": "entrance"},
        {"name": "red_0", "team": "red", "policy": "idle", "spawn": "f0_s0"},
    ]
    raw = tomllib.loads(asset_path("scenarios/building-clearance.toml").read_text())
    raw["slots"] = raw_slots
    m = Match(scenario_from_dict(raw, render=False, audio=False))
    m.reset(1)
    m.combat.respawn(m.sim, 0, (3.0, 3.4, 0.0), 0.2)
    m.combat.respawn(m.sim, 1, (8.0, 3.4, 0.0), math.pi)
    states = []
    for _ in range(40):
        m.step({})
        states.append(m.policies["blue_0"].state)
        if m.done:
            break
    assert states[0] == "clearer:engage"
    assert m.combat.counters[0].hits > 0 and m.combat.health[1] < 100.0


def test_the_clearer_looks_into_a_room_crouched_with_its_aim_on_the_defender_first():
    # A normal defender at its post in the middle of room f0_s1 (x 10.3-15.7, y 0.3-6.5),
    # facing its doorway (x 11.7, y 6.6); the clearer comes along the corridor from the west
    # with every other room already cleared. It must see the defender for the first time from
    # its peek point outside the doorway: crouched, more than 4 m away (where the defender's
    # level aim passes over a crouched head) and with the aim within half a turn step (no turn
    # needed), and win the fight without being hit.
    raw = tomllib.loads(asset_path("scenarios/building-clearance.toml").read_text())
    raw["slots"] = [
        {"name": "blue_0", "team": "blue", "policy": "fsm-clearer", "spawn": "entrance"},
        {"name": "red_0", "team": "red", "policy": "fsm-defender:normal", "spawn": "f0_s0"},
    ]
    m = Match(scenario_from_dict(raw, render=False, audio=False))
    m.reset(1)
    m.combat.respawn(m.sim, 1, (12.98, 3.4, 0.0), math.atan2(6.6 - 3.4, 11.71 - 12.98))
    m.combat.respawn(m.sim, 0, (7.5, 8.0, 0.0), 0.0)
    m.step({})
    clearer = m.policies["blue_0"].behaviour
    clearer.visited = {r.name for r in clearer.rooms} - {"f0_s1"}
    clearer.target_room = ""
    clearer.machine.go("sweep", m.perception("blue_0"))
    for _ in range(60):
        if m.visibility()[0, 1] >= 0:
            break
        m.step({})
    p = m.perception("blue_0")
    assert m.policies["blue_0"].state == "clearer:peek"
    assert p.crouched and len(p.enemies_in_view) == 1
    seen = p.enemies_in_view[0]
    assert seen.distance_m > 4.0 and abs(seen.azimuth_rad) < B.TURN_RATE_RADPS * m.step_s / 2
    for _ in range(40):
        if m.done:
            break
        m.step({})
    assert m.outcome == "success" and m.combat.health[0] == 100.0


@pytest.mark.slow
def test_fifty_episodes_against_normal_defenders_both_sides_score_and_outcomes_vary():
    s = load_scenario(
        "building-clearance",
        render=False,
        audio=False,
        policies={"blue_0": "fsm-clearer", "red": "fsm-defender:normal"},
    )
    episodes = run_episodes(s, 50, seed=0, workers=2)
    blue_kills = [e.slots["blue_0"]["kills"] for e in episodes]
    red_kills = [sum(v["kills"] for k, v in e.slots.items() if k != "blue_0") for e in episodes]
    red_shots = sum(v["shots"] for e in episodes for k, v in e.slots.items() if k != "blue_0")
    assert sum(blue_kills) > 0 and sum(red_kills) > 0 and red_shots > 0
    assert len(set(blue_kills)) >= 3
    assert len({round(e.task_time_s, 1) for e in episodes}) >= 25
    outcomes = collections.Counter(e.outcome for e in episodes)
    print("clearer kills per episode:", collections.Counter(blue_kills), "outcomes:", outcomes)
    assert outcomes["success"] >= 1 and outcomes["failure"] >= 1, "outcomes vary with the seed"


def test_fsm_agents_keep_to_the_limits_of_their_bodies():
    s = load_scenario(
        "building-clearance",
        render=False,
        audio=False,
        time_limit_s=40.0,
        policies={"blue_0": "fsm", "red": "fsm:hard"},
    )
    m = Match(s)
    m.reset(2)
    n = len(m.slot_names)
    max_step_m = B.RUN_SPEED_MPS * m.step_s * 1.15
    max_turn_rad = B.TURN_RATE_RADPS * m.step_s * 1.05 + 0.02
    moved = 0.0
    before = [m.perception(x) for x in m.slot_names]
    while not m.done:
        m.step({})
        after = [m.perception(x) for x in m.slot_names]
        for i in range(n):
            if not (before[i].alive and after[i].alive):
                continue
            step = math.dist(before[i].pos[:2], after[i].pos[:2])
            moved += step
            assert step <= max_step_m, (m.slot_names[i], step)
            turn = abs(math.remainder(after[i].yaw - before[i].yaw, math.tau))
            assert turn <= max_turn_rad, (m.slot_names[i], turn)
        before = after
    assert moved > 20.0  # they did move
