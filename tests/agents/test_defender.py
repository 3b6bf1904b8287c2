"""Teleport tests of the FSM defender in the one-storey building: strike, investigate, evade,
sight through glass but not concrete, and no reaction to an enemy it cannot perceive."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hpsp.platform.env.match import Match
from hpsp.platform.env.scenario import scenario_from_dict
from hpsp.platform.env.spaces import action_from_names

IDLE = action_from_names()
FIRE = action_from_names(weapon="attack")
# Room f0_s0 of building seed 0 spans x 0.3-10.2, y 0.3-6.5; its south wall (y = 0.15) is
# concrete but for a glass window at x = 8.32-9.52; room f0_s1 is east of it (x >= 10.3).
WINDOW_X = 8.921


def match(defender: str = "fsm-defender", blue: str = "learned") -> Match:
    raw = {
        "name": "defender-test",
        "world": "building",
        "layout_seed": 0,
        "time_limit_s": 120.0,
        "goal": "none",
        "world_params": {"floors": 1},
        "observation": {"render": False, "audio": False},
        "slots": [
            {"name": "blue_0", "team": "blue", "policy": blue, "spawn": "entrance"},
            {"name": "red_0", "team": "red", "policy": defender, "spawn": "f0_s0"},
        ],
    }
    m = Match(scenario_from_dict(raw))
    m.reset(3)
    return m


def place(m: Match, slot: str, x: float, y: float, yaw: float) -> None:
    m.combat.respawn(m.sim, m.index[slot], (x, y, 0.0), yaw)


def facing(a: tuple[float, float], b: tuple[float, float]) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


def run(m: Match, steps: int, blue=IDLE) -> list[str]:
    states = []
    for _ in range(steps):
        m.step({"blue_0": blue} if "blue_0" in m.learned else {})
        states.append(m.policies["red_0"].state)
    return states


def test_an_enemy_in_view_makes_the_defender_strike_and_hit_it():
    m = match()
    place(m, "red_0", 3.0, 3.4, 0.3)  # not quite facing the enemy: it has to turn
    place(m, "blue_0", 8.0, 3.4, math.pi)
    states = run(m, 30)
    assert states[0] == "defender:strike"
    red, blue = m.index["red_0"], m.index["blue_0"]
    assert m.combat.counters[red].shots_fired > 0
    assert m.combat.counters[red].hits > 0 and m.combat.health[blue] < 100.0


def test_the_defender_waits_its_reaction_time_before_firing():
    m = match("fsm-defender:easy")  # 0.7 s
    place(m, "red_0", 3.0, 3.4, 0.0)
    place(m, "blue_0", 8.0, 3.4, math.pi)
    red = m.index["red_0"]
    fired_at = None
    for k in range(20):
        m.step({"blue_0": IDLE})
        if m.combat.counters[red].shots_fired and fired_at is None:
            fired_at = k * m.step_s
    assert fired_at is not None and fired_at >= 0.7 - m.step_s


def test_a_gunshot_behind_a_wall_makes_the_defender_investigate_it():
    m = match()
    place(m, "red_0", 5.0, 3.4, math.pi)  # in f0_s0 looking west
    place(m, "blue_0", 13.0, 3.4, 0.0)  # in f0_s1, behind the concrete partition, facing east
    run(m, 3)
    red = m.index["red_0"]
    assert m.policies["red_0"].state == "defender:guard"
    assert not m.perception("red_0").seen
    states = run(m, 1, blue=FIRE)
    heard = [h for h in m.perception("red_0").heard if h.kind == "shot"]
    states += run(m, 40)
    assert "defender:investigate" in states
    assert heard == [] or all(not h.own for h in heard)
    # It walked off its post towards the shot (east), along the navigation graph.
    x = m.perception("red_0").pos[0]
    assert x > 6.5, x
    assert m.combat.counters[red].shots_fired == 0


def test_low_health_makes_the_defender_break_line_of_sight():
    m = match()
    place(m, "red_0", 4.0, 3.4, 0.0)
    place(m, "blue_0", 8.5, 3.4, math.pi)
    run(m, 1)
    red, blue = m.index["red_0"], m.index["blue_0"]
    m.combat.health[blue] = 1e6  # the test's target must outlast the defender's parting shots
    m.combat.health[red] = 30.0  # as if just hit hard
    states = run(m, 35)
    assert states[0] == "defender:evade"
    assert "defender:cover" in states
    p = m.perception("red_0")
    assert math.dist(p.pos[:2], (4.0, 3.4)) > 1.5
    assert not any(s.index == blue for s in p.seen)
    assert not m.sight.visible(m.sim.data, blue, [red])


@pytest.mark.parametrize(("x", "seen"), [(WINDOW_X, True), (5.5, False)])
def test_an_enemy_behind_glass_is_seen_behind_concrete_it_is_not(x, seen):
    m = match()
    place(m, "red_0", x, 2.0, -math.pi / 2)  # facing the south wall from inside
    place(m, "blue_0", x, -2.0, math.pi / 2)  # outside, facing it
    states = run(m, 1)
    p = m.perception("red_0")
    assert bool(p.enemies_in_view) == seen
    assert states[0] == ("defender:strike" if seen else "defender:guard")


class Recorder:
    """Passes a policy's actions through and keeps them."""

    def __init__(self, policy):
        self.policy, self.reads, self.actions = policy, policy.reads, []

    def reset(self, seed=None):
        self.policy.reset(seed)

    def act(self, p):
        self.actions.append(self.policy.act(p))
        return self.actions[-1]


def test_the_defender_does_not_react_to_an_enemy_it_cannot_perceive():
    def actions(enemy_xy: tuple[float, float]) -> tuple[list[np.ndarray], list[str]]:
        m = match()
        m.policies["red_0"] = rec = Recorder(m.policies["red_0"])
        place(m, "red_0", 5.5, 1.5, -math.pi / 2)
        place(m, "blue_0", *enemy_xy, math.pi / 2)
        states = []
        for _ in range(80):
            assert not m.perception("red_0").enemies_in_view
            m.step({"blue_0": IDLE})
            states.append(rec.policy.state)
        return rec.actions, states

    hidden, hidden_states = actions((5.5, -1.0))  # 2.5 m away, behind concrete, silent
    away, _ = actions((32.0, 10.0))  # far outside, out of sight
    assert set(hidden_states) == {"defender:guard"}
    assert len(hidden) == 80
    assert all((a == b).all() for a, b in zip(hidden, away, strict=True))


def test_a_crouched_enemy_at_range_makes_the_defender_drop_to_its_level_and_hit_it():
    m = match()
    place(m, "red_0", 1.5, 3.4, 0.0)
    place(m, "blue_0", 9.5, 3.4, math.pi)  # 8 m away, crouched: below a level sight line
    crouch = action_from_names(stance="crouch")
    crouched_red = []
    for _ in range(40):
        m.step({"blue_0": crouch})
        crouched_red.append(m.perception("red_0").crouched)
    red, blue = m.index["red_0"], m.index["blue_0"]
    assert any(crouched_red), "a look step is too coarse: it crouches to aim low"
    assert m.combat.counters[red].hits > 0 and m.combat.health[blue] < 100.0
