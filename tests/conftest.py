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


def assert_same_training_state(saved: dict, reloaded: dict) -> None:
    """Two training checkpoints hold the same counters, weights and optimiser state (a resume
    that had nothing left to do wrote back what it loaded)."""
    import torch

    assert reloaded["frames"] == saved["frames"] and reloaded["updates"] == saved["updates"]
    for k, v in saved["model"].items():
        assert torch.equal(v, reloaded["model"][k]), k
    for key, state in saved["optimizer"]["state"].items():
        for name, value in state.items():
            assert torch.equal(value, reloaded["optimizer"]["state"][key][name]), (key, name)


MINIMAL_SCENARIO = """
name = "mine"
world = "arena"
time_limit_s = 5.0
[[slots]]
name = "me"
team = "blue"
policy = "learned"
[[slots]]
name = "bot"
team = "red"
count = 2
policy = "random"
"""


@pytest.fixture
def install_policies(tmp_path, monkeypatch):
    """Installs a package whose ``hpsp.policies`` entry points are ``{name: "module:factory"}``
    and whose module source is given, as ``pip install`` would (a dist-info on sys.path)."""
    import sys

    installed = []

    def install(module: str, source: str, entries: dict[str, str]) -> None:
        dist = tmp_path / f"{module}-1.0.dist-info"
        dist.mkdir()
        (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module}\nVersion: 1.0\n")
        lines = "".join(f"{name} = {target}\n" for name, target in entries.items())
        (dist / "entry_points.txt").write_text(f"[hpsp.policies]\n{lines}")
        (tmp_path / f"{module}.py").write_text(source)
        monkeypatch.syspath_prepend(str(tmp_path))
        installed.append(module)

    yield install
    for module in installed:
        sys.modules.pop(module, None)


def pytest_collection_modifyitems(items):
    """Under pytest-xdist (``make test``), the tests that use the session's Ray cluster run on one
    worker (``--dist loadgroup``), so the machine starts one cluster, not one per worker."""
    for item in items:
        if "ray_cluster" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("ray"))


@pytest.fixture(scope="session")
def ray_cluster():
    """One local cluster for the test session (loopback, 2 CPUs, no dashboard)."""
    from hpsp.platform.env.remote import init_ray

    started = init_ray(num_cpus=2)
    import ray

    yield ray
    if started:
        ray.shutdown()
