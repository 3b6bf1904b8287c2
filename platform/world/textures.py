"""Procedural material textures, generated deterministically from the material's name."""

from __future__ import annotations

import zlib

import cv2
import numpy as np

from hpsp.platform.world.materials import Material

TEXTURE_SIZE_PX = 64


def make_texture(material: Material, size: int = TEXTURE_SIZE_PX) -> np.ndarray:
    """An RGB uint8 (size, size, 3) tile for the material's pattern, seamless when repeated."""
    rng = np.random.default_rng(zlib.crc32(material.name.encode()))
    base = np.array(material.rgba[:3], dtype=np.float64)
    y, x = np.mgrid[0:size, 0:size] / size
    pattern = material.texture
    if pattern == "noise":
        shade = (
            1.0
            + 0.18 * (_tiled_noise(rng, size, 8) - 0.5)
            + 0.08 * (rng.random((size, size)) - 0.5)
        )
    elif pattern == "brick":
        rows = 4
        row = np.floor(y * rows)
        offset = (row % 2) * 0.5
        u = (x * 2 + offset) % 1.0
        v = (y * rows) % 1.0
        mortar = (u < 0.06) | (v < 0.1)
        shade = np.where(
            mortar,
            1.6,
            1.0
            + 0.15
            * (
                rng.random((rows, 2))[
                    row.astype(int) % rows, (np.floor(x * 2 + offset) % 2).astype(int)
                ]
                - 0.5
            ),
        )
        shade = shade + 0.06 * (rng.random((size, size)) - 0.5)
    elif pattern == "panel":
        seam = x < 1.5 / size
        shade = np.where(seam, 0.85, 1.0) + 0.03 * (rng.random((size, size)) - 0.5)
    elif pattern == "grain":
        phase = rng.random() * 2 * np.pi
        shade = (
            1.0
            + 0.12 * np.sin(2 * np.pi * 6 * y + 0.8 * np.sin(2 * np.pi * x + phase))
            + 0.05 * (rng.random((size, size)) - 0.5)
        )
    elif pattern == "glass":
        shade = 1.0 + 0.15 * np.clip(1.0 - np.abs(x - y) * 6, 0, 1)
    else:  # plate
        shade = 1.0 + 0.06 * (np.repeat(rng.random((size, 1)), size, axis=1) - 0.5)
        rivet = ((x * 4 % 1 - 0.5) ** 2 + (y * 4 % 1 - 0.5) ** 2) < 0.01
        shade = np.where(rivet, 1.3, shade)
    rgb = np.clip(base[None, None, :] * shade[..., None], 0.0, 1.0)
    return np.round(rgb * 255).astype(np.uint8)


def texture_png(material: Material, size: int = TEXTURE_SIZE_PX) -> bytes:
    """The texture as PNG bytes (deterministic: same material, same bytes)."""
    ok, buf = cv2.imencode(".png", make_texture(material, size)[:, :, ::-1])
    if not ok:
        raise RuntimeError(f"could not encode the texture of material '{material.name}'")
    return buf.tobytes()


def _tiled_noise(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """Smooth value noise in [0, 1] that wraps at the tile edges."""
    grid = rng.random((cells, cells))
    grid = np.concatenate([grid, grid[:1]], axis=0)
    grid = np.concatenate([grid, grid[:, :1]], axis=1)
    up = cv2.resize(
        grid, (size + size // cells, size + size // cells), interpolation=cv2.INTER_CUBIC
    )
    return np.clip(up[:size, :size], 0.0, 1.0)
