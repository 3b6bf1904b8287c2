"""Environments: scenarios, the match, Gymnasium, PettingZoo and dm_env faces.

Importing this module registers the Gymnasium ids ``hpsp/Basic-v0``, ``hpsp/ShootingRange-v0``,
``hpsp/ArenaDeathmatch-v0``, ``hpsp/BuildingClearance-v0``, and the ViZDoom ones
``hpsp/VizdoomDeathmatch-v0`` and ``hpsp/VizdoomBasic-v0`` (made only with ``hpsp[vizdoom]``);
``gymnasium.make("hpsp.platform.env:hpsp/ArenaDeathmatch-v0")`` works without a prior import.
"""

from gymnasium.envs.registration import register, registry

from hpsp.platform import glsetup  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
from hpsp.platform.env.parallel import HpspParallelEnv, parallel_env
from hpsp.platform.env.scenario import Scenario, load_scenario, scenario_names

ENV_IDS = {
    "hpsp/Basic-v0": "basic",
    "hpsp/ShootingRange-v0": "shooting-range",
    "hpsp/ArenaDeathmatch-v0": "arena-deathmatch",
    "hpsp/BuildingClearance-v0": "building-clearance",
    "hpsp/VizdoomDeathmatch-v0": "vizdoom-deathmatch",
    "hpsp/VizdoomBasic-v0": "vizdoom-basic",
}

# ViZDoom's multiplayer game (the deathmatch with bots) spawns and plays apart from its seed.
NONDETERMINISTIC = ("hpsp/VizdoomDeathmatch-v0",)

for _env_id, _scenario in ENV_IDS.items():
    if _env_id not in registry:
        register(
            id=_env_id,
            entry_point="hpsp.platform.env.gym_env:make_env",
            kwargs={"scenario": _scenario},
            nondeterministic=_env_id in NONDETERMINISTIC,
        )

__all__ = [
    "ENV_IDS",
    "HpspParallelEnv",
    "Scenario",
    "load_scenario",
    "parallel_env",
    "scenario_names",
]
