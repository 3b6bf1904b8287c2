"""``hpsp world build``: generate a building or an arena and write its files."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from tqdm import tqdm

from hpsp.platform.world import generate_arena, generate_building
from hpsp.platform.world.compile import agents_at_spawns, compile_plan
from hpsp.platform.world.export import (
    export_glb,
    world_name,
    write_floor_plans,
    write_mjcf,
    write_plan_json,
)
from hpsp.platform.world.params import ArenaParams, BuildingParams


def register(sub: argparse._SubParsersAction) -> None:
    world = sub.add_parser(
        "world",
        help="generate worlds and write their files",
        description="Generate worlds and write their files.",
    )
    wsub = world.add_subparsers(dest="world_command", metavar="SUBCOMMAND", required=True)
    b = wsub.add_parser(
        "build",
        help="generate a building or an arena and write MJCF, plan, floor plans, GLB",
        description="Generate a building or an arena from a seed and write <kind>_<seed>.xml "
        "(open it with: python -m mujoco.viewer --mjcf DIR/<kind>_<seed>.xml), the plan as "
        "JSON, a floor-plan PNG per floor and a GLB of the whole world.",
    )
    bp, ap = BuildingParams(), ArenaParams()
    b.add_argument("--kind", choices=("building", "arena"), default="building")
    b.add_argument("--seed", type=int, default=0, help="layout seed (default 0)")
    b.add_argument("--out", type=Path, required=True, help="output folder (created if missing)")
    b.add_argument(
        "--agents",
        type=int,
        default=1,
        help="bodies to place at spawn points in the MJCF (default 1)",
    )
    g = b.add_argument_group("building parameters")
    g.add_argument("--floors", type=int, default=bp.floors, help="storeys, 1-8 (default 4)")
    g.add_argument(
        "--rooms-per-floor",
        type=int,
        default=bp.rooms_per_floor,
        help=f"2-16 (default {bp.rooms_per_floor})",
    )
    g.add_argument(
        "--floor-height",
        type=float,
        default=bp.floor_height,
        help=f"metres, 2.6-4.0 (default {bp.floor_height})",
    )
    g.add_argument(
        "--footprint",
        type=float,
        nargs=2,
        metavar=("WIDTH", "DEPTH"),
        default=bp.footprint,
        help="metres, width 16-60 by depth 12-30 (default 28 16)",
    )
    g.add_argument(
        "--door-density",
        type=float,
        default=bp.door_density,
        help=f"share of doorways with hinged doors, 0-1 (default {bp.door_density})",
    )
    g.add_argument(
        "--window-density",
        type=float,
        default=bp.window_density,
        help=f"share of window slots glazed, 0-1 (default {bp.window_density})",
    )
    g = b.add_argument_group("arena parameters")
    g.add_argument("--size", type=float, default=ap.size, help="side in metres, 14-60")
    g.add_argument("--corner-rooms", type=int, default=ap.corner_rooms, help="0-4")
    g.add_argument("--pillars", type=int, default=ap.pillars, help="0-24")
    g.add_argument("--cover", type=int, default=ap.cover, help="0-24")
    b.add_argument("--no-glb", action="store_true", help="skip the GLB export")
    b.set_defaults(func=run_build)


def generate(args: argparse.Namespace):
    """The plan the arguments describe (validated; ValueError names a bad parameter)."""
    if args.kind == "building":
        return generate_building(
            args.seed,
            floors=args.floors,
            rooms_per_floor=args.rooms_per_floor,
            floor_height=args.floor_height,
            footprint=tuple(args.footprint),
            door_density=args.door_density,
            window_density=args.window_density,
        )
    return generate_arena(
        args.seed,
        size=args.size,
        corner_rooms=args.corner_rooms,
        pillars=args.pillars,
        cover=args.cover,
    )


def build(args: argparse.Namespace, progress: bool = True) -> dict:
    """Generates, compiles and writes one world; returns a summary with the written paths."""
    if not 0 <= args.agents <= 32:
        raise ValueError(f"agents must be in [0, 32], got {args.agents}")
    steps = ["generate", "compile", "MJCF", "plan JSON", "floor plans"] + (
        [] if args.no_glb else ["GLB"]
    )
    bar = tqdm(steps, desc=f"{args.kind} seed {args.seed}", disable=not progress, leave=False)
    files: dict[str, list[Path]] = {}
    t0 = time.perf_counter()
    for step in bar:
        bar.set_postfix_str(step)
        if step == "generate":
            plan = generate(args)
            spawns = [s.name for s in plan.spawns][: args.agents]
            if len(spawns) < args.agents:
                raise ValueError(f"agents must be at most {len(plan.spawns)} for this world")
        elif step == "compile":
            world = compile_plan(plan, agents_at_spawns(plan, spawns))
            name = world_name(world)
        elif step == "MJCF":
            files["mjcf"] = [write_mjcf(world, args.out, name)]
        elif step == "plan JSON":
            files["plan"] = [write_plan_json(plan, args.out / f"{name}_plan.json")]
        elif step == "floor plans":
            files["floor plans"] = write_floor_plans(plan, args.out, name)
        else:
            files["glb"] = [export_glb(plan, args.out / f"{name}.glb", world.materials)]
    return {"world": world, "files": files, "seconds": time.perf_counter() - t0}


def print_summary(result: dict) -> None:
    world, files = result["world"], result["files"]
    plan, m = world.plan, world.model
    rooms = sum(r.kind == "room" for r in plan.rooms)
    print(
        f"{plan.kind} seed {plan.seed}: {plan.floors} floor(s), {rooms} rooms, "
        f"{len(plan.doorways)} doorways ({len(plan.doors)} doors), {len(plan.windows)} windows, "
        f"{len(plan.spawns)} spawns, {len(plan.nav.nodes)} nav nodes"
    )
    print(
        f"  model: {m.ngeom} geoms, {m.nbody} bodies, {m.nu} actuators; built in "
        f"{result['seconds']:.2f} s"
    )
    width = max(len(k) for k in files)
    for kind, paths in files.items():
        shown = ", ".join(str(p) for p in paths[:2]) + (
            f" (+{len(paths) - 2})" if len(paths) > 2 else ""
        )
        print(f"  {kind:<{width}}  {shown}")
    print(f"  view it: python -m mujoco.viewer --mjcf {files['mjcf'][0]}")


def run_build(args: argparse.Namespace) -> int:
    print_summary(build(args))
    return 0
