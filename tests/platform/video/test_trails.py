"""Trails of an episode on the floor plans: each life's path and where each kill happened."""

from __future__ import annotations

import math

import numpy as np

from hpsp.platform.env.match import Match
from hpsp.platform.env.scenario import load_scenario
from hpsp.platform.env.spaces import action_from_names
from hpsp.platform.video.topdown import plan_px, static_plan, team_rgb
from hpsp.platform.video.trails import TrackRecorder, trail_images
from hpsp.platform.world.export import floor_plan_image

FIRE = action_from_names(weapon="attack")
IDLE = action_from_names()
SCENARIO = """
name = "trails-test"
world = "range"
time_limit_s = 3.0
goal = "none"
weapons = ["rifle"]
[world_params]
length = 16.0
width = 10.0
targets = 1
[observation]
render = false
audio = false
[[slots]]
name = "me"
team = "blue"
policy = "idle"
[[slots]]
name = "gun"
team = "red"
policy = "learned"
"""


def place(m: Match, slot: str, x: float, y: float, yaw: float) -> None:
    m.combat.respawn(m.sim, m.index[slot], (x, y, 0.0), yaw)


def test_a_kill_is_kept_where_the_victim_fell_and_each_path_where_its_body_went(tmp_path):
    path = tmp_path / "trails-test.toml"
    path.write_text(SCENARIO)
    m = Match(load_scenario(path))
    rec = TrackRecorder(m)
    m.reset(seed=0)
    place(m, "me", 8.0, 5.0, 0.0)
    place(m, "gun", 4.0, 5.0, 0.0)  # 4 m behind 'me', aiming at its back
    while not m.done:
        m.step({"gun": FIRE if m.sim.alive[0] else IDLE})
    tracks = rec.tracks
    assert m.metrics("me")["deaths"] == 1
    ((x, y, floor, victim, killer),) = tracks.deaths
    assert (victim, killer, floor) == (0, 1, 0)
    assert math.dist((x, y), (8.0, 5.0)) < 0.2
    me_lives, gun_lives = tracks.paths
    assert len(me_lives) == 1 and math.dist(me_lives[0][-1][:2], (8.0, 5.0)) < 0.2
    assert len(gun_lives[0]) == m.steps + 1  # a point at the start and after every step
    # 'me' died in the first step: its path goes from its spawn to where it fell.
    assert len(me_lives[0]) == 2
    assert math.dist(gun_lives[0][-1][:2], (4.0, 5.0)) < 0.2

    (image,) = trail_images(m.plan, tracks, m.team_ids, m.slot_names).values()
    plain = floor_plan_image(static_plan(m.plan, doors=True), 0)
    u, v = (round(c) for c in plan_px(m.plan, x, y))
    r, g, b = team_rgb(0)
    near = image[v - 6 : v + 7, u - 6 : u + 7].astype(int)
    cross = (np.abs(near - np.array((b, g, r))) < 40).all(axis=2).sum()
    before = (np.abs(plain[v - 6 : v + 7, u - 6 : u + 7] - np.array((b, g, r))) < 40).all(axis=2)
    assert cross > 15 and before.sum() == 0  # a blue cross where 'me' fell, drawn by the trails
