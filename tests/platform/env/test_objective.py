"""The objective feature: the route to the nearest room not yet cleared, in a generated building."""

import itertools
import math

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

from hpsp.platform.env.dm import HpspDmEnv
from hpsp.platform.env.gym_env import HpspEnv
from hpsp.platform.env.match import Match
from hpsp.platform.env.objective import Objective
from hpsp.platform.env.parallel import parallel_env
from hpsp.platform.env.rooms import RoomTracker
from hpsp.platform.env.scenario import ScenarioError, load_scenario
from hpsp.platform.env.spaces import OBJECTIVE_NAMES, action_from_names
from hpsp.platform.world.plan import open_ground

IDLE = action_from_names()
K = {name: k for k, name in enumerate(OBJECTIVE_NAMES)}

# Two storeys of four rooms, one fixed layout, the learner at the entrance and nobody else.
BUILDING = """
name = "objective-building"
world = "building"
layout_seed = 3
time_limit_s = 60.0
[world_params]
floors = 2
rooms_per_floor = 4
footprint = [16.0, 12.0]
[observation]
render = false
audio = false
objective = {objective}
[[slots]]
name = "blue_0"
team = "blue"
policy = "learned"
spawn = "entrance"
"""


@pytest.fixture
def scenario_file(tmp_path):
    def write(objective: bool = True, extra: str = ""):
        path = tmp_path / f"objective-{objective}.toml"
        path.write_text(BUILDING.format(objective=str(objective).lower()) + extra)
        return path

    return write


@pytest.fixture
def match(scenario_file):
    m = Match(load_scenario(scenario_file()))
    m.reset(seed=0)
    yield m
    m.close()


def stand(m: Match, pos, yaw: float = 0.0) -> np.ndarray:
    """Puts the learner at ``pos`` facing ``yaw``, lets a step pass, returns its objective."""
    m.combat.respawn(m.sim, 0, pos, yaw)
    obs, *_ = m.step({"blue_0": IDLE})
    return obs["blue_0"]["objective"]


def nearest_room(m: Match, start: str) -> str:
    dist = m.plan.nav.distances(start)
    rooms = [r.name for r in m.rooms.rooms if r.name not in m.rooms.cleared]
    return min(rooms, key=lambda r: (dist[r], r))


def path_length(m: Match, path: list[str]) -> float:
    nodes = m.plan.nav.nodes
    return sum(math.dist(nodes[a].pos, nodes[b].pos) for a, b in itertools.pairwise(path))


def test_at_the_entrance_the_bearing_points_along_the_first_edge_to_the_nearest_room(match):
    nodes = match.plan.nav.nodes
    target = nearest_room(match, "entrance")
    path = match.plan.nav.shortest_path("entrance", target)
    yaw = 0.7  # facing away from the building's door: the bearing is from the heading
    v = stand(match, nodes["entrance"].pos, yaw)
    (x0, y0, _), (x1, y1, _) = nodes[path[0]].pos, nodes[path[1]].pos
    edge = math.atan2(y1 - y0, x1 - x0) - yaw
    assert v[K["waypoint_sin"]] == pytest.approx(math.sin(edge), abs=0.02)
    assert v[K["waypoint_cos"]] == pytest.approx(math.cos(edge), abs=0.02)
    assert v[K["path_m"]] == pytest.approx(path_length(match, path), abs=0.05)
    assert v[K["floor_delta"]] == 0 and v[K["no_room_left"]] == 0
    assert match.observer.objective.route(match.position("blue_0")).room == target


def test_walking_the_path_to_the_room_the_distance_falls(match):
    nodes = match.plan.nav.nodes
    target = nearest_room(match, "entrance")
    path = match.plan.nav.shortest_path("entrance", target)
    points = []  # every node before the room's own, and the midpoints between them
    for a, b in itertools.pairwise(path[:-1]):
        points += [
            nodes[a].pos,
            tuple((pa + pb) / 2 for pa, pb in zip(nodes[a].pos, nodes[b].pos, strict=True)),
        ]
    points.append(nodes[path[-2]].pos)
    left = [stand(match, p)[K["path_m"]] for p in points]
    assert len(left) >= 5
    assert all(later < earlier - 0.1 for earlier, later in itertools.pairwise(left)), left
    assert not match.rooms.cleared  # the doorway is not inside the room yet


def test_steering_by_the_bearing_alone_walks_the_learner_into_the_room_and_clears_it(match):
    target = match.observer.objective.route(match.position("blue_0")).room
    v = stand(match, match.plan.nav.nodes["entrance"].pos, math.pi)  # its back to the door
    start_m = v[K["path_m"]]
    for _ in range(400):
        s, c = v[K["waypoint_sin"]], v[K["waypoint_cos"]]
        turn = "none" if c > 0.97 else ("left" if s > 0 else "right")
        move = "forward" if c > 0.7 else "none"
        obs, *_ = match.step({"blue_0": action_from_names(move=move, turn=turn)})
        v = obs["blue_0"]["objective"]
        if match.rooms.cleared:
            break
    assert match.rooms.cleared == {target}, (
        f"{start_m:.1f} m at the start, {v[K['path_m']]:.1f} left"
    )


def test_once_the_room_is_cleared_the_target_moves_to_another_room(match):
    objective = match.observer.objective
    first = objective.route(match.position("blue_0")).room
    v = stand(match, match.plan.room(first).center)
    assert match.rooms.cleared == {first}
    route = objective.route(match.position("blue_0"))
    assert route.room != first and route.room not in match.rooms.cleared
    # From inside the cleared room the next one is nearest from here, not from the entrance.
    here = nearest_room(match, first)
    assert route.room == here
    assert v[K["path_m"]] == pytest.approx(
        path_length(match, match.plan.nav.shortest_path(first, here)), abs=0.05
    )


def test_the_upper_floor_is_next_when_the_ground_floor_is_cleared_then_no_room_is_left(match):
    by_floor = sorted(match.rooms.rooms, key=lambda r: r.floor)
    for room in by_floor:
        v = stand(match, room.center)
        assert room.name in match.rooms.cleared
        if room.floor == 0 and len(match.rooms.cleared) == sum(r.floor == 0 for r in by_floor):
            assert v[K["floor_delta"]] == 1  # up the stairs
            assert match.observer.objective.route(match.position("blue_0")).room.startswith("f1_")
    assert v[K["no_room_left"]] == 1 and not v[: K["no_room_left"]].any()
    assert len(match.rooms.cleared) == 8


def test_a_kept_target_stays_until_it_is_cleared_then_the_nearest_left_follows(scenario_file):
    """``objective_target = "kept"``: at another room's doorway, nearer than the room the learner
    set out for, the hint still leads to the first room; once that is cleared, to the nearest
    left from there; a new episode forgets it. The nearest rule (no body given) moves on."""
    path = scenario_file().with_name("kept.toml")
    path.write_text(scenario_file().read_text().replace(
        "objective = true\n", 'objective = true\nobjective_target = "kept"\n'))  # fmt: skip
    m = Match(load_scenario(path))
    m.reset(seed=0)
    objective, nav = m.observer.objective, m.plan.nav
    first = objective.route(m.position("blue_0"), 0).room
    assert first == nearest_room(m, "entrance") and objective.kept == {0: first}
    # A doorway (outside its room) from which another room is the nearest.
    doorway = next(
        path[-2] for room in m.rooms.rooms if room.name != first
        for path in [nav.shortest_path("entrance", room.name)]
        if objective.route(nav.nodes[path[-2]].pos).room == room.name
    )  # fmt: skip
    v = stand(m, nav.nodes[doorway].pos)
    assert not m.rooms.cleared and objective.route(m.position("blue_0"), 0).room == first
    nearest = objective.route(m.position("blue_0"))
    assert nearest.room != first and v[K["path_m"]] > nearest.path_m + 1.0
    stand(m, m.plan.room(first).center)
    assert m.rooms.cleared == {first}
    route = objective.route(m.position("blue_0"), 0)
    assert route.room == nearest_room(m, first) and objective.kept == {0: route.room}
    m.reset(seed=0)
    assert objective.kept == {0: first}  # forgotten, then chosen again from the entrance
    with pytest.raises(ScenarioError, match="objective_target"):
        load_scenario(path, objective_target="furthest")
    m.close()


def test_a_world_without_rooms_has_no_room_left():
    plan = open_ground(20.0)
    objective = Objective(plan, RoomTracker(plan, ["blue"], "blue"))
    v = objective.vector((1.0, 2.0, 0.0), 0.0)
    assert v.tolist() == [0.0, 0.0, 0.0, 0.0, 1.0]


def test_off_by_default_the_key_holds_no_room_left(scenario_file):
    """The hint off, the observation keeps the key (one observation space in every world)."""
    path = scenario_file().with_name("plain.toml")
    path.write_text(scenario_file().read_text().replace("objective = true\n", ""))
    scenario = load_scenario(path)
    assert scenario.observation.objective is False
    m = Match(scenario)
    assert "objective" in m.observation_space.spaces and m.observer.objective is None
    on = Match(load_scenario(scenario_file()))
    assert m.observation_space == on.observation_space
    on.close()
    obs = m.reset(seed=0)["blue_0"]
    assert obs["objective"].tolist() == [0.0, 0.0, 0.0, 0.0, 1.0]
    m.step({"blue_0": np.zeros(7, np.int64)})
    assert m.observation("blue_0")["objective"].tolist() == [0.0, 0.0, 0.0, 0.0, 1.0]
    m.close()


def test_the_spaces_hold_the_key_and_the_checkers_pass(scenario_file):
    path = scenario_file()
    env = HpspEnv(path)
    assert list(env.observation_space.spaces) == ["audio", "features", "objective", "rgb"]
    check_env(env)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs) and obs["objective"].dtype == np.float32
    env.close()
    dm = HpspDmEnv(path, seed=0)
    assert dm.observation_spec()["objective"].shape == (len(OBJECTIVE_NAMES),)
    assert set(dm.reset().observation) == {"audio", "features", "objective", "rgb"}
    dm.close()
    two = scenario_file(extra='[[slots]]\nname = "blue_1"\nteam = "blue"\npolicy = "learned"\n')
    penv = parallel_env(two, time_limit_s=5.0)
    assert "objective" in penv.observation_space("blue_1").spaces
    parallel_api_test(penv, num_cycles=30)
    penv.close()
