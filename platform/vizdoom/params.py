"""The ``[world_params]`` of a ViZDoom scenario: which map, and how the engine runs it.

Plain data, validated when a scenario loads; importing it does not import vizdoom.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from hpsp.platform.world.validation import Check

WORLD_KIND = "vizdoom"
BOT_POLICY = "doom-bot"  # the policy name of a slot that the engine itself drives


@dataclass(frozen=True)
class VizdoomParams:
    """Parameters of a ViZDoom world.

    Attributes:
        wad: a WAD file in vizdoom's scenarios folder (``vizdoom.scenarios_path``) or a path.
        map: the map in it.
        deathmatch: host a deathmatch: every slot but the player's is one of the engine's
            built-in bots (``addbot``); otherwise the other slots stand for the map's monsters.
        skill: Doom's skill level (monsters' damage and number).
        start_tics: tics the engine plays before the agent's first step (the map's own start).
    """

    wad: str = "multi_deathmatch.wad"
    map: str = "map01"
    deathmatch: bool = True
    skill: Annotated[int, Check(1, 5)] = 3
    start_tics: Annotated[int, Check(0, 350)] = 0
