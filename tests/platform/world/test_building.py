"""The building generator: deterministic, valid, connected, and closed by slabs."""

import json

import mujoco
import numpy as np
import pytest

from hpsp.platform.world import generate_building
from hpsp.platform.world.building import SLAB_T
from hpsp.platform.world.compile import compile_plan
from hpsp.platform.world.plan import Plan


def test_same_seed_gives_byte_identical_mjcf():
    a = compile_plan(generate_building(11)).xml()
    b = compile_plan(generate_building(11)).xml()
    assert a.encode() == b.encode()


def test_different_seeds_give_different_layouts():
    layouts = set()
    for seed in range(5):
        plan = generate_building(seed)
        layouts.add(tuple((r.name, r.xmin, r.xmax) for r in plan.rooms))
    assert len(layouts) == 5


@pytest.mark.parametrize("seed", range(50))
def test_every_room_is_reachable_from_the_entrance(seed):
    plan = generate_building(seed)
    reach = plan.nav.reachable(plan.entrance)
    rooms = [r for r in plan.rooms if r.kind == "room"]
    assert len(rooms) == plan.floors * plan.params["rooms_per_floor"]
    assert all(r.name in reach for r in rooms)


@pytest.mark.parametrize("floors", [1, 2, 8])
def test_floor_counts_and_stairs_connect_every_floor(floors):
    plan = generate_building(5, floors=floors)
    assert plan.floors == floors
    assert {r.floor for r in plan.rooms} == set(range(floors))
    reach = plan.nav.reachable(plan.entrance)
    assert {f"f{k}_landing" for k in range(floors)} <= reach
    steps = [s for s in plan.surfaces if s.kind == "stair"]
    per_flight = plan.stairwells[0].steps_per_flight
    assert len(steps) == (floors - 1) * 2 * per_flight
    riser = plan.stairwells[0].riser_m
    assert 0.15 <= riser <= 0.19 and plan.stairwells[0].tread_m >= 0.25  # real steps


def test_plan_parts():
    plan = generate_building(2)
    assert plan.doors, "some doorways have hinged doors"
    assert any(d.door is None for d in plan.doorways), "some doorways are open"
    assert plan.windows and all(
        any(s.name == w.name and s.kind == "pane" and s.material == "glass" for s in plan.surfaces)
        for w in plan.windows
    )
    assert plan.entrance == "entrance" and plan.spawn("entrance").floor == 0
    sizes = {round(r.area_m2) for r in plan.rooms if r.kind == "room"}
    assert len(sizes) > 5, "rooms vary in size"
    for e in plan.nav.edges:
        a, b = plan.nav.nodes[e.a].pos, plan.nav.nodes[e.b].pos
        assert e.length == pytest.approx(np.linalg.norm(np.subtract(a, b)), abs=1e-3)


def test_slabs_close_every_floor_except_the_stair_core():
    plan = generate_building(4)
    W, D = plan.bounds[2], plan.bounds[3]
    core = plan.stairwells[0]
    rng = np.random.default_rng(0)
    for k in range(plan.floors + 1):
        z = k * plan.floor_height - SLAB_T / 2
        slabs = [
            s for s in plan.surfaces if s.kind in ("floor", "roof") and abs(s.center[2] - z) < 1e-6
        ]
        for x, y in rng.uniform((0.05, 0.05), (W - 0.05, D - 0.05), size=(300, 2)):
            in_core = core.xmin < x < core.xmax - 1.6 and core.ymin < y < core.ymax
            covered = any(
                abs(x - s.center[0]) <= s.half_size[0] and abs(y - s.center[1]) <= s.half_size[1]
                for s in slabs
            )
            assert covered or (in_core and 0 < k < plan.floors), (k, x, y)


def test_plan_json_round_trips():
    plan = generate_building(9, floors=2)
    again = Plan.from_dict(json.loads(plan.to_json()))
    assert again.to_json() == plan.to_json()
    assert compile_plan(again).xml() == compile_plan(plan).xml()


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"floors": 0}, r"floors must be in \[1, 8\], got 0"),
        ({"floors": 9}, r"floors must be in \[1, 8\], got 9"),
        ({"floors": 2.5}, r"floors must be an integer in \[1, 8\]"),
        ({"rooms_per_floor": 1}, r"rooms_per_floor must be in \[2, 16\]"),
        ({"floor_height": 5.0}, r"floor_height must be in \[2.6, 4.0\]"),
        ({"footprint": (10.0, 16.0)}, r"footprint width must be in \[16.0, 60.0\]"),
        ({"footprint": (28.0, 40.0)}, r"footprint depth must be in \[12.0, 30.0\]"),
        ({"door_density": -0.1}, r"door_density must be in \[0.0, 1.0\]"),
        ({"window_density": 2}, r"window_density must be in \[0.0, 1.0\]"),
        (
            {"rooms_per_floor": 16, "footprint": (16.0, 16.0)},
            r"rooms_per_floor must be in \[2, \d+\] for a footprint 16 m wide",
        ),
        ({"colour": "red"}, r"unknown parameter 'colour'"),
    ],
)
def test_bad_parameters_raise_value_error_naming_them(params, message):
    with pytest.raises(ValueError, match=message):
        generate_building(0, **params)


@pytest.mark.parametrize(
    "params",
    [
        {"floors": 8, "rooms_per_floor": 16, "footprint": (60.0, 30.0)},
        {"floors": 1, "rooms_per_floor": 2, "footprint": (16.0, 12.0), "floor_height": 2.6},
        {"floor_height": 4.0, "door_density": 1.0, "window_density": 1.0},
        {"door_density": 0.0, "window_density": 0.0},
    ],
)
def test_extreme_parameters_compile_and_connect(params):
    plan = generate_building(1, **params)
    world = compile_plan(plan)
    assert world.model.ngeom > len(plan.surfaces)
    reach = plan.nav.reachable(plan.entrance)
    assert all(r.name in reach for r in plan.rooms if r.kind == "room")


def test_every_seed_of_a_small_floor_generates():
    """building-one-floor draws a new layout each episode: one room alone on a side has windows
    at both ends (their names clashed in 1 seed in 7)."""
    for seed in range(300):
        plan = generate_building(seed, floors=1, rooms_per_floor=4, footprint=(16.0, 12.0))
        assert len({w.name for w in plan.windows}) == len(plan.windows)


@pytest.mark.parametrize(
    ("seed", "footprint"),
    [(8895210, (17.246, 14.237)), (341839360, (18.331, 29.937)), (43994986, (16.727, 26.639))],
)
def test_a_narrow_footprint_never_gets_more_rooms_on_a_side_than_fit(seed, footprint):
    """Eight rooms split 5 + 3 did not fit along a side 17-18 m long (the door had no room)."""
    plan = generate_building(seed, floors=2, rooms_per_floor=8, footprint=footprint)
    assert sum(r.kind == "room" for r in plan.rooms) == 16


def test_xml_compiles_with_plain_mujoco(tmp_path):
    from hpsp.platform.world.export import write_mjcf

    world = compile_plan(generate_building(3, floors=2))
    path = write_mjcf(world, tmp_path, "b")
    model = mujoco.MjModel.from_xml_path(str(path))
    assert model.ngeom == world.model.ngeom and model.ntex == world.model.ntex
