"""The observation and action contract shared by every world and backend (DESIGN.md section 4).

Plain spaces and names: nothing here depends on the simulator, so every backend can share it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import gymnasium as gym
import numpy as np

from hpsp.platform.env.features import FEATURE_NAMES

# Action branches in order, each with its named values (index 0 is always "do nothing").
ACTION_BRANCHES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("move", ("none", "forward", "back")),
    ("strafe", ("none", "left", "right")),
    ("turn", ("none", "left", "right")),
    ("look", ("none", "up", "down")),
    ("stance", ("none", "jump", "crouch", "turn180")),
    ("zoom", ("off", "on")),
    ("weapon", ("none", "attack", "reload")),
)
ACTION_NAMES = tuple(name for name, _ in ACTION_BRANCHES)
ACTION_SIZES = tuple(len(values) for _, values in ACTION_BRANCHES)
_SHAPE = (len(ACTION_SIZES),)

FEATURE_BOUND = 1e6  # no feature comes near this; finite bounds keep space checkers quiet
MAX_DEPTH_M = 120.0  # the cameras' far plane


class ObjectiveElement(NamedTuple):
    """One element of the objective vector (``objective.py`` computes it)."""

    name: str
    unit: str
    scale: float  # a typical magnitude: the learner reads value / scale
    low: float  # the observation space's bounds
    high: float
    meaning: str


# The route hint, the observation's ``objective``, in this order (docs/objective.md).
OBJECTIVE: tuple[ObjectiveElement, ...] = (
    ObjectiveElement("waypoint_sin", "", 1.0, -1.0, 1.0, "sin of the next waypoint's bearing "
                     "from the heading (+: to the left, counter-clockwise)"),
    ObjectiveElement("waypoint_cos", "", 1.0, -1.0, 1.0, "cos of that bearing (1: ahead)"),
    ObjectiveElement("path_m", "m", 20.0, 0.0, FEATURE_BOUND, "path length to the target "
                     "room's centre: straight to the waypoint, then along the graph"),
    ObjectiveElement("floor_delta", "floors", 1.0, -FEATURE_BOUND, FEATURE_BOUND,
                     "the target room's floor minus the agent's own"),
    ObjectiveElement("no_room_left", "flag", 1.0, 0.0, 1.0, "1 when no room is left to clear, "
                     "none can be reached or the world has none (every other element 0 then)"),
)  # fmt: skip
OBJECTIVE_NAMES: tuple[str, ...] = tuple(e.name for e in OBJECTIVE)
OBJECTIVE_SCALES = np.array([e.scale for e in OBJECTIVE], dtype=np.float32)
# The objective without the route hint (the arena, basic, ViZDoom), and with it once all is cleared.
NO_ROOM_LEFT = np.array([n == "no_room_left" for n in OBJECTIVE_NAMES], dtype=np.float32)


def action_space() -> gym.spaces.MultiDiscrete:
    return gym.spaces.MultiDiscrete(np.array(ACTION_SIZES, dtype=np.int64))


def observation_space(width: int, height: int, audio_samples: int, depth: bool) -> gym.spaces.Dict:
    """The Dict observation space, the same in every world and backend; its keys are in sorted
    order. ``objective`` (``OBJECTIVE``) is in every world: the route hint where the scenario
    turns it on (``[observation] objective = true``, every building scenario), "no room left"
    elsewhere. ``depth`` is an opt-in that no shipped scenario turns on."""
    spaces = {
        "audio": gym.spaces.Box(-1.0, 1.0, (2, audio_samples), np.float32),
        "features": gym.spaces.Box(
            -FEATURE_BOUND, FEATURE_BOUND, (len(FEATURE_NAMES),), np.float32
        ),
        "rgb": gym.spaces.Box(0, 255, (height, width, 3), np.uint8),
    }
    if depth:
        spaces["depth"] = gym.spaces.Box(0.0, MAX_DEPTH_M, (height, width), np.float32)
    low = np.array([e.low for e in OBJECTIVE], np.float32)
    high = np.array([e.high for e in OBJECTIVE], np.float32)
    spaces["objective"] = gym.spaces.Box(low, high, dtype=np.float32)
    return gym.spaces.Dict(dict(sorted(spaces.items())))


def check_action(action, space: gym.spaces.MultiDiscrete, who: str = "action") -> np.ndarray:
    """The action as an int64 array, or ValueError saying what is wrong with it."""
    if (
        isinstance(action, np.ndarray)
        and action.shape == _SHAPE
        and action.dtype.kind in "iu"
        and all(0 <= v < n for v, n in zip(action.tolist(), ACTION_SIZES, strict=True))
    ):
        return action.astype(np.int64, copy=False)
    try:
        a = np.asarray(action)
    except Exception as e:  # objects numpy cannot make an array of
        raise ValueError(f"{who} must be an array of {len(ACTION_SIZES)} integers: {e}") from e
    if a.shape != (len(ACTION_SIZES),) or not np.issubdtype(a.dtype, np.integer):
        raise ValueError(
            f"{who} must be {len(ACTION_SIZES)} integers for branches {list(ACTION_NAMES)} "
            f"with sizes {list(ACTION_SIZES)}, got {action!r}"
        )
    if not space.contains(a.astype(np.int64)):
        bad = [
            f"{n}={int(v)} (0-{s - 1})"
            for n, v, s in zip(ACTION_NAMES, a, ACTION_SIZES, strict=True)
            if not 0 <= v < s
        ]
        raise ValueError(f"{who} is outside the action space: {', '.join(bad)}")
    return a.astype(np.int64)


_VALUE_INDEX = {key: {v: k for k, v in enumerate(values)} for key, values in ACTION_BRANCHES}
_BRANCH_INDEX = {key: k for k, key in enumerate(ACTION_NAMES)}


def action_from_names(**values: str) -> np.ndarray:
    """An action from branch=value names, e.g. ``action_from_names(move="forward")``."""
    out = [0] * len(ACTION_BRANCHES)
    for key, value in values.items():
        index = _VALUE_INDEX.get(key)
        if index is None:
            raise ValueError(f"unknown action branch '{key}'; branches: {list(ACTION_NAMES)}")
        if value not in index:
            names = tuple(index)
            raise ValueError(f"action branch '{key}' has no value '{value}'; values: {names}")
        out[_BRANCH_INDEX[key]] = index[value]
    return np.array(out, dtype=np.int64)


# The paper's single categorical action: a listed set of combinations (MDSL-A Table 5).
DEFAULT_COMBOS: tuple[dict[str, str], ...] = (
    {},
    {"move": "forward"},
    {"move": "back"},
    {"strafe": "left"},
    {"strafe": "right"},
    {"turn": "left"},
    {"turn": "right"},
    {"look": "up"},
    {"look": "down"},
    {"weapon": "attack"},
    {"move": "forward", "weapon": "attack"},
    {"turn": "left", "weapon": "attack"},
    {"turn": "right", "weapon": "attack"},
    {"strafe": "left", "weapon": "attack"},
    {"strafe": "right", "weapon": "attack"},
    {"move": "forward", "turn": "left"},
    {"move": "forward", "turn": "right"},
    {"stance": "jump"},
    {"stance": "crouch"},
    {"stance": "crouch", "weapon": "attack"},
    {"stance": "turn180"},
    {"zoom": "on", "weapon": "attack"},
    {"weapon": "reload"},
)


def available_values(actions: Mapping[str, Sequence[str]]) -> tuple[np.ndarray, ...] | None:
    """Per branch, which of its values act (a bool array, "none" always): a scenario's
    ``[actions]`` table (``{branch: [value, ...]}``, ViZDoom's available buttons); every
    other value is played as "none". None when the table is empty: every value acts.

    Raises:
        ValueError: an unknown branch or value, named.
    """
    if not actions:
        return None
    out = []
    for key, values in ACTION_BRANCHES:
        given = actions.get(key, ())
        if isinstance(given, str) or not all(isinstance(v, str) for v in given):
            raise ValueError(f"action branch '{key}' takes a list of value names, got {given!r}")
        unknown = [v for v in given if v not in values]
        if unknown:
            raise ValueError(f"action branch '{key}' has no value {unknown}; values: {values}")
        out.append(np.array([k == 0 or v in given for k, v in enumerate(values)]))
    unknown = sorted(set(actions) - set(ACTION_NAMES))
    if unknown:
        raise ValueError(f"no action branch {unknown}; branches: {list(ACTION_NAMES)}")
    return tuple(out)


def restricted(action: np.ndarray, available: tuple[np.ndarray, ...] | None) -> np.ndarray:
    """``action`` with every value that does not act (``available_values``) played as "none"."""
    if available is None:
        return action
    return np.array([a if ok[a] else 0 for a, ok in zip(action.tolist(), available, strict=True)],
                    dtype=np.int64)  # fmt: skip


def combo_table(combos: tuple[dict[str, str], ...] = DEFAULT_COMBOS) -> np.ndarray:
    """The MultiDiscrete action of each combination, one row each (``int64``)."""
    return np.stack([action_from_names(**c) for c in combos])


class CategoricalActions(gym.ActionWrapper):
    """Offers the paper's single categorical action over a listed set of combinations."""

    def __init__(self, env: gym.Env, combos: tuple[dict[str, str], ...] = DEFAULT_COMBOS):
        super().__init__(env)
        self.combos = tuple(dict(c) for c in combos)
        self._table = combo_table(self.combos)
        self.action_space = gym.spaces.Discrete(len(self.combos))

    def action(self, action) -> np.ndarray:
        if not self.action_space.contains(action):
            raise ValueError(
                f"action must be an integer in [0, {len(self.combos) - 1}], got {action!r}"
            )
        return self._table[int(action)].copy()
