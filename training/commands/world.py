"""``hpsp world build``: generate a building or an arena and write its files."""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path
from typing import Any

from hpsp.platform.world import PARAMS as WORLD_PARAMS
from hpsp.platform.world import generate_arena, generate_building
from hpsp.platform.world.compile import agents_at_spawns, compile_plan
from hpsp.platform.world.export import (
    export_glb,
    world_name,
    write_floor_plans,
    write_mjcf,
    write_plan_json,
)
from hpsp.platform.world.params import from_kwargs
from hpsp.training.commands import UsageError, check_number, output_dir, refused_as
from hpsp.training.progress import progress_bar

PARAMS = {kind: WORLD_PARAMS[kind] for kind in ("building", "arena")}  # what world build makes
MAX_AGENTS = 32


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
    bp, ap = PARAMS["building"](), PARAMS["arena"]()
    b.add_argument("--kind", choices=tuple(PARAMS), default="building")
    b.add_argument("--seed", type=int, default=0, help="layout seed (default 0)")
    b.add_argument("--out", type=Path, required=True, help="output folder (created if missing)")
    b.add_argument(
        "--agents",
        type=int,
        default=1,
        help=f"bodies to place at spawn points in the MJCF, 0-{MAX_AGENTS} (default 1)",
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
    b.set_defaults(func=run_build, prog=b.prog)


def world_params(kind: str, args: argparse.Namespace) -> dict[str, Any]:
    """The generator parameters of ``kind`` that have options (nargs lists as tuples)."""
    names = [f.name for f in dataclasses.fields(PARAMS[kind]) if hasattr(args, f.name)]
    return {n: tuple(v) if isinstance(v := getattr(args, n), list) else v for n in names}


def build_world(
    kind: str,
    seed: int,
    out: Path,
    agents: int = 1,
    params: dict[str, Any] | None = None,
    glb: bool = True,
    progress: bool = True,
) -> dict[str, Any]:
    """Generates, compiles and writes one world; returns a summary with the written paths.

    Args:
        kind: "building" or "arena".
        seed: layout seed, at least 0.
        out: output folder, created if missing.
        agents: bodies placed at the first spawn points, 0 to MAX_AGENTS and at most the
            world's spawns.
        params: fields of BuildingParams or ArenaParams (their defaults where missing).
        glb: also export the GLB.
        progress: show a progress bar (only once every input is checked).

    Raises:
        UsageError: a bad input, named as its command-line option; nothing is written.
    """
    if kind not in PARAMS:
        raise UsageError(f"--kind must be one of {list(PARAMS)}, got '{kind}'")
    check_number("--seed", seed, 0)
    check_number("--agents", agents, 0, MAX_AGENTS)
    params = dict(params or {})
    for name, value in params.items():
        with refused_as(f"--{name.replace('_', '-')}", ValueError):
            from_kwargs(PARAMS[kind], **{name: value})
    with refused_as(None, ValueError):  # checks across parameters, and unknown names
        from_kwargs(PARAMS[kind], **params)
    t0 = time.perf_counter()
    plan = (generate_building if kind == "building" else generate_arena)(seed, **params)
    if agents > (most := len(plan.spawns)):
        raise UsageError(f"--agents must be at most {most} for this world, got {agents}")
    output_dir(out)
    spawns = [s.name for s in plan.spawns][:agents]
    steps = ["compile", "MJCF", "plan JSON", "floor plans"] + (["GLB"] if glb else [])
    bar = progress_bar(steps, desc=f"{kind} seed {seed}", progress=progress, leave=False)
    files: dict[str, list[Path]] = {}
    for step in bar:
        bar.set_postfix_str(step)
        if step == "compile":
            world = compile_plan(plan, agents_at_spawns(plan, spawns))
            name = world_name(world)
        elif step == "MJCF":
            files["mjcf"] = [write_mjcf(world, out, name)]
        elif step == "plan JSON":
            files["plan"] = [write_plan_json(plan, out / f"{name}_plan.json")]
        elif step == "floor plans":
            files["floor plans"] = write_floor_plans(plan, out, name)
        else:
            files["glb"] = [export_glb(plan, out / f"{name}.glb", world.materials)]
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
    result = build_world(
        args.kind,
        args.seed,
        args.out,
        args.agents,
        world_params(args.kind, args),
        glb=not args.no_glb,
    )
    print_summary(result)
    return 0
