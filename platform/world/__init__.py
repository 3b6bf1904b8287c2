"""World building: materials, plans, the building and arena generators, the body, compiling."""

from hpsp.platform import glsetup  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
from hpsp.platform.world.arena import generate_arena
from hpsp.platform.world.building import generate_building
from hpsp.platform.world.materials import Material, MaterialTable, default_materials, load_materials
from hpsp.platform.world.plan import Plan
from hpsp.platform.world.shooting_range import generate_range

__all__ = [
    "Material",
    "MaterialTable",
    "Plan",
    "default_materials",
    "generate_arena",
    "generate_building",
    "generate_range",
    "load_materials",
]
