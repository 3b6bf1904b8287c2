"""Compiling plans: collision and looks separated, static geometry inert, doors hinged."""

import mujoco
import numpy as np
import pytest

from hpsp.platform.world import generate_arena, generate_building
from hpsp.platform.world.body import (
    BIT_AGENT,
    GROUP_AGENT_COLLIDER,
    GROUP_COLLISION,
    GROUP_HITZONE,
    GROUP_VISUAL,
    GROUP_WALKABLE,
    WALKABLE_KINDS,
    AgentSpec,
)
from hpsp.platform.world.compile import TICK_S, agents_at_spawns, compile_plan


def _collides(m, a, b):
    return bool(
        (m.geom_contype[a] & m.geom_conaffinity[b]) or (m.geom_contype[b] & m.geom_conaffinity[a])
    )


@pytest.fixture(scope="module")
def world():
    plan = generate_building(6)
    return compile_plan(plan, agents_at_spawns(plan, ["entrance", "f0_corridor"]))


def test_every_surface_is_a_collision_box_of_its_material(world):
    m = world.model
    for s in world.plan.surfaces:
        gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, s.name)
        assert gid >= 0, s.name
        assert m.geom_type[gid] == mujoco.mjtGeom.mjGEOM_BOX
        walkable = s.kind in WALKABLE_KINDS
        assert m.geom_group[gid] == (GROUP_WALKABLE if walkable else GROUP_COLLISION)
        assert world.materials.materials[world.geom_material[gid]].name == s.material
        np.testing.assert_allclose(m.geom_size[gid], s.half_size, atol=1e-9)
        np.testing.assert_allclose(m.geom_friction[gid], world.materials[s.material].friction)


def test_static_geometry_never_collides_with_itself_but_agents_hit_everything(world):
    m = world.model
    static = [g for g in range(m.ngeom) if m.geom_bodyid[g] == 0 and m.geom_contype[g]]
    assert len(static) == len(world.plan.surfaces)
    assert not any(_collides(m, a, b) for a in static[:50] for b in static)
    doors = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, d.name) for d in world.plan.doors]
    collider = world.agents[0].collider_geoms[0]
    other = world.agents[1].collider_geoms[1]
    assert all(_collides(m, collider, g) for g in static + doors)
    assert _collides(m, collider, other)
    assert not any(_collides(m, d, g) for d in doors for g in static), "doors swing freely"
    assert m.geom_contype[collider] == BIT_AGENT


def test_visual_geometry_is_separate_and_merged_per_material(world):
    m = world.model
    visual = [g for g in range(m.ngeom) if m.geom_group[g] == GROUP_VISUAL]
    meshes = [g for g in visual if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]
    used = {s.material for s in world.plan.surfaces}
    assert len(meshes) == len(used)
    assert all(m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 for g in visual)
    for a in world.agents:
        assert {m.geom_group[g] for g in a.hit_geoms} == {GROUP_HITZONE}
        assert {m.geom_group[g] for g in a.collider_geoms} == {GROUP_AGENT_COLLIDER}
        assert all(m.geom_contype[g] == 0 for g in a.hit_geoms), "hit zones are ray targets only"


def test_doors_are_hinged_bodies_with_limits(world):
    m = world.model
    assert world.plan.doors
    for d in world.plan.doors:
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{d.name}/hinge")
        assert m.jnt_type[jid] == mujoco.mjtJoint.mjJNT_HINGE
        assert m.jnt_limited[jid] and m.jnt_range[jid][1] == pytest.approx(d.swing_rad)
        np.testing.assert_allclose(m.jnt_axis[jid], [0, 0, 1])


def test_timestep_divides_the_tick_and_substeps_are_validated():
    plan = generate_arena(0)
    for n in (1, 4, 7):
        w = compile_plan(plan, substeps=n)
        assert w.model.opt.timestep * n == pytest.approx(TICK_S, rel=1e-12)
        assert w.tick_s == pytest.approx(TICK_S)
    with pytest.raises(ValueError, match=r"substeps must be an integer in \[1, 50\]"):
        compile_plan(plan, substeps=0)


def test_agent_names_must_be_unique():
    plan = generate_arena(0)
    with pytest.raises(ValueError, match="agent names must be unique"):
        compile_plan(plan, [AgentSpec("a", (5, 5, 0)), AgentSpec("a", (7, 7, 0))])


def test_faces_hidden_by_neighbouring_boxes_are_found():
    from hpsp.platform.world.compile import hidden_faces
    from hpsp.platform.world.plan import Surface

    slab = Surface("slab", "floor", (0.0, 0.0, -0.1), (5.0, 5.0, 0.1), "concrete", 0)
    wall = Surface("wall", "wall", (0.0, 0.0, 1.5), (2.0, 0.1, 1.5), "brick", 0)
    tee = Surface("tee", "wall", (0.0, 1.1, 1.5), (0.1, 1.0, 1.5), "brick", 0)  # ends on wall
    pane = Surface("pane", "pane", (3.0, 0.0, 1.5), (0.02, 0.5, 0.5), "glass", 0)
    boxes = [slab, wall, tee, pane]
    hidden = hidden_faces(boxes, [False, False, False, True])
    # Face order: -x, +x, -y, +y, -z, +z.
    assert hidden[1].tolist() == [False, False, False, False, True, False]  # stands on the slab
    assert hidden[2].tolist() == [False, False, True, False, True, False]  # and butts the wall
    assert not hidden[0].any() and not hidden[3].any()
    # Glass hides nothing: a box against a pane keeps its face.
    behind = Surface("behind", "wall", (3.52, 0.0, 1.5), (0.5, 0.5, 0.5), "brick", 0)
    assert not hidden_faces([pane, behind], [True, False])[1].any()
