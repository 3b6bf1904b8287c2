"""Tests of the Combat system: zone damage, armour, cycle and reload to the tick, death, score."""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from hpsp.platform.sim import AgentCommand, Simulation
from hpsp.platform.sim.combat import Combat, CombatConfig
from hpsp.platform.sim.weapons import default_weapons
from hpsp.platform.world.body import AgentSpec
from hpsp.platform.world.compile import TICK_S, compile_plan
from hpsp.platform.world.plan import Plan, Surface

RIFLE = default_weapons()["rifle"]
# Aimed shots land where aimed: the test rifle has no spread.
STEADY = dict(default_weapons()) | {"rifle": dataclasses.replace(RIFLE, base_spread_deg=0.0)}

HEAD, TORSO, LEGS = (10.0, 0.0, 1.62), (10.0, 0.0, 1.2), (10.0, 0.0, 0.5)


def make_sim(*agents, surfaces=(), config=None, seed=1, weapons=STEADY):
    ground = Surface("ground", "ground", (20.0, 0.0, -0.1), (25.0, 10.0, 0.1), "concrete", 0)
    plan = Plan(
        kind="arena",
        seed=0,
        params={},
        floor_height=3.0,
        floors=1,
        bounds=(-5.0, -10.0, 45.0, 10.0),
        surfaces=[ground, *surfaces],
    )
    world = compile_plan(plan, [AgentSpec(n, p, yaw) for n, p, yaw in agents])
    combat = Combat(world, config, seed=seed, weapons=weapons)
    return Simulation(world, [combat]), combat


def duel(**kw):
    """Shooter 0 at the origin facing +x; target 1 at 10 m facing it."""
    return make_sim(("a", (0.0, 0.0, 0.0), 0.0), ("b", (10.0, 0.0, 0.0), math.pi), **kw)


def aim(sim, agent, point):
    """Turns and pitches an agent's head so that its sight line passes through ``point``."""
    a, d = sim.world.agents[agent], sim.data
    q = a.qpos
    d.qpos[q["yaw"]] = math.atan2(point[1] - d.qpos[q["y"]], point[0] - d.qpos[q["x"]])
    for _ in range(3):
        mujoco.mj_forward(sim.model, d)
        eye = d.cam_xpos[a.camera_id]
        d.qpos[q["pitch"]] = math.atan2(
            point[2] - eye[2], math.hypot(point[0] - eye[0], point[1] - eye[1])
        )
    sim.locomotion.pitch_target[agent] = d.qpos[q["pitch"]]
    mujoco.mj_forward(sim.model, d)


def commands(sim, **by_agent):
    """One tick's commands: ``a=AgentCommand(...)`` by agent name, None for the rest."""
    return [by_agent.get(a.name) for a in sim.world.agents]


def shoot(sim, shooter="a", ticks=4):
    """Pulls the trigger once and lets the round fly; returns the events."""
    events = []
    for t in range(ticks):
        sim.step(commands(sim, **({shooter: AgentCommand(attack=True)} if t == 0 else {})))
        events += sim.events.tick_events
    return events


def kinds(events, *wanted):
    return [e for e in events if e.kind in wanted]


def test_head_hit_does_more_than_torso_more_than_legs_at_10m():
    dealt = {}
    for zone, point in (("head", HEAD), ("torso", TORSO), ("legs", LEGS)):
        sim, _combat = duel()
        aim(sim, 0, point)
        hits = kinds(shoot(sim), "hit")
        assert [(h.source, h.target, h.zone) for h in hits] == [(0, 1, zone)]
        dealt[zone] = hits[0].amount
    assert dealt["head"] > dealt["torso"] > dealt["legs"] > 0
    assert dealt["head"] == 100.0  # a rifle round to the head kills outright
    # The torso and legs take the zone's share of the energy left after 9.8 m of air.
    energy_j = RIFLE.muzzle_energy_j * math.exp(-2 * RIFLE.drag_per_m * 9.8)
    assert dealt["torso"] == pytest.approx(RIFLE.damage("torso", energy_j), rel=2e-3)
    assert dealt["legs"] == pytest.approx(RIFLE.damage("legs", energy_j), rel=2e-3)


def test_head_shot_kills_and_credits_the_shooter():
    sim, combat = duel()
    aim(sim, 0, HEAD)
    events = shoot(sim)
    assert [(e.kind, e.source, e.target) for e in kinds(events, "kill", "death")] == [
        ("kill", 0, 1),
        ("death", 0, 1),
    ]
    assert not sim.alive[1] and combat.health[1] == 0.0
    c0, c1 = combat.counters[0], combat.counters[1]
    assert (c0.shots_fired, c0.hits, c0.kills, c0.damage_dealt) == (1, 1, 1, 100.0)
    assert (c1.deaths, c1.damage_taken) == (1, 100.0)
    assert c0.ammo_left == RIFLE.magazine_size + RIFLE.reserve_ammo - 1


def test_armour_absorbs_a_share_and_wears_down():
    bare_sim, _bare = duel()
    aim(bare_sim, 0, TORSO)
    full = kinds(shoot(bare_sim), "hit")[0].amount
    cfg = CombatConfig(start_armour=20.0)
    sim, combat = duel(config=cfg)
    aim(sim, 0, TORSO)
    first = kinds(shoot(sim), "hit")[0].amount
    assert first == pytest.approx(full * (1 - cfg.armour_absorption))
    assert combat.armour[1] == pytest.approx(20.0 - full * cfg.armour_absorption)
    left = combat.armour[1]
    second = kinds(shoot(sim), "hit")[0].amount
    # Only what armour is left is absorbed; then it is gone.
    assert second == pytest.approx(full - left, rel=1e-3)
    assert combat.armour[1] == 0.0
    assert kinds(shoot(sim), "hit")[0].amount == pytest.approx(full, rel=1e-3)


def test_rate_of_fire_magazine_and_reload_match_the_table_to_the_tick():
    sim, combat = make_sim(("a", (0.0, 0.0, 0.0), 0.0))
    fire = [AgentCommand(attack=True)]
    shot_ticks, clicks = [], []
    for _ in range(90):
        sim.step(fire)
        shot_ticks += [e.tick for e in kinds(sim.events.tick_events, "shot")]
        clicks += [e.tick for e in kinds(sim.events.tick_events, "empty_click")]
    interval = RIFLE.shot_interval_s / TICK_S
    assert shot_ticks == [math.ceil(k * interval - 1e-9) for k in range(RIFLE.magazine_size)]
    # One click, on the tick the 31st round was due; none after while the trigger stays held.
    assert clicks == [math.ceil(RIFLE.magazine_size * interval - 1e-9)]
    w = combat.weapon(0)
    assert (w.magazine, w.reserve) == (0, RIFLE.reserve_ammo)
    assert combat.counters[0].shots_fired == RIFLE.magazine_size
    sim.step([AgentCommand()])  # let go of the trigger, pull it again: one more click
    sim.step(fire)
    assert [e.kind for e in sim.events.tick_events] == ["empty_click"]

    sim.step([AgentCommand(reload=True)])
    start = kinds(sim.events.tick_events, "reload_start")[0].tick
    end = None
    while end is None:
        sim.step(fire)
        ends = kinds(sim.events.tick_events, "reload_end")
        end = ends[0].tick if ends else None
        if end is None:  # the trigger does nothing while reloading
            assert not kinds(sim.events.tick_events, "shot", "empty_click")
            assert w.magazine == 0
    assert end - start == math.ceil(RIFLE.reload_time_s / TICK_S)  # 2.5 s = 88 ticks
    # The held trigger fires on the tick the magazine goes in.
    assert [e.kind for e in sim.events.tick_events] == ["reload_end", "shot"]
    assert (w.magazine, w.reserve) == (RIFLE.magazine_size - 1, RIFLE.reserve_ammo - 30)
    assert combat.counters[0].ammo_left == RIFLE.reserve_ammo - 1


def test_dead_agent_cannot_fire_and_stops_blocking_rounds_and_bodies():
    backstop = Surface("backstop", "wall", (14.0, 0.0, 1.5), (0.5, 3.0, 1.5), "concrete", 0)
    sim, combat = duel(surfaces=[backstop])
    combat.kill(sim, 1)
    assert not sim.alive[1]
    b = sim.world.agents[1]
    assert all(
        sim.model.geom_contype[g] == 0 and sim.model.geom_conaffinity[g] == 0
        for g in b.collider_geoms
    )
    for _ in range(10):
        sim.step(commands(sim, b=AgentCommand(attack=True)))
        assert not kinds(sim.events.tick_events, "shot", "empty_click")
    assert combat.counters[1].shots_fired == 0
    aim(sim, 0, TORSO)
    events = shoot(sim)
    assert not kinds(events, "hit")
    assert [e.material for e in kinds(events, "impact")] == ["concrete"]  # the backstop
    assert kinds(events, "impact")[0].pos[0] == pytest.approx(13.5)


def test_death_interrupts_a_reload():
    sim, combat = duel()
    w = combat.weapon(1)
    w.magazine = 3
    sim.step(commands(sim, b=AgentCommand(reload=True)))
    assert w.reloading
    aim(sim, 0, HEAD)
    events = shoot(sim, ticks=100)
    assert not kinds(events, "reload_end") and not w.reloading
    assert (w.magazine, w.reserve) == (3, RIFLE.reserve_ammo)


def test_kill_is_credited_to_the_round_that_dealt_the_fatal_damage():
    sim, combat = make_sim(
        ("a", (0.0, 0.0, 0.0), 0.0),
        ("b", (10.0, 0.0, 0.0), math.pi),
        ("c", (10.0, 10.0, 0.0), -math.pi / 2),
    )
    aim(sim, 0, TORSO)
    aim(sim, 2, TORSO)
    shoot(sim, "a")
    shoot(sim, "a")
    assert sim.alive[1] and combat.health[1] < 40.0
    aim(sim, 2, (10.0, 0.0, 1.62))
    events = shoot(sim, "c")
    assert [(e.source, e.target) for e in kinds(events, "kill")] == [(2, 1)]
    assert combat.counters[2].kills == 1 and combat.counters[0].kills == 0
    assert combat.counters[0].hits == 2 and combat.counters[2].hits == 1
    total = combat.counters[0].damage_dealt + combat.counters[2].damage_dealt
    assert total == pytest.approx(100.0) == combat.counters[1].damage_taken


@pytest.mark.parametrize("friendly_fire", [False, True])
def test_friendly_fire_is_configurable_and_counted_apart(friendly_fire):
    sim, combat = duel(config=CombatConfig(teams=(0, 0), friendly_fire=friendly_fire))
    aim(sim, 0, TORSO)
    hits = kinds(shoot(sim), "hit")
    assert len(hits) == 1  # the team-mate's body stops the round either way
    c = combat.counters[0]
    assert (c.hits, c.damage_dealt, c.friendly_hits) == (0, 0.0, 1)
    if friendly_fire:
        assert c.friendly_damage == hits[0].amount > 0 and combat.health[1] < 100.0
    else:
        assert c.friendly_damage == 0.0 and combat.health[1] == 100.0
    aim(sim, 0, HEAD)
    shoot(sim)
    assert (c.kills, c.friendly_kills) == (0, 1 if friendly_fire else 0)


def test_scenario_decides_respawn_after_delay_with_callbacks():
    sim, combat = duel(config=CombatConfig(respawn_delay_s=1.0))
    deaths = []
    combat.on_death.append(lambda s, victim, killer: deaths.append((victim, killer)))
    sim.step([AgentCommand(forward=1.0), None])
    aim(sim, 0, HEAD)
    shoot(sim, ticks=1)
    died = sim.tick - 1
    assert deaths == [(1, 0)] and not sim.alive[1]
    while not sim.alive[1]:
        sim.step()
    assert sim.tick - died == math.ceil(1.0 / TICK_S)  # back for the tick 1 s after death
    assert combat.health[1] == 100.0 and combat.weapon(1).ammo_left == 120
    b = sim.world.agents[1]
    assert all(sim.model.geom_contype[g] != 0 for g in b.collider_geoms)
    assert sim.data.qpos[b.qpos["x"]] == pytest.approx(10.0, abs=1e-3)
    aim(sim, 0, TORSO)
    assert kinds(shoot(sim), "hit")  # it blocks rounds again


def test_stays_dead_without_respawn_and_a_new_episode_restores_everyone():
    sim, combat = duel()
    combat.kill(sim, 1, killer=0)
    for _ in range(40):
        sim.step()
    assert not sim.alive[1]
    sim.reset()
    assert sim.alive.all() and combat.health[1] == 100.0 and combat.counters[0].kills == 0
    assert all(sim.model.geom_contype[g] != 0 for g in sim.world.agents[1].collider_geoms)


def shown_geoms(sim, agent):
    """World positions of what an agent's body shows: legs, torso, head, weapon."""
    m = sim.model
    root = m.body_rootid[m.geom_bodyid]
    mine = (root == sim.world.agents[agent].body_id) & np.isin(m.geom_group, (1, 2))
    return sim.data.geom_xpos[np.flatnonzero(mine)].copy()


def test_a_killed_body_falls_away_from_its_killer_and_stands_again_when_it_comes_back():
    """Dead is seen: a killed body lies on the floor, not standing as it stood alive."""
    sim, combat = duel(config=CombatConfig(respawn_delay_s=1.0))
    sim.step()
    standing = shown_geoms(sim, 1)
    assert standing[:, 2].max() > 1.5, "the head, standing"
    aim(sim, 0, HEAD)
    shoot(sim, ticks=1)
    assert not sim.alive[1]
    for _ in range(5):
        sim.step()
        lying = shown_geoms(sim, 1)
        assert lying[:, 2].max() < 0.5 and lying[:, 2].min() > 0.0, "on the floor, not in it"
    # Away from the shooter at the origin: along +x from the feet at x = 10, the head farthest.
    assert lying[:, 0].min() > 9.9 and lying[:, 0].max() > 11.3
    assert abs(lying[:, 1]).max() < 0.5
    while not sim.alive[1]:
        sim.step()
    sim.step()
    np.testing.assert_allclose(shown_geoms(sim, 1)[:, 2], standing[:, 2], atol=0.05)
    combat.kill(sim, 1)  # and a new episode stands everyone up
    sim.step()
    assert shown_geoms(sim, 1)[:, 2].max() < 0.5
    sim.reset()
    sim.step()
    assert shown_geoms(sim, 1)[:, 2].max() > 1.5


def test_zoom_narrows_the_field_of_view():
    sim, _combat = make_sim(("a", (0.0, 0.0, 0.0), 0.0))
    cam = sim.world.agents[0].camera_id
    assert sim.model.cam_fovy[cam] == 75.0
    sim.step([AgentCommand(zoom=True)])
    assert sim.model.cam_fovy[cam] == RIFLE.zoom_fovy_deg
    sim.step([AgentCommand()])
    assert sim.model.cam_fovy[cam] == 75.0


def test_second_weapon_from_the_same_table():
    cfg = CombatConfig(loadout=("rifle", "pistol"))
    sim, combat = duel(config=cfg, weapons=None)
    combat.select_weapon(0, "pistol")
    aim(sim, 0, TORSO)
    events = shoot(sim)
    assert [e.weapon for e in kinds(events, "shot", "hit")] == ["pistol", "pistol"]
    assert combat.weapon(0).magazine == default_weapons()["pistol"].magazine_size - 1
    with pytest.raises(ValueError, match="not in the loadout"):
        combat.select_weapon(0, "shotgun")
    with pytest.raises(ValueError, match="unknown weapon 'shotgun'"):
        Combat(sim.world, CombatConfig(loadout=("shotgun",)))


def test_bad_config_is_an_error_naming_the_field():
    with pytest.raises(ValueError, match="armour_absorption"):
        CombatConfig(armour_absorption=1.5)
    with pytest.raises(ValueError, match="start_armour"):
        CombatConfig(start_armour=150.0)


def script(tick):
    """A fixed run-and-gun script: strafe and turn while firing bursts through a pane."""
    return AgentCommand(
        forward=1.0 if tick % 40 < 20 else -1.0,
        strafe=0.5,
        turn=0.2,
        attack=tick % 7 < 4,
        reload=tick == 60,
    )


def run_script(seed):
    pane = Surface("pane", "pane", (5.0, 0.0, 1.5), (0.01, 3.0, 1.5), "glass", 0)
    sim, _ = duel(surfaces=[pane], seed=seed, weapons=None)
    for t in range(90):
        sim.step([script(t), AgentCommand(turn=-0.3, attack=t % 5 == 0)])
    return sim.events.history


def test_same_seed_and_actions_give_identical_events():
    first, second = run_script(seed=7), run_script(seed=7)
    assert len(kinds(first, "shot")) > 20 and kinds(first, "impact")
    assert first == second
    assert run_script(seed=8) != first


def test_a_barrel_poking_through_a_wall_does_not_shoot_through_it():
    """Standing against a wall, the muzzle (66 cm ahead of the eyes) is past the wall's far face:
    the round must still meet the wall."""
    wall = Surface("wall", "wall", (0.4, 0.0, 1.5), (0.1, 3.0, 1.5), "concrete", 0)
    sim, combat = duel(surfaces=[wall])
    aim(sim, 0, TORSO)
    muzzle = sim.data.site_xpos[sim.world.agents[0].muzzle_site_id]
    assert muzzle[0] > 0.5  # beyond the wall
    events = shoot(sim)
    assert [e.material for e in kinds(events, "impact")] == ["concrete"]
    assert not kinds(events, "hit") and combat.health[1] == 100.0


def test_a_weapon_tables_own_range_bounds_its_rounds():
    short = dict(STEADY) | {"rifle": dataclasses.replace(STEADY["rifle"], max_range_m=200.0)}
    sim, combat = make_sim(("a", (0.0, 0.0, 0.0), 0.0), weapons=short)
    sim.reset()
    sim.step([AgentCommand(attack=True)])
    b = combat.ballistics
    assert b.count == 1 and b.range_m[0] == 200.0
