"""A body driven only through its actuators walks from the entrance to the top floor."""

import numpy as np
import pytest

from hpsp.platform.sim import Simulation
from hpsp.platform.sim.steering import PathFollower
from hpsp.platform.world import generate_building
from hpsp.platform.world.compile import agents_at_spawns, compile_plan


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("run", [True, False])
def test_body_reaches_a_top_floor_room_through_doors_and_up_stairs(seed, run):
    plan = generate_building(seed, floors=4)
    world = compile_plan(plan, agents_at_spawns(plan, ["entrance"]))
    sim = Simulation(world)
    a, q = world.agents[0], sim.data.qpos
    goal = [r for r in plan.rooms if r.floor == 3 and r.kind == "room"][-1]
    path = plan.nav.shortest_path(plan.entrance, goal.name)
    follower = PathFollower([plan.nav.nodes[n].pos for n in path], run=run)
    doors_on_path = [d.door.name for d in plan.doorways if d.name in path and d.door]
    assert "entrance_door" in doors_on_path and "f0_stair_door" in doors_on_path
    qpos_before = q.copy()
    heights = []
    for _ in range(35 * 90):
        pos = (q[a.qpos["x"]], q[a.qpos["y"]], q[a.qpos["z"]])
        if follower.done:
            break
        before = np.array(pos)
        sim.step([follower.command(pos, q[a.qpos["yaw"]], world.tick_s)])
        after = np.array([q[a.qpos[k]] for k in "xyz"])
        assert np.linalg.norm(after - before) < 4.5 * world.tick_s + 0.05, "no teleporting"
        heights.append(after[2])
    assert follower.done, f"stuck before {path[follower.index]} at {pos}"
    assert goal.contains(q[a.qpos["x"]], q[a.qpos["y"]])
    assert q[a.qpos["z"]] == pytest.approx(3 * plan.floor_height, abs=0.05)
    assert max(heights) < 3 * plan.floor_height + 0.1, "climbed, never flew"
    for name in doors_on_path:  # every closed door on the way was pushed open
        adr = world.door_qpos[name]
        assert abs(q[adr] - qpos_before[adr]) > 0.5, name
    assert not sim.new_warnings()
