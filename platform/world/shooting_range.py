"""The shooting range: one room, a firing line and targets along the far wall."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Annotated

import numpy as np

from hpsp.platform.world.arena import WALL_T, enclosure, grid_nav
from hpsp.platform.world.params import from_kwargs
from hpsp.platform.world.plan import Plan, Room, Spawn
from hpsp.platform.world.validation import Check


@dataclass(frozen=True)
class RangeParams:
    """Parameters of ``generate_range``."""

    length: Annotated[float, Check(8.0, 60.0)] = 16.0  # along x, firing line to the far wall
    width: Annotated[float, Check(6.0, 40.0)] = 10.0
    wall_height: Annotated[float, Check(2.4, 6.0)] = 3.0
    targets: Annotated[int, Check(1, 8)] = 3  # spawn points for targets along the far end
    # 0: targets spread evenly along the far end, each at its post. Else one line of this
    # length (m) across the far end, centred: each target stands anywhere on it, drawn
    # uniformly each episode (the basic scenario).
    target_line_m: Annotated[float, Check(0.0, 38.0)] = 0.0


def generate_range(seed: int, **params) -> Plan:
    """One walled concrete room: ``shooter`` spawn at the west end, ``target<i>`` at the east."""
    p = from_kwargs(RangeParams, **params)
    rng = np.random.default_rng(int(seed))
    L, W, H = float(p.length), float(p.width), float(p.wall_height)
    plan = Plan(
        kind="range",
        seed=int(seed),
        params=dataclasses.asdict(p),
        floor_height=H,
        floors=1,
        bounds=(0.0, 0.0, L, W),
    )
    # The far wall is a wooden backstop.
    s = enclosure(L, W, H, str(rng.choice(["concrete", "brick"])), east_material="wood")
    plan.surfaces = list(s)
    plan.rooms.append(Room("range", 0, "room", WALL_T, WALL_T, L - WALL_T, W - WALL_T, 0.0))
    grid_nav(plan, (WALL_T, WALL_T, L - WALL_T, W - WALL_T))
    shooter = (1.5, W / 2, 0.0)
    plan.spawns.append(Spawn("shooter", shooter, 0.0, 0, "range"))
    x = L - 2.0
    if p.target_line_m:
        half = p.target_line_m / 2
        if half > W / 2 - WALL_T - 0.5:
            raise ValueError(
                f"target_line_m {p.target_line_m} does not fit a {W} m wide range: at most "
                f"{W - 2 * WALL_T - 1.0:.2f} m (0.5 m clear of each side wall)"
            )
        for i in range(p.targets):
            spawn = Spawn(f"target{i}", (x, W / 2, 0.0), math.pi, 0, "range", (0.0, half))
            plan.spawns.append(spawn)
    else:
        for i in range(p.targets):
            y = WALL_T + 1.0 + (W - 2 * WALL_T - 2.0) * (i + 0.5) / p.targets
            plan.spawns.append(Spawn(f"target{i}", (x, round(y, 3), 0.0), math.pi, 0, "range"))
    plan.entrance = "shooter"
    plan.validate()
    return plan
