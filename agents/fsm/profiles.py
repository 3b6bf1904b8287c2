"""Skill profiles of FSM agents (``assets/fsm/*.toml``): reaction, aim, bursts, nerve, hearing."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hpsp.platform.world.tables import Field, TableError, asset_path, find_asset, load_table

PROFILE_FIELDS = (
    Field("reaction_time_s", float, 0.0, 3.0),
    Field("aim_error_deg", float, 0.0, 30.0),
    Field("burst_rounds", int, 1, 100),
    Field("burst_pause_s", float, 0.0, 3.0),
    Field("aggressiveness", float, 0.0, 1.0),
    Field("hearing_range_m", float, 0.0, 200.0),
    Field("evade_health", float, 0.0, 100.0),
    Field("reload_below", float, 0.0, 1.0),
)
PROFILE_TABLE = "profile"  # the one [section] of a profile file


@dataclass(frozen=True)
class Profile:
    """How well an FSM agent fights; see the comments in ``assets/fsm/normal.toml``."""

    name: str
    reaction_time_s: float
    aim_error_deg: float
    burst_rounds: int
    burst_pause_s: float
    aggressiveness: float
    hearing_range_m: float
    evade_health: float
    reload_below: float


def profile_names() -> list[str]:
    """Names of the shipped profiles (stems of ``assets/fsm/*.toml``)."""
    return sorted(p.stem for p in asset_path("fsm").glob("*.toml"))


def load_profile(name_or_path: str | Path) -> Profile:
    """A shipped profile by name (``easy``, ``normal``, ``hard``) or a profile file by path.

    Raises:
        ValueError: an unknown profile name (listing those that exist) or a missing file.
        TableError: a missing, unknown or out-of-range field (naming the file and the field).
    """
    path = find_asset("fsm", name_or_path, "FSM profile", "profiles")
    table = load_table(str(path), path, PROFILE_FIELDS)
    if set(table) != {PROFILE_TABLE}:
        raise TableError(
            f"FSM profile '{path}': expected exactly one [{PROFILE_TABLE}] section, "
            f"got {sorted(table)}"
        )
    return Profile(name=path.stem, **table[PROFILE_TABLE])
