"""Compiles a plan (and the agents in it) into MuJoCo with MjSpec: the World handle."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from hpsp.platform.timebase import TICK_S
from hpsp.platform.world import body
from hpsp.platform.world.body import (
    BIT_AGENT,
    BIT_DOOR,
    BIT_WORLD,
    GROUP_COLLISION,
    GROUP_VISUAL,
    GROUP_WALKABLE,
    WALKABLE_KINDS,
    AgentSpec,
    add_agent,
)
from hpsp.platform.world.materials import MaterialTable, default_materials
from hpsp.platform.world.plan import Plan, Surface
from hpsp.platform.world.textures import texture_png

DEFAULT_SUBSTEPS = 3
DOOR_MASS_KG = 25.0  # a hollow-core leaf, whatever its facing
# Viscous hinge damping only: dry friction (MuJoCo's frictionloss) would add a constraint row
# per door to every physics step, about a third of the building's step for 28 doors. A pushed
# leaf slows with a time constant of about a second and a leaf at rest stays at rest.
DOOR_DAMPING = 6.0
DOOR_STOP_SOLREF = (0.02, 4.0)  # an overdamped door stop: a flung leaf stays open, not rebounds


@dataclass(frozen=True)
class AgentHandle:
    """Indices of one agent's parts in the compiled model."""

    name: str
    index: int
    body_id: int
    qpos: dict[str, int]  # joint name -> qpos address
    dof: dict[str, int]  # joint name -> dof address
    actuator: dict[str, int]
    hit_geoms: dict[int, str]  # geom id -> zone
    collider_geoms: tuple[int, ...]
    camera_id: int
    muzzle_site_id: int
    spawn: AgentSpec


@dataclass
class World:
    """A compiled world: the plan, the spec, the model, and index maps for the systems."""

    plan: Plan
    spec: mujoco.MjSpec
    model: mujoco.MjModel
    materials: MaterialTable
    geom_material: np.ndarray  # (ngeom,) material index or -1
    geom_surface: dict[int, str]  # collision geom id -> surface or door name
    agents: list[AgentHandle] = field(default_factory=list)
    door_qpos: dict[str, int] = field(default_factory=dict)
    substeps: int = DEFAULT_SUBSTEPS

    @functools.cached_property
    def tick_s(self) -> float:
        return self.model.opt.timestep * self.substeps

    def shown_geoms(self) -> list[np.ndarray]:
        """Each agent's geoms that cameras show (hit zones and visual ones: legs, torso, head,
        weapon), by agent index."""
        m = self.model
        shown = np.isin(m.geom_group, (body.GROUP_HITZONE, body.GROUP_VISUAL))
        root = m.body_rootid[m.geom_bodyid]
        return [np.flatnonzero(shown & (root == a.body_id)) for a in self.agents]

    def agent(self, name: str) -> AgentHandle:
        for a in self.agents:
            if a.name == name:
                return a
        raise KeyError(f"no agent named '{name}'; agents: {[a.name for a in self.agents]}")

    def make_data(self) -> mujoco.MjData:
        data = mujoco.MjData(self.model)
        self.reset(data)
        return data

    def reset(self, data: mujoco.MjData) -> None:
        """Back to the start: agents at their spawns, standing, facing their spawn yaw."""
        mujoco.mj_resetData(self.model, data)
        for a in self.agents:
            data.qpos[a.qpos["yaw"]] = a.spawn.yaw
            data.ctrl[a.actuator["lift"]] = a.spawn.pos[2]
        mujoco.mj_forward(self.model, data)

    def xml(self) -> str:
        return self.spec.to_xml()


def compile_plan(
    plan: Plan,
    agents: Sequence[AgentSpec] = (),
    *,
    substeps: int = DEFAULT_SUBSTEPS,
    materials: MaterialTable | None = None,
) -> World:
    """Builds the MuJoCo model of a plan with the given agents.

    Static surfaces become collision boxes (group 3, hidden) plus one merged visual mesh per
    material (group 2), which keeps software rendering fast (DESIGN.md section 7). Doors are
    hinged bodies. The physics timestep is the 1/35 s tick divided by ``substeps``.
    """
    if not isinstance(substeps, int) or not 1 <= substeps <= 50:
        raise ValueError(f"substeps must be an integer in [1, 50], got {substeps!r}")
    names = [a.name for a in agents]
    if len(set(names)) != len(names):
        raise ValueError(f"agent names must be unique, got {names}")
    materials = materials or default_materials()
    plan.validate(materials)
    spec = mujoco.MjSpec()
    spec.modelname = f"hpsp_{plan.kind}_{plan.seed}"
    spec.compiler.degree = False
    spec.option.timestep = TICK_S / substeps
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    _visual_settings(spec, plan)
    used = sorted(
        {s.material for s in plan.surfaces} | {d.material for d in plan.doors},
        key=lambda m: materials[m].index,
    )
    _add_materials(spec, materials, used)

    for s in plan.surfaces:
        m = materials[s.material]
        spec.worldbody.add_geom(
            name=s.name,
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=list(s.center),
            size=list(s.half_size),
            contype=BIT_WORLD,
            conaffinity=0,
            group=GROUP_WALKABLE if s.kind in WALKABLE_KINDS else GROUP_COLLISION,
            friction=list(m.friction),
            rgba=[*m.rgba[:3], 1.0],
        )
    hidden = hidden_faces(
        plan.surfaces, [materials[s.material].rgba[3] < 1.0 for s in plan.surfaces]
    )
    for mat_name in used:
        picked = [k for k, s in enumerate(plan.surfaces) if s.material == mat_name]
        if picked:
            _add_merged_mesh(
                spec,
                mat_name,
                [plan.surfaces[k] for k in picked],
                hidden[picked],
                materials[mat_name].texture_size_m,
            )
    for door in plan.doors:
        _add_door(spec, door, materials)
    _add_lights(spec, plan)
    for agent in agents:
        add_agent(spec, agent)

    model = spec.compile()
    return _index(plan, spec, model, materials, agents, substeps)


def _visual_settings(spec: mujoco.MjSpec, plan: Plan) -> None:
    x0, y0, x1, y1 = plan.bounds
    extent = max(x1 - x0, y1 - y0, plan.floors * plan.floor_height)
    spec.stat.extent = extent
    spec.stat.center = [(x0 + x1) / 2, (y0 + y1) / 2, plan.floors * plan.floor_height / 2]
    spec.visual.map.znear = 0.04 / extent  # near plane 4 cm: the weapon stays in view
    spec.visual.map.zfar = 120.0 / extent
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]
    spec.visual.headlight.specular = [0.05, 0.05, 0.05]
    spec.visual.quality.shadowsize = 0
    spec.visual.quality.offsamples = 0
    spec.visual.quality.numquads = 1
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720


def _add_materials(spec: mujoco.MjSpec, materials: MaterialTable, used: list[str]) -> None:
    assets = {}
    for name in used:
        m = materials[name]
        fname = f"{name}.png"
        assets[fname] = texture_png(m)
        spec.add_texture(name=name, type=mujoco.mjtTexture.mjTEXTURE_2D, file=fname)
        mat = spec.add_material(name=name, rgba=[1.0, 1.0, 1.0, m.rgba[3]])
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = name
        mat.specular = 0.6 if name in ("glass", "metal") else 0.1
        mat.shininess = 0.6 if name in ("glass", "metal") else 0.1
    spec.assets = assets


def box_quads(center, half) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 6 faces of a box as 24 corner vertices, their normals, and 12 triangles (outward)."""
    c, h = np.asarray(center, float), np.asarray(half, float)
    verts, normals, tris = [], [], []
    for ax in range(3):
        u, v = [a for a in range(3) if a != ax]
        for sign in (-1.0, 1.0):
            base = len(verts)
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = c.copy()
                p[ax] += sign * h[ax]
                p[u] += du * h[u]
                p[v] += dv * h[v]
                verts.append(p)
                n = np.zeros(3)
                n[ax] = sign
                normals.append(n)
            # (u, v, ax) is right-handed for ax = 0 and 2 and left-handed for ax = 1.
            outward = (sign > 0) == (ax != 1)
            quad = [(0, 1, 2), (0, 2, 3)] if outward else [(0, 2, 1), (0, 3, 2)]
            tris += [[base + i for i in t] for t in quad]
    return np.array(verts), np.array(normals), np.array(tris, dtype=np.int64)


def hidden_faces(surfaces: list[Surface], transparent: list[bool]) -> np.ndarray:
    """(surfaces, 6) which faces (in ``box_quads`` order) can never be seen.

    A face is hidden when the space just outside it is filled by another opaque box over the
    whole face: the bottom of a wall standing on a slab, the end of a wall butting into
    another, the face of a step against the next. Faces only touched in part stay.
    """
    n = len(surfaces)
    out = np.zeros((n, 6), dtype=bool)
    if n < 2:
        return out
    c = np.array([s.center for s in surfaces], dtype=float)
    h = np.array([s.half_size for s in surfaces], dtype=float)
    lo, hi = c - h, c + h
    opaque = ~np.asarray(transparent, dtype=bool)
    eps, tol = 1e-4, 1e-6
    face = 0
    for ax in range(3):
        u, v = [a for a in range(3) if a != ax]
        for sign in (-1.0, 1.0):
            p = c[:, ax] + sign * h[:, ax]  # (faces,) plane of each box's face
            near, far = (p - eps, p) if sign < 0 else (p, p + eps)
            covered = (
                (lo[None, :, ax] <= near[:, None] + tol)
                & (far[:, None] <= hi[None, :, ax] + tol)
                & (lo[None, :, u] <= lo[:, None, u] + tol)
                & (hi[:, None, u] <= hi[None, :, u] + tol)
                & (lo[None, :, v] <= lo[:, None, v] + tol)
                & (hi[:, None, v] <= hi[None, :, v] + tol)
                & opaque[None, :]
            )  # (face's box, covering box)
            np.fill_diagonal(covered, False)
            out[:, face] = covered.any(axis=1)
            face += 1
    return out


def _add_merged_mesh(
    spec: mujoco.MjSpec,
    mat_name: str,
    boxes: list[Surface],
    hidden: np.ndarray,
    tex_size: float,
) -> None:
    """One mesh of every visible box face of a material (``hidden`` (boxes, 6) left out)."""
    verts, normals, uvs, faces = [], [], [], []
    offset = 0
    for s, skip in zip(boxes, hidden, strict=True):
        if skip.all():
            continue
        v, n, t = box_quads(s.center, s.half_size)
        keep = np.repeat(~skip, 4)  # four corners a face, in box_quads order
        remap = np.cumsum(keep) - 1
        t = remap[t[np.repeat(~skip, 2)]]  # two triangles a face
        v, n = v[keep], n[keep]
        axis = np.abs(n).argmax(axis=1)
        # Box projection: each face takes the two world axes it spans as texture coordinates.
        uv = np.empty((len(v), 2))
        for i, ax in enumerate(axis):
            a, b = [k for k in range(3) if k != ax]
            uv[i] = (
                (v[i, a] / tex_size, v[i, b] / tex_size)
                if ax != 2
                else (v[i, 0] / tex_size, v[i, 1] / tex_size)
            )
        verts.append(v)
        normals.append(n)
        uvs.append(uv)
        faces.append(t + offset)
        offset += len(v)
    if not verts:
        return
    v = np.concatenate(verts)
    f = np.concatenate(faces).ravel()
    mesh = spec.add_mesh(name=f"visual_{mat_name}")
    mesh.uservert = np.round(v, 5).ravel().tolist()
    mesh.usernormal = np.concatenate(normals).ravel().tolist()
    mesh.usertexcoord = np.round(np.concatenate(uvs), 5).ravel().tolist()
    mesh.userface = f.tolist()
    mesh.userfacenormal = f.tolist()
    mesh.userfacetexcoord = f.tolist()
    mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
    spec.worldbody.add_geom(
        name=f"visual_{mat_name}",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname=mesh.name,
        material=mat_name,
        contype=0,
        conaffinity=0,
        group=GROUP_VISUAL,
    )


def _add_door(spec: mujoco.MjSpec, door, materials: MaterialTable) -> None:
    m = materials[door.material]
    leaf = spec.worldbody.add_body(name=door.name, pos=list(door.hinge))
    leaf.explicitinertial = True
    leaf.mass = DOOR_MASS_KG
    dx, dy = door.closed_dir
    w, t, h = door.width, door.thickness, door.height
    leaf.ipos = [dx * w / 2, dy * w / 2, h / 2]
    size = (w if dx else t, w if dy else t, h)  # box extents along the body axes
    leaf.inertia = [
        DOOR_MASS_KG * (size[1] ** 2 + size[2] ** 2) / 12,
        DOOR_MASS_KG * (size[0] ** 2 + size[2] ** 2) / 12,
        DOOR_MASS_KG * (size[0] ** 2 + size[1] ** 2) / 12,
    ]
    hinge = leaf.add_joint(
        name=f"{door.name}/hinge",
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=[0, 0, 1],
        damping=DOOR_DAMPING,
    )
    hinge.range = [-door.swing_rad, door.swing_rad]
    hinge.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    hinge.solref_limit = DOOR_STOP_SOLREF
    hinge.armature = 0.2
    half = [w / 2 if dx else t / 2, w / 2 if dy else t / 2, h / 2]
    pos = [dx * w / 2, dy * w / 2, h / 2]
    leaf.add_geom(
        name=door.name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=pos,
        size=half,
        contype=BIT_DOOR,
        conaffinity=BIT_AGENT,
        group=GROUP_COLLISION,
        friction=list(m.friction),
        rgba=[*m.rgba[:3], 1.0],
    )
    leaf.add_geom(
        name=f"{door.name}/visual",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=pos,
        size=half,
        contype=0,
        conaffinity=0,
        group=GROUP_VISUAL,
        material=door.material,
    )


def _add_lights(spec: mujoco.MjSpec, plan: Plan) -> None:
    x0, y0, x1, y1 = plan.bounds
    top = plan.floors * plan.floor_height + 20.0
    sun = spec.worldbody.add_light(
        name="sun",
        pos=[(x0 + x1) / 2, (y0 + y1) / 2, top],
        dir=[-0.3, -0.4, -1.0],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
    )
    sun.diffuse = [0.6, 0.6, 0.58]
    sun.ambient = [0.1, 0.1, 0.1]
    sun.castshadow = False


def _index(plan, spec, model, materials, agents, substeps) -> World:
    geom_material = np.full(model.ngeom, -1, dtype=np.int32)
    geom_surface = {}
    for s in plan.surfaces:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, s.name)
        geom_material[gid] = materials[s.material].index
        geom_surface[gid] = s.name
    door_qpos = {}
    for d in plan.doors:
        gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, d.name)
        geom_material[gid] = materials[d.material].index
        geom_surface[gid] = d.name
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{d.name}/hinge")
        door_qpos[d.name] = int(model.jnt_qposadr[jid])
    handles = []

    def oid(kind, name):
        i = mujoco.mj_name2id(model, kind, name)
        if i < 0:
            raise RuntimeError(f"compiled model lacks {kind.name} '{name}'")
        return i

    for i, a in enumerate(agents):
        n = a.name
        joints = {j: oid(mujoco.mjtObj.mjOBJ_JOINT, f"{n}/{j}") for j in body.JOINTS}
        handles.append(
            AgentHandle(
                name=n,
                index=i,
                body_id=oid(mujoco.mjtObj.mjOBJ_BODY, n),
                qpos={j: int(model.jnt_qposadr[k]) for j, k in joints.items()},
                dof={j: int(model.jnt_dofadr[k]) for j, k in joints.items()},
                actuator={k: oid(mujoco.mjtObj.mjOBJ_ACTUATOR, f"{n}/{k}") for k in body.ACTUATORS},
                hit_geoms={oid(mujoco.mjtObj.mjOBJ_GEOM, f"{n}/{z}"): z for z in body.HIT_ZONES},
                collider_geoms=tuple(
                    oid(mujoco.mjtObj.mjOBJ_GEOM, f"{n}/collider_{p}") for p in ("low", "high")
                ),
                camera_id=oid(mujoco.mjtObj.mjOBJ_CAMERA, f"{n}/eye"),
                muzzle_site_id=oid(mujoco.mjtObj.mjOBJ_SITE, f"{n}/muzzle"),
                spawn=a,
            )
        )
    return World(
        plan, spec, model, materials, geom_material, geom_surface, handles, door_qpos, substeps
    )


def agents_at_spawns(
    plan: Plan, spawn_names: Sequence[str], prefix: str = "agent", rgba=(0.2, 0.35, 0.8, 1.0)
) -> list[AgentSpec]:
    """Agent specs named ``<prefix>_<i>`` standing at the named spawn points."""
    out = []
    for i, name in enumerate(spawn_names):
        s = plan.spawn(name)
        out.append(AgentSpec(f"{prefix}_{i}", s.pos, s.yaw, rgba))
    return out
