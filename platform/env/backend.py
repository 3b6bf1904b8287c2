"""The backend protocol: what the Gymnasium, PettingZoo and dm_env faces need from a scenario.

A backend runs one scenario: every slot in lockstep, the learned ones driven through ``step``.
``make_backend`` picks the backend by the scenario's world kind, importing it only when asked
for (an optional engine, such as ViZDoom, costs nothing until a scenario names it).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from importlib import import_module
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from hpsp.platform.env.scenario import Scenario
from hpsp.platform.vizdoom.params import WORLD_KIND as VIZDOOM
from hpsp.platform.world import WORLD_KINDS

Observation = dict[str, np.ndarray]
StepResult = tuple[
    dict[str, Observation],  # observations of the learned slots
    dict[str, float],  # rewards
    dict[str, bool],  # terminated
    dict[str, bool],  # truncated
    dict[str, dict[str, Any]],  # infos
]
HOOK_EVENTS = ("episode_start", "tick", "step", "episode_end")


@runtime_checkable
class Backend(Protocol):
    """A running scenario, as the environment faces see it.

    Attributes:
        scenario: the scenario it runs.
        observation_space, action_space: the shared contract (``spaces``), equal in every backend.
        learned: the learned slots, in slot order; ``step`` takes one action for each.
        slot_names: every slot, in order.
        done: the episode is over (``step`` needs a ``reset`` first).
        seed: the seed of the running episode.
    """

    scenario: Scenario
    observation_space: gym.spaces.Dict
    action_space: gym.spaces.MultiDiscrete
    learned: list[str]
    slot_names: list[str]
    done: bool
    seed: int | None

    def reset(self, seed: int | None = None, episode: int | None = None) -> dict[str, Observation]:
        """Starts an episode; ``episode`` (its index in a series) picks the layout."""
        ...

    def step(self, actions: Mapping[str, Any]) -> StepResult:
        """One agent step; the last infos carry ``metrics`` when the episode ends."""
        ...

    def metrics(self, slot: str) -> dict[str, Any]: ...

    def render_view(self, width: int = 320, height: int = 240, slot: str | None = None):
        """An RGB third-person view of ``slot`` (default: the first learned slot)."""
        ...

    def add_hook(self, event: str, fn: Callable[[Any], None]) -> None:
        """Calls ``fn(backend)`` at every ``event`` of ``HOOK_EVENTS``, across rebuilds."""
        ...

    def close(self) -> None: ...


# world kind -> "module:class" of its backend, imported when first asked for
BACKENDS: dict[str, str] = {kind: "hpsp.platform.env.match:Match" for kind in WORLD_KINDS}
BACKENDS[VIZDOOM] = "hpsp.platform.vizdoom.backend:VizdoomBackend"  # the extra hpsp[vizdoom]


def make_backend(scenario: Scenario, **options: Any) -> Backend:
    """The backend for ``scenario``'s world kind (``options`` go to its constructor:
    ``extra_observed``, ``policies``)."""
    target = BACKENDS.get(scenario.world)
    if target is None:
        raise ValueError(
            f"scenario '{scenario.name}': no backend for world '{scenario.world}'; "
            f"worlds: {sorted(BACKENDS)}"
        )
    module, _, name = target.partition(":")
    return getattr(import_module(module), name)(scenario, **options)
