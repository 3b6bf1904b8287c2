"""Composition of a video frame: panel layout, the HUD, and putting the panels together."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from hpsp.platform.sim.commands import AgentCommand

HUD_BG_RGB = (24, 24, 28)
HUD_TEXT_RGB = (235, 235, 235)
LABEL_RGB = (255, 255, 255)


@dataclass(frozen=True)
class Rect:
    """A panel's place in the frame, pixels."""

    x: int
    y: int
    w: int
    h: int


@dataclass(frozen=True)
class Layout:
    """Where each panel goes: first person top left (two thirds of both sides), the chase
    camera and the HUD below it, the map down the right third."""

    width: int
    height: int
    first_person: Rect
    chase: Rect
    hud: Rect
    map: Rect


def _even(v: float) -> int:
    return max(2, int(v) // 2 * 2)


def layout(width: int, height: int) -> Layout:
    """The panel layout of a ``width`` x ``height`` frame."""
    fw, fh = _even(width * 2 / 3), _even(height * 2 / 3)
    cw = _even(fw / 2)
    return Layout(
        width,
        height,
        first_person=Rect(0, 0, fw, fh),
        chase=Rect(0, fh, cw, height - fh),
        hud=Rect(cw, fh, fw - cw, height - fh),
        map=Rect(fw, 0, width - fw, height),
    )


@dataclass(frozen=True)
class HudState:
    """What the HUD shows of the followed slot."""

    slot: str
    team: str
    policy: str
    health: float
    armour: float
    magazine: int
    reserve: int
    kills: int
    deaths: int
    time_s: float
    time_limit_s: float
    alive: bool
    doing: str  # "state: ..." for FSM slots, "action: ..." for the others
    outcome: str = "running"


def describe_command(command: AgentCommand | None) -> str:
    """An agent command in words (``forward turn-left attack``), ``none`` when it does nothing."""
    if command is None:
        return "none"
    words = []
    for value, plus, minus in (
        (command.forward, "forward", "back"),
        (command.strafe, "strafe-left", "strafe-right"),
        (command.turn, "turn-left", "turn-right"),
        (command.look, "look-up", "look-down"),
    ):
        if value > 0:
            words.append(plus)
        elif value < 0:
            words.append(minus)
    words += [
        name
        for name, on in (
            ("jump", command.jump),
            ("crouch", command.crouch),
            ("turn180", command.turn180),
            ("zoom", command.zoom),
            ("attack", command.attack),
            ("reload", command.reload),
        )
        if on
    ]
    return " ".join(words) or "none"


def _text(img: np.ndarray, text: str, org: tuple[int, int], scale: float, colour=HUD_TEXT_RGB):
    cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


def hud_panel(state: HudState, width: int, height: int) -> np.ndarray:
    """The HUD as an RGB panel: health, armour, ammunition, score, time, what the slot does."""
    img = np.empty((height, width, 3), np.uint8)
    img[:] = HUD_BG_RGB
    scale = height / 180 * 0.5
    line = max(8, round(height / 8))
    status = "" if state.alive else "  DEAD"
    rows = [
        f"{state.slot} ({state.team}) {state.policy}{status}",
        f"health {state.health:5.1f}   armour {state.armour:5.1f}",
        f"ammo {state.magazine} / {state.reserve}",
        f"kills {state.kills}   deaths {state.deaths}",
        f"time {state.time_s:6.2f} / {state.time_limit_s:g} s",
        state.doing,
    ]
    if state.outcome != "running":
        rows.append(f"outcome: {state.outcome}")
    x = max(4, round(width / 40))
    for k, row in enumerate(rows):
        _text(img, row, (x, line * (k + 1)), scale)
    bar_w = width - 2 * x
    y = min(height - 4, line * len(rows) + line // 2)
    frac = max(0.0, min(1.0, state.health / 100.0))
    cv2.rectangle(img, (x, y - 4), (x + bar_w, y), (70, 70, 70), -1)
    cv2.rectangle(img, (x, y - 4), (x + round(bar_w * frac), y), (200, 40, 40), -1)
    return img


def compose(
    lay: Layout,
    first_person: np.ndarray,
    chase: np.ndarray | None,
    map_panel: np.ndarray | None,
    hud: np.ndarray,
    title: str,
) -> np.ndarray:
    """The frame: every panel in its place, each labelled, the title over the first person. A
    panel given as None is left out (background): a backend without a plan has no map, one
    without a third-person camera (ViZDoom) no chase view."""
    frame = np.empty((lay.height, lay.width, 3), np.uint8)
    frame[:] = HUD_BG_RGB
    for rect, panel in (
        (lay.first_person, first_person),
        (lay.chase, chase),
        (lay.map, map_panel),
        (lay.hud, hud),
    ):
        if panel is not None:
            frame[rect.y : rect.y + rect.h, rect.x : rect.x + rect.w] = panel
    scale = lay.height / 540 * 0.5
    pad = max(4, round(lay.height / 60))
    _text(frame, title, (pad, 2 * pad + 4), scale, LABEL_RGB)
    if chase is not None:
        _text(frame, "chase", (lay.chase.x + pad, lay.chase.y + 2 * pad + 4), scale, LABEL_RGB)
    return frame
