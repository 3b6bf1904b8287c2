"""First-person cameras render the world offscreen, without a display or a GPU."""

import ctypes.util
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from hpsp.platform.sim import AgentCommand, Simulation
from hpsp.platform.sim.rendering import FAST, Camera, make_renderer, overview_camera
from hpsp.platform.world import body as B
from hpsp.platform.world import generate_building
from hpsp.platform.world.compile import agents_at_spawns, compile_plan
from hpsp.platform.world.plan import Surface
from tests.conftest import flat_plan


def test_first_person_view_shows_the_world_and_moves_with_the_head():
    plan = generate_building(0)
    world = compile_plan(plan, agents_at_spawns(plan, ["f0_corridor", "entrance"]))
    sim = Simulation(world)
    cam = Camera(world, 84, 84, FAST)
    img = cam.first_person(sim.data, 0)
    assert img.shape == (84, 84, 3) and img.dtype == np.uint8
    assert img.std() > 10, "a corridor, not a blank frame"
    for _ in range(10):
        sim.step([AgentCommand(turn=1), None])
    assert np.abs(cam.first_person(sim.data, 0).astype(int) - img).mean() > 5
    third = cam.view(sim.data, overview_camera(world))
    assert third.std() > 10
    cam.close()


def test_depth_is_metres_to_the_wall_and_a_body_in_view_is_drawn():
    wall = Surface("wall", "wall", (26.0, 20.0, 1.5), (0.1, 6.0, 1.5), "concrete", 0)
    world = compile_plan(
        flat_plan(40.0, [wall]),
        [B.AgentSpec("a", (20, 20, 0), 0.0), B.AgentSpec("b", (23, 20, 0), math.pi)],
    )
    sim = Simulation(world)
    cam = Camera(world, 64, 64)
    depth = cam.depth(sim.data, 1)  # b looks at nothing but floor and far away
    assert depth.dtype == np.float32 and depth.shape == (64, 64)
    depth_a = cam.depth(sim.data, 0)
    # a's eye is 0.13 m ahead of its head; b stands 3 m ahead, its torso 2.81 m from the eye.
    assert depth_a[32, 32] == pytest.approx(3.0 - 0.13 - 0.19, abs=0.1)
    img = cam.first_person(sim.data, 0)
    # The torso (0.95-1.42 m) is about 10 degrees below the eye line at 2.8 m: rows 38-44.
    torso = img[38:44, 29:35].reshape(-1, 3).mean(axis=0)
    assert torso[2] > torso[0] + 40, "b's blue torso is drawn in a's view"
    cam.close()


def test_renderer_size_is_validated():
    world = compile_plan(flat_plan())
    with pytest.raises(ValueError, match=r"width must be an integer in \[8, 4096\]"):
        make_renderer(world.model, 0, 84)


@pytest.mark.skipif(
    ctypes.util.find_library("OSMesa") is not None,
    reason="OSMesa is installed here, so that backend works",
)
def test_a_missing_gl_backend_names_the_packages_to_install():
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    env["MUJOCO_GL"] = "osmesa"
    out = subprocess.run(
        [sys.executable, "-c", "import hpsp.platform.world"],
        env=env,
        capture_output=True,
        text=True,
    )
    assert out.returncode != 0
    assert "libosmesa6" in out.stderr and "libegl1 libgl1-mesa-dri" in out.stderr
