"""The two tables between hpsp's contract and ViZDoom: actions onto buttons, game variables
onto features (units converted here and nowhere else).

Plain data: importing it does not import vizdoom (buttons and variables are named by string).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from hpsp.platform.env.features import FEATURE_NAMES
from hpsp.platform.env.spaces import ACTION_BRANCHES
from hpsp.platform.timebase import TICK_HZ
from hpsp.platform.world.body import LOOK_RATE_RADPS, TURN_RATE_RADPS

# One Doom map unit in metres: the player, 56 units tall, stands 1.75 m (32 units a metre).
M_PER_UNIT = 1.0 / 32.0
# hpsp's bodies turn and look at constant rates; ViZDoom's delta buttons take degrees a tic.
TURN_DEG_PER_TIC = math.degrees(TURN_RATE_RADPS) / TICK_HZ
LOOK_DEG_PER_TIC = math.degrees(LOOK_RATE_RADPS) / TICK_HZ


class Press(NamedTuple):
    """What one value of an action branch holds down for every tic of the step."""

    branch: str
    value: str
    button: str  # a vizdoom.Button name
    amount: float  # 1 for a key; degrees a tic for a delta button


# Every non-"none" value of every branch (spaces.ACTION_BRANCHES), in branch order. ViZDoom's
# TURN_LEFT_RIGHT_DELTA turns right for positive degrees; LOOK_UP_DOWN_DELTA looks up for
# positive degrees (both measured). TURN180 is ZDoom's quick turn, spread over 8 tics as hpsp's
# takes a quarter second. ZOOM and RELOAD are pressed, but Doom's weapons neither zoom nor reload.
PRESSES: tuple[Press, ...] = (
    Press("move", "forward", "MOVE_FORWARD", 1.0),
    Press("move", "back", "MOVE_BACKWARD", 1.0),
    Press("strafe", "left", "MOVE_LEFT", 1.0),
    Press("strafe", "right", "MOVE_RIGHT", 1.0),
    Press("turn", "left", "TURN_LEFT_RIGHT_DELTA", -TURN_DEG_PER_TIC),
    Press("turn", "right", "TURN_LEFT_RIGHT_DELTA", TURN_DEG_PER_TIC),
    Press("look", "up", "LOOK_UP_DOWN_DELTA", LOOK_DEG_PER_TIC),
    Press("look", "down", "LOOK_UP_DOWN_DELTA", -LOOK_DEG_PER_TIC),
    Press("stance", "jump", "JUMP", 1.0),
    Press("stance", "crouch", "CROUCH", 1.0),
    Press("stance", "turn180", "TURN180", 1.0),
    Press("zoom", "on", "ZOOM", 1.0),
    Press("weapon", "attack", "ATTACK", 1.0),
    Press("weapon", "reload", "RELOAD", 1.0),
)
BUTTONS: tuple[str, ...] = tuple(dict.fromkeys(p.button for p in PRESSES))

_BUTTON_INDEX = {b: k for k, b in enumerate(BUTTONS)}
# (branch index, value index) -> (button index, amount)
_PRESS_AT = {
    (k, values.index(p.value)): (_BUTTON_INDEX[p.button], p.amount)
    for k, (branch, values) in enumerate(ACTION_BRANCHES)
    for p in PRESSES
    if p.branch == branch
}
_BUTTON_ROWS: dict[tuple[int, ...], list[float]] = {}  # one row per action seen: at most 1,944


def buttons_of(action: np.ndarray) -> list[float]:
    """The button values of a checked MultiDiscrete action, in ``BUTTONS`` order."""
    key = tuple(action.tolist())
    row = _BUTTON_ROWS.get(key)
    if row is None:
        row = [0.0] * len(BUTTONS)
        for k, v in enumerate(key):
            if v:
                button, amount = _PRESS_AT[(k, v)]
                row[button] = amount
        _BUTTON_ROWS[key] = row
    return row


class Conversion(NamedTuple):
    """Where one hpsp feature comes from: ``variable * factor``, or derived (variable None)."""

    variable: str | None  # a vizdoom.GameVariable name
    factor: float
    note: str


_DEG = math.pi / 180.0
_MPS_PER_UNIT_PER_TIC = M_PER_UNIT * TICK_HZ

# Every feature of features.FEATURES, in its order. The derived ones are filled by the backend
# as the note says; a feature ViZDoom lacks is always filled the same way, never left out.
FEATURE_CONVERSIONS: dict[str, Conversion] = {
    "kills": Conversion(None, 1.0, "KILLCOUNT (monsters) plus each rise of FRAGCOUNT (bots)"),
    "hits": Conversion("HITCOUNT", 1.0, "hits on monsters and players"),
    "health": Conversion("HEALTH", 1.0, "Doom's points: 100 at spawn, up to 200 with bonuses"),
    "armor": Conversion("ARMOR", 1.0, "Doom's armour points"),
    "ammo": Conversion("SELECTED_WEAPON_AMMO", 1.0, "rounds of the selected weapon"),
    "pos_x": Conversion("POSITION_X", M_PER_UNIT, "map units"),
    "pos_y": Conversion("POSITION_Y", M_PER_UNIT, "map units"),
    "pos_z": Conversion("POSITION_Z", M_PER_UNIT, "map units, feet"),
    "yaw": Conversion("ANGLE", _DEG, "degrees counter-clockwise from +x, wrapped to (-pi, pi]"),
    "pitch": Conversion("PITCH", -_DEG, "degrees, Doom's + looks down"),
    "roll": Conversion("ROLL", _DEG, "degrees"),
    "vel_x": Conversion("VELOCITY_X", _MPS_PER_UNIT_PER_TIC, "map units a tic"),
    "vel_y": Conversion("VELOCITY_Y", _MPS_PER_UNIT_PER_TIC, "map units a tic"),
    "vel_z": Conversion("VELOCITY_Z", _MPS_PER_UNIT_PER_TIC, "map units a tic"),
    "magazine": Conversion(None, 1.0, "= ammo: Doom's weapons have no magazine"),
    "reloading": Conversion(None, 0.0, "always 0: Doom's weapons do not reload"),
    "zoomed": Conversion(None, 0.0, "always 0: Doom's weapons do not zoom"),
    "crouched": Conversion(None, 1.0, "1 while the step's action crouches (no game variable)"),
    "deaths": Conversion("DEATHCOUNT", 1.0, "deaths this episode"),
    "time_left_s": Conversion(None, 1.0, "time limit less the episode's tics / 35"),
}
if tuple(FEATURE_CONVERSIONS) != FEATURE_NAMES:
    raise AssertionError("FEATURE_CONVERSIONS must list features.FEATURE_NAMES in order")

# What the backend reads besides the direct features: counters for rewards and metrics.
COUNTER_VARIABLES = (
    "KILLCOUNT",
    "FRAGCOUNT",
    "DAMAGECOUNT",
    "DAMAGE_TAKEN",
    "HITS_TAKEN",
    "SELECTED_WEAPON",
    "DEAD",
)
DIRECT = [(k, c) for k, c in enumerate(FEATURE_CONVERSIONS.values()) if c.variable is not None]
GAME_VARIABLES: tuple[str, ...] = tuple(
    dict.fromkeys([c.variable for _, c in DIRECT] + list(COUNTER_VARIABLES))
)
VARIABLE_INDEX = {v: k for k, v in enumerate(GAME_VARIABLES)}
# Vectorised direct conversion: features[DIRECT_FEATURES] = variables[DIRECT_SOURCES] * factors.
DIRECT_FEATURES = np.array([k for k, _ in DIRECT], dtype=np.int64)
DIRECT_SOURCES = np.array([VARIABLE_INDEX[c.variable] for _, c in DIRECT], dtype=np.int64)
DIRECT_FACTORS = np.array([c.factor for _, c in DIRECT], dtype=np.float64)


def wrap_angle(rad: float) -> float:
    """An angle wrapped to (-pi, pi]."""
    out = math.remainder(rad, 2.0 * math.pi)
    return math.pi if out == -math.pi else out
