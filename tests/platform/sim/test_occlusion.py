"""The compiled box tracer against MuJoCo's own rays: same walls, doors and slabs crossed."""

import mujoco
import numpy as np

from hpsp.platform.sim.occlusion import Occluders
from hpsp.platform.world import body as B
from hpsp.platform.world import generate_building
from hpsp.platform.world.compile import compile_plan


def test_segments_are_blocked_exactly_where_mj_ray_meets_a_surface_or_a_door():
    world = compile_plan(generate_building(2), [])
    data = world.make_data()
    door = next(iter(world.door_qpos.values()))
    data.qpos[door] = 1.0  # one leaf swung open: doors are traced in their current pose
    mujoco.mj_forward(world.model, data)
    occ = Occluders(world)
    occ.transparent[:] = False  # mj_ray stops at glass too
    groups = np.zeros(mujoco.mjNGROUP, dtype=np.uint8)
    groups[list(B.STATIC_GROUPS)] = 1
    rng = np.random.default_rng(0)
    xmin, ymin, xmax, ymax = world.plan.bounds
    lo, hi = [xmin - 1, ymin - 1, 0.2], [xmax + 1, ymax + 1, 11.5]
    starts = rng.uniform(lo, hi, (600, 3))
    ends = starts + rng.normal(0.0, 3.0, (600, 3))
    clear = occ.clear(data, starts, ends)
    geom = np.zeros(1, dtype=np.int32)
    agree = grazing = 0
    for s, e, ok in zip(starts, ends, clear, strict=True):
        length = np.linalg.norm(e - s)
        dist = mujoco.mj_ray(world.model, data, s, (e - s) / length, groups, 1, -1, geom)
        blocked = 0 <= dist < length
        if blocked == (not ok):
            agree += 1
        else:  # only where the segment just touches a box (inside it by under a millimetre)
            grazing += 1
            assert abs(dist - length) < 2e-3 or dist < 2e-3
    assert agree >= 590 and 0 < (~clear).sum() < 600
    crossed, loss, _ = occ.crossings(data, starts, ends)
    np.testing.assert_array_equal([not rows for rows in crossed], clear)
    assert np.all((loss > 0) == ~clear)
