"""``hpsp world build``: generate a building or an arena and write its files."""

from __future__ import annotations

import argparse

from hpsp.training.commands import UsageError
from hpsp.training.commands.options import add_options, as_options, given, make_spec


def register(sub: argparse._SubParsersAction) -> None:
    from hpsp.training.worlds import PARAMS, WorldSpec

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
    add_options(b, WorldSpec, skip=("params",))
    for kind, cls in PARAMS.items():
        add_options(b.add_argument_group(f"{kind} parameters"), cls)
    b.set_defaults(func=run_build, prog=b.prog)


def world_params(kind: str, args: argparse.Namespace) -> dict:
    """The generator parameters the options gave, refused by option for another kind's."""
    from hpsp.training.commands.options import option_name
    from hpsp.training.worlds import PARAMS

    for other, cls in PARAMS.items():
        if other != kind and (wrong := given(cls, args)):
            flag = option_name(next(iter(wrong)))
            raise UsageError(f"{flag} is a parameter of the {other}, not of the {kind}")
    return given(PARAMS[kind], args)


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
    from hpsp.training.worlds import PARAMS, WorldSpec, build_world

    kind = args.kind or "building"
    if kind not in PARAMS:
        raise UsageError(f"--kind must be one of {list(PARAMS)}, got '{kind}'")
    with as_options(WorldSpec, PARAMS[kind]):
        spec = make_spec(WorldSpec, args, params=world_params(kind, args))
        print_summary(build_world(spec))
    return 0
