"""Validated parameters of the world generators."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any


def check_range(name: str, value: Any, low: float, high: float, integer: bool = False) -> None:
    """Raises ValueError naming the parameter and its allowed range when ``value`` is outside it."""
    kind = "an integer" if integer else "a number"
    ok_type = isinstance(value, int) if integer else isinstance(value, int | float)
    if isinstance(value, bool) or not ok_type or (not integer and not math.isfinite(value)):
        raise ValueError(f"{name} must be {kind} in [{low}, {high}], got {value!r}")
    if not low <= value <= high:
        raise ValueError(f"{name} must be in [{low}, {high}], got {value!r}")


def from_kwargs(cls, **params: Any):
    """Builds a params dataclass, refusing unknown names with the list of known ones."""
    known = [f.name for f in dataclasses.fields(cls)]
    for key in params:
        if key not in known:
            raise ValueError(f"unknown parameter '{key}'; known parameters: {known}")
    out = cls(**params)
    out.validate()
    return out


@dataclass(frozen=True)
class BuildingParams:
    """Parameters of ``generate_building``; ranges are checked by ``validate``."""

    floors: int = 4
    rooms_per_floor: int = 8
    floor_height: float = 3.0
    footprint: tuple[float, float] = (28.0, 16.0)  # x by y, metres, outer faces
    door_density: float = 0.6
    window_density: float = 0.5

    def validate(self) -> None:
        check_range("floors", self.floors, 1, 8, integer=True)
        check_range("rooms_per_floor", self.rooms_per_floor, 2, 16, integer=True)
        check_range("floor_height", self.floor_height, 2.6, 4.0)
        if not isinstance(self.footprint, tuple | list) or len(self.footprint) != 2:
            raise ValueError(f"footprint must be (width, depth) in metres, got {self.footprint!r}")
        check_range("footprint width", self.footprint[0], 16.0, 60.0)
        check_range("footprint depth", self.footprint[1], 12.0, 30.0)
        check_range("door_density", self.door_density, 0.0, 1.0)
        check_range("window_density", self.window_density, 0.0, 1.0)


@dataclass(frozen=True)
class ArenaParams:
    """Parameters of ``generate_arena``; ranges are checked by ``validate``."""

    size: float = 24.0  # side of the square arena, metres
    corner_rooms: int = 4
    pillars: int = 6
    cover: int = 8
    wall_height: float = 3.0

    def validate(self) -> None:
        check_range("size", self.size, 14.0, 60.0)
        check_range("corner_rooms", self.corner_rooms, 0, 4, integer=True)
        check_range("pillars", self.pillars, 0, 24, integer=True)
        check_range("cover", self.cover, 0, 24, integer=True)
        check_range("wall_height", self.wall_height, 2.4, 6.0)
