"""The surface material table: look, friction, ballistic and acoustic numbers per material."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

from hpsp.platform.world.tables import Field, load_table

TEXTURE_PATTERNS = ("noise", "brick", "panel", "grain", "glass", "plate")

MATERIAL_FIELDS = (
    Field("rgba", list, 0.0, 1.0, length=4),
    Field("texture", str, choices=TEXTURE_PATTERNS),
    Field("texture_size_m", float, 0.05, 20.0),
    Field("friction", list, 0.0, 5.0, length=3),
    Field("density_kgm3", float, 1.0, 25000.0),
    Field("penetration_j_per_mm", float, 0.0, 1e5),
    Field("deflection_deg", float, 0.0, 45.0),
    Field("transmission_loss_db", float, 0.0, 120.0),
    Field("transmission_cutoff_hz", float, 20.0, 20000.0),
    Field("absorption", float, 0.0, 1.0),
)


@dataclass(frozen=True)
class Material:
    """One row of ``assets/materials.toml``; see the comments there for units."""

    name: str
    index: int
    rgba: tuple[float, float, float, float]
    texture: str
    texture_size_m: float
    friction: tuple[float, float, float]
    density_kgm3: float
    penetration_j_per_mm: float
    deflection_deg: float
    transmission_loss_db: float
    transmission_cutoff_hz: float
    absorption: float


class MaterialTable:
    """Materials by name, in table order (the index is stable for a given table)."""

    def __init__(self, materials: list[Material]):
        self._by_name = {m.name: m for m in materials}
        self.materials = tuple(materials)

    def __getitem__(self, name: str) -> Material:
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(
                f"unknown material '{name}'; known materials: {sorted(self._by_name)}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __iter__(self):
        return iter(self.materials)

    def __len__(self) -> int:
        return len(self.materials)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.materials)


def load_materials(path: Path | str | None = None) -> MaterialTable:
    """Loads and validates a material table (default: the shipped ``assets/materials.toml``)."""
    rows = load_table("materials", Path(path) if path else None, MATERIAL_FIELDS)
    return MaterialTable(
        [Material(name=n, index=i, **row) for i, (n, row) in enumerate(rows.items())]
    )


@cache
def default_materials() -> MaterialTable:
    """The shipped table, loaded once per process."""
    return load_materials()
