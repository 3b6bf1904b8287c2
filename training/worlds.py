"""Building worlds (``hpsp world build``): a building or an arena generated from a seed,
compiled, and written as MJCF, plan JSON, floor plans and GLB. ``build_world(WorldSpec(...))``
is the job."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

from hpsp.platform.world import PARAMS as WORLD_PARAMS
from hpsp.platform.world.params import from_kwargs
from hpsp.platform.world.validation import Check, Where, validate_fields
from hpsp.training.specs import Arg, SpecError, output_folder, refuse

PARAMS = {kind: WORLD_PARAMS[kind] for kind in ("building", "arena")}  # what world build makes
MAX_AGENTS = 32


@dataclass(frozen=True)
class WorldSpec:
    """One world: its kind, layout seed and generator parameters, and where it is written."""

    out: Annotated[Path, Arg(metavar="DIR"), "output folder (created if missing)"]
    kind: Annotated[str, Check(choices=tuple(PARAMS)), "what to generate"] = "building"
    seed: Annotated[int, Check(0, 2**31 - 1), "layout seed"] = 0
    agents: Annotated[int, Check(0, MAX_AGENTS),
                      "bodies placed at the first spawn points in the MJCF"] = 1  # fmt: skip
    glb: Annotated[bool, "skip the GLB export"] = True
    # Fields of BuildingParams or ArenaParams, as the kind has them (their defaults elsewhere).
    params: dict = field(default_factory=dict)

    def __post_init__(self):
        validate_fields(self, Where("WorldSpec"))
        cls = PARAMS[self.kind]
        for name, value in self.params.items():
            with refuse(name, ValueError):
                from_kwargs(cls, **{name: value})
        with refuse("params", ValueError):  # checks across parameters, and unknown names
            from_kwargs(cls, **self.params)


def build_world(spec: WorldSpec, progress: bool = True) -> dict[str, Any]:
    """Generates, compiles and writes one world; returns the world, the written paths and the
    seconds it took. Every input is checked before anything is written (SpecError naming the
    field)."""
    from hpsp.platform.world import generate_arena, generate_building
    from hpsp.platform.world.compile import agents_at_spawns, compile_plan
    from hpsp.platform.world.export import (
        export_glb,
        world_name,
        write_floor_plans,
        write_mjcf,
        write_plan_json,
    )
    from hpsp.training.progress import progress_bar

    t0 = time.perf_counter()
    generate = generate_building if spec.kind == "building" else generate_arena
    plan = generate(spec.seed, **spec.params)
    if spec.agents > (most := len(plan.spawns)):
        raise SpecError("agents", f"must be at most {most} for this world, got {spec.agents}")
    out = output_folder(spec.out)
    spawns = [s.name for s in plan.spawns][: spec.agents]
    steps = ["compile", "MJCF", "plan JSON", "floor plans"] + (["GLB"] if spec.glb else [])
    bar = progress_bar(steps, desc=f"{spec.kind} seed {spec.seed}", progress=progress,
                       leave=False)  # fmt: skip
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
