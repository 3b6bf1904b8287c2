"""Validated parameters of the world generators (checked by ``validation``, like every table)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Any, TypeVar

from hpsp.platform.world.validation import Check, Where, build, check_number

T = TypeVar("T")


def check_range(name: str, value: Any, low: float, high: float, integer: bool = False) -> None:
    """Raises ValueError naming the parameter and its allowed range when ``value`` is outside it."""
    check_number(name, value, low, high, integer)


def from_kwargs(cls: type[T], where: Where | None = None, /, **params: Any) -> T:
    """Builds a params dataclass: types and ranges from its hints, then its ``validate``.

    Args:
        cls: the params dataclass.
        where: names the source in messages (a scenario's ``[world_params]``); None for the
            keyword arguments of a generator, whose messages name the bare parameter.
        **params: the parameters given; unknown names are refused with the list of known ones.
    """
    where = where or Where()
    out = build(cls, params, where)
    validate = getattr(out, "validate", None)
    if validate is not None:
        try:
            validate()
        except ValueError as e:
            where.fail(str(e))  # the same message, prefixed with the file it came from
    return out


@dataclass(frozen=True)
class BuildingParams:
    """Parameters of ``generate_building``; the footprint's ranges are checked by ``validate``."""

    # A string among a field's Annotated extras is its help on the command line.
    floors: Annotated[int, Check(1, 8), "storeys"] = 4
    rooms_per_floor: Annotated[int, Check(2, 16), "rooms on each floor"] = 8
    floor_height: Annotated[float, Check(2.6, 4.0), "metres"] = 3.0
    footprint: Annotated[tuple[float, float], "WIDTH,DEPTH in metres (outer faces), width "
                         "16-60 by depth 12-30"] = (28.0, 16.0)  # fmt: skip
    door_density: Annotated[float, Check(0.0, 1.0), "share of doorways with hinged doors"] = 0.6
    window_density: Annotated[float, Check(0.0, 1.0), "share of window slots glazed"] = 0.5

    def validate(self) -> None:
        check_range("footprint width", self.footprint[0], 16.0, 60.0)
        check_range("footprint depth", self.footprint[1], 12.0, 30.0)


@dataclass(frozen=True)
class ArenaParams:
    """Parameters of ``generate_arena``."""

    size: Annotated[float, Check(14.0, 60.0), "side of the square arena, metres"] = 24.0
    corner_rooms: Annotated[int, Check(0, 4), "rooms in the corners"] = 4
    pillars: Annotated[int, Check(0, 24), "pillars"] = 6
    cover: Annotated[int, Check(0, 24), "cover blocks"] = 8
    wall_height: Annotated[float, Check(2.4, 6.0), "metres"] = 3.0
