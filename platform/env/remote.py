"""Remote simulation: a scenario served from a Ray actor behind the Gymnasium API, and the Ray
connection hpsp makes (a local cluster on loopback with no dashboard, unless told an address).

A policy in one process (or on one machine) drives a simulation in another, as the paper's
middleware did. Ray is an optional extra (``pip install 'hpsp[ray]'``), imported only here and
only when asked for.
"""

from __future__ import annotations

import os
import re
import socket
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

INSTALL = "pip install 'hpsp[ray]'"
# Ray 2.60 turns a node address of 127.0.0.1 into the machine's routable one, and then listens
# on every interface; with this off (its switch for laptops) it keeps loopback, and its servers
# listen on 127.0.0.1 only. Read when ray is imported, by this process and the cluster's.
_LOOPBACK_SWITCH = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
_ADDRESS = re.compile(r"^(auto|[A-Za-z0-9_.\-]+:\d{1,5}|\[[0-9A-Fa-f:]+\]:\d{1,5})$")


def require_ray():
    """The ``ray`` module, or ImportError saying what to install."""
    try:
        import ray
    except ImportError as e:
        raise ImportError(f"Ray is not installed: {INSTALL}") from e
    return ray


def check_address(address: str) -> str:
    """``address`` when it is ``auto`` or ``HOST:PORT``, else ValueError naming the forms."""
    if not _ADDRESS.match(address):
        raise ValueError(
            f"address must be 'auto' or HOST:PORT (e.g. 10.0.0.5:6379), got '{address}'"
        )
    return address


def init_ray(address: str | None = None, num_cpus: int | None = None) -> bool:
    """Connects this process to Ray, once (a second call keeps the first connection).

    Args:
        address: ``auto`` (the cluster ``ray start`` left on this machine) or ``HOST:PORT`` of
            a cluster's head; None starts a local cluster that listens on loopback only, with
            no dashboard and no usage reporting.
        num_cpus: the local cluster's CPUs (default: this machine's); not with ``address``.

    Returns:
        Whether this call started a local cluster (its caller then shuts it down).

    Raises:
        ImportError: Ray is not installed.
        ValueError: a malformed address, or ``num_cpus`` with an address.
        ConnectionError: no cluster at ``address``.
    """
    if address is not None:
        check_address(address)
        if num_cpus is not None:
            raise ValueError("num_cpus is the local cluster's: not with an address")
    else:
        os.environ[_LOOPBACK_SWITCH] = "0"
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    imported = "ray" in sys.modules
    ray = require_ray()
    if ray.is_initialized():
        return False
    if address is not None:
        if address != "auto":
            _probe(address)
        ray.init(address=address)
        return False
    if imported:  # ray read the switch before it was set: set what it read
        from ray._private import ray_constants

        ray_constants.ENABLE_RAY_CLUSTER = False
    ray.init(num_cpus=num_cpus, include_dashboard=False, _node_ip_address="127.0.0.1")
    gcs = ray.get_runtime_context().gcs_address
    if not gcs.startswith("127."):
        ray.shutdown()
        raise RuntimeError(f"the local Ray cluster would listen on {gcs}, not on loopback")
    return True


def _probe(address: str, timeout_s: float = 5.0) -> None:
    """ConnectionError unless something listens at ``HOST:PORT`` (Ray itself would retry for a
    minute before it says so)."""
    host, _, port = address.rpartition(":")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as e:
        raise ConnectionError(f"no Ray cluster answers at {address}: {e}") from e


class EnvServer:
    """What the Ray actor holds: one ``HpspEnv``, stepped on request."""

    def open(
        self, scenario: str | Path, render_mode: str | None, overrides: dict[str, Any]
    ) -> dict[str, Any]:
        """Builds the env (not in the constructor: an error there would kill the actor and
        reach the caller as its death, not as the scenario's own error); returns its spaces
        and names."""
        os.environ["LP_NUM_THREADS"] = "0"  # before the first GL context: one core per actor
        from hpsp.platform.env.gym_env import HpspEnv

        self.env = env = HpspEnv(scenario, render_mode=render_mode, **overrides)
        return {
            "observation_space": env.observation_space,
            "action_space": env.action_space,
            "metadata": env.metadata,
            "slot": env.slot,
            "scenario": env.scenario,
            "feature_names": env.feature_names,
            "action_names": env.action_names,
        }

    def reset(self, seed: int | None, options: dict | None):
        return self.env.reset(seed=seed, options=options)

    def step(self, action: np.ndarray):
        return self.env.step(action)

    def render(self) -> np.ndarray | None:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


class RemoteEnv(gym.Env):
    """A scenario as a Gymnasium env whose simulation runs in a Ray actor (one CPU), anywhere
    on the cluster; same spaces, names and results as ``HpspEnv`` with the same arguments.

    Observations come back as numpy arrays that Ray deserialises without a copy (an 84x84
    observation, about 41 KB, inlined in the reply; larger ones through the node's
    shared-memory object store), so they arrive read-only: copy one before writing into it.

    Args:
        scenario: a shipped scenario name or the path of a scenario TOML file (on the node
            that runs the actor).
        render_mode: None or "rgb_array".
        actor_options: Ray actor options (``num_cpus``, ``resources``, ``scheduling_strategy``)
            to place the simulation.
        **overrides: scenario overrides, as ``HpspEnv`` takes them.
    """

    def __init__(
        self,
        scenario: str | Path = "arena-deathmatch",
        render_mode: str | None = None,
        actor_options: dict[str, Any] | None = None,
        **overrides: Any,
    ):
        ray = require_ray()
        init_ray()
        self._ray = ray
        options = {"num_cpus": 1} | dict(actor_options or {})
        self._server = ray.remote(EnvServer).options(**options).remote()
        try:  # the env's own error (an unknown scenario, a bad override) is raised here
            described = ray.get(self._server.open.remote(scenario, render_mode, overrides))
        except Exception:
            ray.kill(self._server)
            raise
        self.observation_space = described["observation_space"]
        self.action_space = described["action_space"]
        self.metadata = described["metadata"]
        self.slot = described["slot"]
        self.scenario = described["scenario"]
        self.feature_names = described["feature_names"]
        self.action_names = described["action_names"]
        self.render_mode = render_mode

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)  # the stream that matters is the actor's, seeded the same
        return self._ray.get(self._server.reset.remote(seed, options))

    def step(self, action):
        return self._ray.get(self._server.step.remote(np.asarray(action)))

    def render(self) -> np.ndarray | None:
        return self._ray.get(self._server.render.remote())

    def close(self) -> None:
        if self._server is not None:
            self._ray.get(self._server.close.remote())
            self._ray.kill(self._server)
            self._server = None
