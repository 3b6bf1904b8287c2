"""Shared test helpers: small hand-made worlds with physical meaning."""

from __future__ import annotations

import pytest

from hpsp.platform.world.plan import Plan, Surface, open_ground


def flat_plan(size: float = 30.0, surfaces: list[Surface] = ()) -> Plan:
    """A square concrete ground with the given extra surfaces (and no walls unless given)."""
    return open_ground(size, surfaces)


@pytest.fixture
def make_flat_plan():
    return flat_plan
