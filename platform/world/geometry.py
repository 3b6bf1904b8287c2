"""Helpers that turn walls with openings and slabs with holes into plan surfaces."""

from __future__ import annotations

from dataclasses import dataclass

from hpsp.platform.world.plan import Surface

MIN_PIECE_M = 1e-3


@dataclass(frozen=True)
class Opening:
    """A hole in a wall: ``along`` is its centre along the wall; heights are above its base."""

    along: float
    width: float
    bottom: float
    top: float
    pane: str | None = None  # name of the pane surface filling it (windows)
    pane_material: str = "glass"


class SurfaceList(list):
    """The surfaces of a plan under construction, with box-emitting helpers."""

    def box(self, name: str, kind: str, lo, hi, material: str, floor: int) -> None:
        """Adds the axis-aligned box between corners ``lo`` and ``hi``; empty boxes are skipped."""
        if any(h - lo_ < MIN_PIECE_M for lo_, h in zip(lo, hi, strict=True)):
            return
        center = tuple(round((a + b) / 2, 6) for a, b in zip(lo, hi, strict=True))
        half = tuple(round((b - a) / 2, 6) for a, b in zip(lo, hi, strict=True))
        self.append(Surface(name, kind, center, half, material, floor))

    def wall(
        self,
        name: str,
        axis: str,
        fixed: float,
        start: float,
        end: float,
        z0: float,
        z1: float,
        thickness: float,
        material: str,
        floor: int,
        openings: list[Opening] = (),
    ) -> None:
        """A wall along ``axis`` ("x" or "y") at ``fixed`` on the other axis, with openings cut out.

        Solid pieces fill between openings; each opening leaves a piece below (a sill) and above
        (a lintel), and windows get their pane.
        """
        t = thickness / 2

        def emit(piece_name, a0, a1, h0, h1, kind="wall", mat=material, half_thick=t):
            if axis == "x":
                lo, hi = (a0, fixed - half_thick, h0), (a1, fixed + half_thick, h1)
            else:
                lo, hi = (fixed - half_thick, a0, h0), (fixed + half_thick, a1, h1)
            self.box(piece_name, kind, lo, hi, mat, floor)

        cursor, piece = start, 0
        for i, op in enumerate(sorted(openings, key=lambda o: o.along)):
            a0, a1 = op.along - op.width / 2, op.along + op.width / 2
            if a0 < cursor - 1e-9 or a1 > end + 1e-9:
                raise ValueError(f"opening {i} of wall '{name}' overlaps another or the wall end")
            emit(f"{name}/seg{piece}", cursor, a0, z0, z1)
            piece += 1
            emit(f"{name}/op{i}_below", a0, a1, z0, z0 + op.bottom)
            emit(f"{name}/op{i}_above", a0, a1, z0 + op.top, z1)
            if op.pane:
                emit(op.pane, a0, a1, z0 + op.bottom, z0 + op.top, "pane", op.pane_material, 0.01)
            cursor = a1
        emit(f"{name}/seg{piece}", cursor, end, z0, z1)

    def slab(
        self, name: str, kind: str, rect, hole, z0: float, z1: float, material: str, floor: int
    ) -> None:
        """A horizontal slab over ``rect`` (x0, y0, x1, y1) minus the rectangle ``hole``."""
        x0, y0, x1, y1 = rect
        if hole is None:
            self.box(name, kind, (x0, y0, z0), (x1, y1, z1), material, floor)
            return
        hx0, hy0, hx1, hy1 = hole
        self.box(f"{name}/w", kind, (x0, y0, z0), (hx0, y1, z1), material, floor)
        self.box(f"{name}/e", kind, (hx1, y0, z0), (x1, y1, z1), material, floor)
        self.box(f"{name}/s", kind, (hx0, y0, z0), (hx1, hy0, z1), material, floor)
        self.box(f"{name}/n", kind, (hx0, hy1, z0), (hx1, y1, z1), material, floor)
