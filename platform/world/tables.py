"""Loading and validating the TOML tables in assets/ (materials, weapons, ...)."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any


class TableError(ValueError):
    """A table entry is missing a field or has a value outside its range."""


@dataclass(frozen=True)
class Field:
    """One field of a table entry: its type, its allowed range and, for lists, its length."""

    name: str
    kind: type  # float, int, str or list
    low: float = -math.inf
    high: float = math.inf
    length: int | None = None
    choices: tuple[str, ...] = ()


def asset_path(name: str) -> Path:
    """Path of a file shipped in the hpsp.assets package."""
    return Path(str(resources.files("hpsp.assets").joinpath(name)))


def find_asset(folder: str, name_or_path: str | Path, what: str, listing: str) -> Path:
    """A shipped ``assets/<folder>/<name>.toml`` by name, or a user's ``.toml`` file by path.

    Raises:
        ValueError: an unknown name (listing the shipped ones) or a missing file.
    """
    path = Path(name_or_path)
    if path.suffix != ".toml":
        names = sorted(p.stem for p in asset_path(folder).glob("*.toml"))
        path = asset_path(f"{folder}/{name_or_path}.toml")
        if not path.exists():
            raise ValueError(
                f"unknown {what} '{name_or_path}'; {listing}: {names} (or give the path of a "
                ".toml file)"
            )
    if not path.exists():
        raise ValueError(f"{what} file '{path}' does not exist")
    return path


def load_table(
    table: str, path: Path | None, fields: tuple[Field, ...]
) -> dict[str, dict[str, Any]]:
    """Reads a TOML table of entries and checks every field of every entry.

    Args:
        table: the table's name, used in error messages ("materials").
        path: the TOML file; None loads ``assets/<table>.toml``.
        fields: the schema every entry must follow; unknown fields are errors too.

    Raises:
        TableError: naming the table, the entry and the field.
    """
    path = asset_path(f"{table}.toml") if path is None else Path(path)
    with open(path, "rb") as f:
        raw = tomllib.load(f)
    if not raw:
        raise TableError(f"table '{table}' ({path}) has no entries")
    known = {f.name for f in fields}
    out: dict[str, dict[str, Any]] = {}
    for entry, values in raw.items():
        where = f"table '{table}', entry '{entry}'"
        if not isinstance(values, dict):
            raise TableError(f"{where}: expected a [section] of fields")
        unknown = sorted(set(values) - known)
        if unknown:
            raise TableError(f"{where}: unknown field '{unknown[0]}' (known: {sorted(known)})")
        out[entry] = {f.name: _check(where, f, values) for f in fields}
    return out


def _check(where: str, field: Field, values: dict[str, Any]) -> Any:
    if field.name not in values:
        raise TableError(f"{where}: missing field '{field.name}'")
    value = values[field.name]
    if field.kind is str:
        if not isinstance(value, str):
            raise TableError(f"{where}, field '{field.name}': expected a string, got {value!r}")
        if field.choices and value not in field.choices:
            raise TableError(
                f"{where}, field '{field.name}': {value!r} is not one of {list(field.choices)}"
            )
        return value
    items = value if field.kind is list else [value]
    if field.kind is list and (
        not isinstance(value, list) or (field.length and len(value) != field.length)
    ):
        raise TableError(
            f"{where}, field '{field.name}': expected a list of {field.length} numbers, "
            f"got {value!r}"
        )
    for item in items:
        if isinstance(item, bool) or not isinstance(item, int | float):
            raise TableError(f"{where}, field '{field.name}': expected a number, got {item!r}")
        if field.kind is int and not isinstance(item, int):
            raise TableError(f"{where}, field '{field.name}': expected an integer, got {item!r}")
        if not field.low <= item <= field.high:
            raise TableError(
                f"{where}, field '{field.name}': {item!r} is outside [{field.low}, {field.high}]"
            )
    if field.kind is list:
        return tuple(float(v) for v in value)
    return field.kind(value)
