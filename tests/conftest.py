"""Shared test helpers: small hand-made worlds with physical meaning."""

from __future__ import annotations

import pytest

from hpsp.platform.world.plan import Plan, Surface


def flat_plan(size: float = 30.0, surfaces: list[Surface] = ()) -> Plan:
    """A square concrete floor with the given extra surfaces (and no walls unless given)."""
    floor = Surface(
        "floor", "floor", (size / 2, size / 2, -0.1), (size / 2, size / 2, 0.1), "concrete", 0
    )
    return Plan(
        kind="arena",
        seed=0,
        params={},
        floor_height=3.0,
        floors=1,
        bounds=(0.0, 0.0, size, size),
        surfaces=[floor, *surfaces],
    )


@pytest.fixture
def make_flat_plan():
    return flat_plan
