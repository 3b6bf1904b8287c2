"""Exports of a world: MJCF with its textures, the plan as JSON, floor-plan PNGs, a GLB mesh."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import trimesh

from hpsp.platform.fileio import atomic_write_bytes, atomic_write_text
from hpsp.platform.world.compile import World, box_quads
from hpsp.platform.world.materials import MaterialTable, default_materials
from hpsp.platform.world.plan import Plan

PX_PER_M = 28
MARGIN_PX = 40
LEGEND_W_PX = 170
NODE_COLOURS = {  # BGR
    "room": (40, 40, 220),
    "corridor": (40, 160, 40),
    "doorway": (200, 120, 0),
    "stair": (160, 0, 160),
    "spawn": (0, 140, 255),
    "grid": (120, 120, 120),
}


def write_mjcf(world: World, out_dir: Path, name: str) -> Path:
    """Writes ``<name>.xml`` and the textures it references, so MuJoCo's viewer opens it."""
    for fname, data in world.spec.assets.items():
        atomic_write_bytes(out_dir / fname, data)
    return atomic_write_text(out_dir / f"{name}.xml", world.xml())


def write_plan_json(plan: Plan, path: Path) -> Path:
    return atomic_write_text(path, plan.to_json())


def export_glb(plan: Plan, path: Path, materials: MaterialTable | None = None) -> Path:
    """A GLB of the static geometry (one mesh per material) and the doors, closed."""
    materials = materials or default_materials()
    scene = trimesh.Scene()
    groups: dict[str, list] = {}
    for s in plan.surfaces:
        if s.kind != "ground":
            groups.setdefault(s.material, []).append((s.center, s.half_size))
    for d in plan.doors:
        dx, dy = d.closed_dir
        half = (
            d.width / 2 if dx else d.thickness / 2,
            d.width / 2 if dy else d.thickness / 2,
            d.height / 2,
        )
        centre = (
            d.hinge[0] + dx * d.width / 2,
            d.hinge[1] + dy * d.width / 2,
            d.hinge[2] + d.height / 2,
        )
        groups.setdefault(d.material, []).append((centre, half))
    for mat_name in sorted(groups, key=lambda m: materials[m].index):
        verts, faces = [], []
        for centre, half in groups[mat_name]:
            v, _, f = box_quads(centre, half)
            faces.append(f + sum(len(x) for x in verts))
            verts.append(v)
        rgba = np.array(materials[mat_name].rgba)
        mesh = trimesh.Trimesh(np.concatenate(verts), np.concatenate(faces), process=False)
        mesh.visual = trimesh.visual.TextureVisuals(
            material=trimesh.visual.material.PBRMaterial(
                name=mat_name,
                baseColorFactor=(rgba * 255).astype(np.uint8),
                alphaMode="BLEND" if rgba[3] < 1 else "OPAQUE",
                roughnessFactor=0.8,
            )
        )
        scene.add_geometry(mesh, node_name=mat_name, geom_name=mat_name)
    return atomic_write_bytes(path, scene.export(file_type="glb"))


def floor_plan_image(plan: Plan, floor: int, materials: MaterialTable | None = None) -> np.ndarray:
    """A top-down BGR image of one floor: rooms, walls by material, doors, stairs, nav, spawns."""
    materials = materials or default_materials()
    x0, y0, x1, y1 = plan.bounds
    w = int((x1 - x0) * PX_PER_M) + 2 * MARGIN_PX
    h = int((y1 - y0) * PX_PER_M) + 2 * MARGIN_PX + 20
    img = np.full((h, w + LEGEND_W_PX, 3), 255, np.uint8)

    def px(x, y):
        return (
            round(MARGIN_PX + (x - x0) * PX_PER_M),
            round(h - MARGIN_PX - (y - y0) * PX_PER_M),
        )

    def colour(mat):
        r, g, b, _ = materials[mat].rgba
        return (int(b * 255), int(g * 255), int(r * 255))

    z_floor = floor * plan.floor_height
    for r in plan.rooms:
        if r.floor != floor:
            continue
        fill = {
            "room": (235, 245, 250),
            "corridor": (225, 235, 225),
            "stairwell": (235, 225, 235),
            "hall": (240, 240, 240),
        }[r.kind]
        cv2.rectangle(img, px(r.xmin, r.ymax), px(r.xmax, r.ymin), fill, -1)
    order = {"stair": 0, "landing": 1, "pillar": 2, "cover": 2, "wall": 3, "railing": 4, "pane": 5}
    for s in sorted(
        (s for s in plan.surfaces if s.floor == floor and s.kind in order),
        key=lambda s: order[s.kind],
    ):
        (cx, cy, cz), (hx, hy, hz) = s.center, s.half_size
        if s.kind == "wall" and cz - hz > z_floor + 2.0:
            continue  # lintels: the opening below is what the plan shows
        p0, p1 = px(cx - hx, cy + hy), px(cx + hx, cy - hy)
        if s.kind == "pane":
            cv2.rectangle(
                img,
                px(cx - hx - 0.03, cy + hy + 0.03),
                px(cx + hx + 0.03, cy - hy - 0.03),
                (230, 160, 60),
                -1,
            )
        elif s.kind in ("stair", "landing"):
            shade = int(200 - 60 * min(1.0, (cz + hz - z_floor) / plan.floor_height))
            cv2.rectangle(img, p0, p1, (shade, shade, shade), -1)
            cv2.rectangle(img, p0, p1, (90, 90, 90), 1)
        else:
            cv2.rectangle(img, p0, p1, colour(s.material), -1)
    for d in plan.doorways:
        if d.floor != floor or d.door is None:
            continue
        door = d.door
        hinge = px(door.hinge[0], door.hinge[1])
        ang = math.degrees(math.atan2(door.closed_dir[1], door.closed_dir[0]))
        radius = int(door.width * PX_PER_M)
        cv2.ellipse(img, hinge, (radius, radius), -ang, -95, 95, (80, 80, 200), 1, cv2.LINE_AA)
        tip = px(
            door.hinge[0] + door.closed_dir[0] * door.width,
            door.hinge[1] + door.closed_dir[1] * door.width,
        )
        cv2.line(img, hinge, tip, colour(door.material), 3)
    nodes = {n.id: n for n in plan.nav.nodes.values()}
    for e in plan.nav.edges:
        a, b = nodes[e.a], nodes[e.b]
        if floor in (a.floor, b.floor):
            style = (150, 150, 150) if a.floor == b.floor else (160, 0, 160)
            cv2.line(img, px(*a.pos[:2]), px(*b.pos[:2]), style, 1, cv2.LINE_AA)
    for n in nodes.values():
        if n.floor == floor:
            cv2.circle(img, px(*n.pos[:2]), 3, NODE_COLOURS.get(n.kind, (0, 0, 0)), -1, cv2.LINE_AA)
    for s in plan.spawns:
        if s.floor == floor:
            p = px(*s.pos[:2])
            tip = px(s.pos[0] + 0.6 * math.cos(s.yaw), s.pos[1] + 0.6 * math.sin(s.yaw))
            cv2.circle(img, p, 5, (0, 140, 255), 2, cv2.LINE_AA)
            cv2.arrowedLine(img, p, tip, (0, 140, 255), 2, cv2.LINE_AA, tipLength=0.4)
    for r in plan.rooms:
        if r.floor == floor and r.kind == "room":
            cv2.putText(
                img,
                r.name,
                px(r.xmin + 0.2, r.ymin + 0.3),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.35,
                (60, 60, 60),
                1,
                cv2.LINE_AA,
            )
    title = (
        f"{plan.kind} seed {plan.seed} - floor {floor} (z = {z_floor:g} m) - 1 m = {PX_PER_M} px"
    )
    cv2.putText(
        img, title, (MARGIN_PX, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA
    )
    _legend(img, w + 5, plan, materials, colour)
    return img


def _legend(img, x, plan, materials, colour) -> None:
    y = 50
    used = sorted(
        {s.material for s in plan.surfaces} | {d.material for d in plan.doors},
        key=lambda m: materials[m].index,
    )
    entries = [(m, colour(m), "box") for m in used]
    entries += [
        ("glass pane", (230, 160, 60), "box"),
        ("stairs", (150, 150, 150), "box"),
        ("door swing", (80, 80, 200), "line"),
        ("spawn", (0, 140, 255), "dot"),
    ]
    entries += [(f"nav: {k}", c, "dot") for k, c in NODE_COLOURS.items()]
    for label, c, kind in entries:
        if kind == "box":
            cv2.rectangle(img, (x, y - 9), (x + 14, y + 3), c, -1)
        elif kind == "line":
            cv2.line(img, (x, y - 3), (x + 14, y - 3), c, 2)
        else:
            cv2.circle(img, (x + 7, y - 3), 4, c, -1)
        cv2.putText(
            img, label, (x + 20, y), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA
        )
        y += 18


def write_floor_plans(plan: Plan, out_dir: Path, name: str) -> list[Path]:
    out = []
    for k in range(plan.floors):
        ok, buf = cv2.imencode(".png", floor_plan_image(plan, k))
        if not ok:
            raise RuntimeError(f"could not encode the floor plan of floor {k}")
        out.append(atomic_write_bytes(out_dir / f"{name}_floor{k}.png", buf.tobytes()))
    return out


def world_name(world: World) -> str:
    """The file stem of a world's exports: ``<kind>_<seed>``."""
    return f"{world.plan.kind}_{world.plan.seed}"


def write_world(world: World, out_dir: str | Path, glb: bool = True) -> dict[str, list[Path]]:
    """Writes every export of ``world`` into ``out_dir``; returns the paths by kind."""
    out_dir = Path(out_dir)
    name = world_name(world)
    files = {
        "mjcf": [write_mjcf(world, out_dir, name)],
        "plan": [write_plan_json(world.plan, out_dir / f"{name}_plan.json")],
        "floor plans": write_floor_plans(world.plan, out_dir, name),
    }
    if glb:
        files["glb"] = [export_glb(world.plan, out_dir / f"{name}.glb", world.materials)]
    return files
