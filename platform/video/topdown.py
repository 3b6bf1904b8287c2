"""The top-down map of a video: a floor plan with doors as they stand, agents, trails, tracers."""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from hpsp.platform.env.slots import TEAM_COLOURS
from hpsp.platform.sim.events import Event
from hpsp.platform.timebase import TICK_S
from hpsp.platform.world.compile import World
from hpsp.platform.world.export import MARGIN_PX, PX_PER_M, floor_plan_image
from hpsp.platform.world.plan import NavGraph, Plan

TRAIL_S = 6.0  # how far back a trail reaches; it fades to nothing over that time
TRACER_S = 0.3  # how long a shot's line stays drawn
DEAD_RGB = (60, 60, 60)
TRACER_RGB = (255, 190, 0)
TITLE_BAND_PX = 20  # floor_plan_image's title line, above its plan area


def team_rgb(team_id: int) -> tuple[int, int, int]:
    """A team's colour as 0-255 RGB: the colour its bodies wear."""
    r, g, b, _ = TEAM_COLOURS[team_id % len(TEAM_COLOURS)]
    return round(r * 255), round(g * 255), round(b * 255)


def floor_of(plan: Plan, z_m: float) -> int:
    """The floor whose storey holds feet at height ``z_m`` (a body on the stairs counts on the
    floor it is nearer to by half a storey)."""
    return int(min(plan.floors - 1, max(0, math.floor(z_m / plan.floor_height + 0.5))))


def plan_px(plan: Plan, x_m: float, y_m: float) -> tuple[float, float]:
    """Where ``export.floor_plan_image`` draws a world point: (column, row) in its pixels."""
    x0, y0, _, y1 = plan.bounds
    height_px = int((y1 - y0) * PX_PER_M) + 2 * MARGIN_PX + TITLE_BAND_PX
    return MARGIN_PX + (x_m - x0) * PX_PER_M, height_px - MARGIN_PX - (y_m - y0) * PX_PER_M


def static_plan(plan: Plan, doors: bool = False) -> Plan:
    """The plan without what a map of an episode does not show: spawn points, the navigation
    graph and, unless ``doors``, the doors (a video draws them as they stand)."""
    doorways = (
        plan.doorways if doors else [dataclasses.replace(d, door=None) for d in plan.doorways]
    )
    return dataclasses.replace(plan, doorways=doorways, spawns=[], nav=NavGraph())


@dataclass
class _Tracer:
    start: tuple[float, float]
    end: tuple[float, float]
    floor: int
    tick: int


class MapView:
    """Draws one floor of the world, as it is now, into an RGB panel of a fixed size.

    The floor plan is ``export.floor_plan_image`` (walls by material, stairs, room names) of the
    plan without doors, scaled once per floor to fit the panel; doors, agents, trails, tracers
    and the fallen are drawn over it every frame. ``observe`` is fed every tick.

    Args:
        world: the compiled world (its plan and door joints).
        width, height: the panel's size in pixels.
        team_ids: team index by agent.
    """

    def __init__(self, world: World, width: int, height: int, team_ids: list[int]):
        self.world, self.plan = world, world.plan
        self.width, self.height = width, height
        self.team_ids = list(team_ids)
        n = len(world.agents)
        self._trails: list[deque] = [deque() for _ in range(n)]
        self._tracers: list[_Tracer] = []
        self._last_shot: dict[int, tuple[float, float, int]] = {}
        self._fallen: list[tuple[float, float, int, int]] = []  # x, y, floor, agent
        self._backgrounds: dict[int, np.ndarray] = {}
        self._stripped = static_plan(self.plan)
        self._doors = [
            (d.door, d.floor, world.door_qpos[d.door.name])
            for d in self.plan.doorways
            if d.door is not None and d.door.name in world.door_qpos
        ]
        x0, y0, x1, y1 = self.plan.bounds
        # floor_plan_image's plan area with half its margin (its title band above left out).
        plan_w = int((x1 - x0) * PX_PER_M) + 2 * MARGIN_PX
        plan_h = int((y1 - y0) * PX_PER_M) + 2 * MARGIN_PX + TITLE_BAND_PX
        m = MARGIN_PX // 2
        self._crop = (m, plan_w - m, TITLE_BAND_PX + m, plan_h - m)  # u0, u1, v0, v1
        cw, ch = plan_w - 2 * m, plan_h - TITLE_BAND_PX - 2 * m
        # A wide plan in a tall panel is drawn turned a quarter (+x up): it is drawn larger.
        plain, turned = min(width / cw, height / ch), min(width / ch, height / cw)
        self.turned = turned > plain
        self.scale = turned if self.turned else plain
        shown_w, shown_h = (ch, cw) if self.turned else (cw, ch)
        self._shown = (round(shown_w * self.scale), round(shown_h * self.scale))
        self._offset = ((width - self._shown[0]) // 2, (height - self._shown[1]) // 2)
        self._tick = 0

    def reset(self) -> None:
        for t in self._trails:
            t.clear()
        self._tracers.clear()
        self._last_shot.clear()
        self._fallen.clear()
        self._tick = 0

    def to_px(self, x_m: float, y_m: float) -> tuple[int, int]:
        """Panel pixel (column, row) of a world point."""
        u0, u1, v0, _ = self._crop
        u, v = plan_px(self.plan, x_m, y_m)
        u, v = u - u0, v - v0
        if self.turned:  # a quarter turn anticlockwise: (u, v) -> (v, width - u)
            u, v = v, (u1 - u0) - u
        return (
            round(self._offset[0] + u * self.scale),
            round(self._offset[1] + v * self.scale),
        )

    def observe(self, tick: int, feet: np.ndarray, alive: np.ndarray, events: list[Event]) -> None:
        """Takes in one tick: where every body's feet are, who lives, the tick's events."""
        self._tick = tick
        plan = self.plan
        for i, (x, y, z) in enumerate(feet.tolist()):
            trail = self._trails[i]
            if alive[i]:
                trail.append((tick, x, y, floor_of(plan, z)))
            while trail and tick - trail[0][0] > TRAIL_S / TICK_S:
                trail.popleft()
        for e in events:
            if e.kind == "shot":
                self._last_shot[e.source] = (e.pos[0], e.pos[1], floor_of(plan, e.pos[2] - 1.5))
            elif e.kind in ("impact", "hit") and e.source in self._last_shot:
                sx, sy, floor = self._last_shot[e.source]
                self._tracers.append(_Tracer((sx, sy), (e.pos[0], e.pos[1]), floor, tick))
            elif e.kind == "death" and e.target >= 0:
                self._fallen.append((e.pos[0], e.pos[1], floor_of(plan, e.pos[2]), e.target))
        self._tracers = [t for t in self._tracers if tick - t.tick <= TRACER_S / TICK_S]

    def _background(self, floor: int) -> np.ndarray:
        img = self._backgrounds.get(floor)
        if img is None:
            u0, u1, v0, v1 = self._crop
            bgr = floor_plan_image(self._stripped, floor)[v0:v1, u0:u1]
            if self.turned:
                bgr = cv2.rotate(bgr, cv2.ROTATE_90_COUNTERCLOCKWISE)
            scaled = cv2.resize(bgr, self._shown, interpolation=cv2.INTER_AREA)[:, :, ::-1]
            img = np.full((self.height, self.width, 3), 255, np.uint8)
            ox, oy = self._offset
            img[oy : oy + scaled.shape[0], ox : ox + scaled.shape[1]] = scaled
            font = cv2.FONT_HERSHEY_SIMPLEX
            cv2.putText(img, f"floor {floor}", (4, 14), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
            self._backgrounds[floor] = img
        return img

    def draw(
        self, floor: int, qpos: np.ndarray, feet: np.ndarray, yaw: np.ndarray, alive: np.ndarray,
        followed: int,
    ) -> np.ndarray:  # fmt: skip
        """The panel: floor ``floor`` with doors at their hinge angles in ``qpos``, every agent
        on it (feet, yaw in rad), trails, tracers and the fallen; ``followed`` is ringed."""
        img = self._background(floor).copy()
        mats = self.world.materials
        thick = max(1, round(3 * self.scale))
        for door, door_floor, adr in self._doors:
            if door_floor != floor:
                continue
            a = float(qpos[adr])
            dx, dy = door.closed_dir
            c, s = math.cos(a), math.sin(a)
            tip = (
                door.hinge[0] + (c * dx - s * dy) * door.width,
                door.hinge[1] + (s * dx + c * dy) * door.width,
            )
            r, g, b, _ = mats[door.material].rgba
            colour = (int(r * 255), int(g * 255), int(b * 255))
            cv2.line(img, self.to_px(*door.hinge[:2]), self.to_px(*tip), colour, thick)
        span = TRAIL_S / TICK_S
        for i, trail in enumerate(self._trails):
            base = np.array(team_rgb(self.team_ids[i]), float)
            points = list(trail)
            for (t0, x0, y0, f0), (_, x1, y1, f1) in itertools.pairwise(points):
                if f0 != floor or f1 != floor:
                    continue
                fade = min(1.0, (self._tick - t0) / span)  # 0 new, 1 gone
                colour = tuple(int(v) for v in base + (255.0 - base) * fade)
                cv2.line(img, self.to_px(x0, y0), self.to_px(x1, y1), colour, 1, cv2.LINE_AA)
        for t in self._tracers:
            if t.floor == floor:
                cv2.line(img, self.to_px(*t.start), self.to_px(*t.end), TRACER_RGB, 2, cv2.LINE_AA)
        cross = max(3, round(6 * self.scale))
        for x, y, f, agent in self._fallen:
            if f != floor:
                continue
            u, v = self.to_px(x, y)
            colour = team_rgb(self.team_ids[agent])
            for d in (1, -1):
                cv2.line(img, (u - cross, v - d * cross), (u + cross, v + d * cross), colour, 2)
        radius = max(3, round(7 * self.scale))
        plan = self.plan
        for i, (x, y, z) in enumerate(feet.tolist()):
            if not alive[i] or floor_of(plan, z) != floor:
                continue
            centre = self.to_px(x, y)
            tip = self.to_px(x + 0.9 * math.cos(yaw[i]), y + 0.9 * math.sin(yaw[i]))
            colour = team_rgb(self.team_ids[i])
            cv2.line(img, centre, tip, colour, 2, cv2.LINE_AA)
            cv2.circle(img, centre, radius, colour, -1, cv2.LINE_AA)
            if i == followed:
                cv2.circle(img, centre, radius + 3, (0, 0, 0), 2, cv2.LINE_AA)
        return img
