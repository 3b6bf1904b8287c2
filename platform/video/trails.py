"""An episode on the floor plans: every agent's path and where each kill happened."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import cv2
import numpy as np

from hpsp.platform.video.topdown import floor_of, plan_px, static_plan, team_rgb
from hpsp.platform.world.export import MARGIN_PX, floor_plan_image
from hpsp.platform.world.plan import Plan

if TYPE_CHECKING:
    from hpsp.platform.env.match import Match


@dataclass
class Tracks:
    """What one episode's plan drawings show: each agent's feet step by step (x, y, floor), one
    path per life, and each death (where, the victim, the killer or -1)."""

    paths: list[list[list[tuple[float, float, int]]]]  # agent -> lives -> points
    deaths: list[tuple[float, float, int, int, int]] = field(default_factory=list)


class TrackRecorder:
    """Keeps the ``Tracks`` of a match's latest episode, from its step hooks (no rendering).

    Args:
        match: the match; the hooks stay attached.
    """

    def __init__(self, match: Match):
        if getattr(match, "plan", None) is None:
            raise ValueError(
                f"scenario '{match.scenario.name}' has no floor plan to draw trails on "
                f"(its world '{match.scenario.world}' is not one of hpsp's)"
            )
        self.match = match
        self.tracks = Tracks([[] for _ in match.slot_names])
        self._alive: list[bool] = []
        match.add_hook("episode_start", self._start)
        match.add_hook("tick", self._tick)
        match.add_hook("step", self._step)

    def _start(self, match) -> None:
        self.tracks = Tracks([[] for _ in match.slot_names])
        self._alive = [False] * len(match.slot_names)
        self._step(match)

    def _tick(self, match) -> None:
        for e in match.sim.events.tick_events:
            if e.kind == "death" and e.target >= 0:
                floor = floor_of(match.plan, e.pos[2])
                self.tracks.deaths.append((e.pos[0], e.pos[1], floor, e.target, e.source))
                lives = self.tracks.paths[e.target]
                if lives:  # the path ends where the body fell, not at the step before
                    lives[-1].append((e.pos[0], e.pos[1], floor))

    def _step(self, match) -> None:
        plan, alive = match.plan, match.sim.alive.tolist()
        for i, (x, y, z) in enumerate(match.snapshots.feet().tolist()):
            if alive[i]:
                if not self._alive[i]:  # born or back from a respawn: a new life's path
                    self.tracks.paths[i].append([])
                self.tracks.paths[i][-1].append((x, y, floor_of(plan, z)))
        self._alive = alive


def trail_images(
    plan: Plan, tracks: Tracks, team_ids: list[int], names: list[str]
) -> dict[int, np.ndarray]:
    """BGR floor plans (``export.floor_plan_image``) with the episode drawn on them.

    Returns {floor: image} for every floor that someone walked or died on. Each agent's path is
    a line in its team's colour per life, from a ring (where it started, with its name) to a dot
    (where it was last alive); a kill is a cross in the victim's colour.
    """
    floors = sorted(
        {f for lives in tracks.paths for path in lives for _, _, f in path}
        | {d[2] for d in tracks.deaths}
    )
    drawn = static_plan(plan, doors=True)
    out = {}
    font = cv2.FONT_HERSHEY_SIMPLEX
    for floor in floors:
        img = floor_plan_image(drawn, floor)

        def px(x: float, y: float) -> tuple[int, int]:
            u, v = plan_px(plan, x, y)
            return round(u), round(v)

        for i, lives in enumerate(tracks.paths):
            r, g, b = team_rgb(team_ids[i])
            colour = (b, g, r)
            for path in lives:
                points = [px(x, y) for x, y, f in path if f == floor]
                if not points:
                    continue
                pts = np.array(points, np.int32).reshape(-1, 1, 2)
                cv2.polylines(img, [pts], False, colour, 2, cv2.LINE_AA)
                cv2.circle(img, points[0], 6, colour, 2, cv2.LINE_AA)
                cv2.circle(img, points[-1], 4, colour, -1, cv2.LINE_AA)
                u, v = points[0]
                cv2.putText(img, names[i], (u + 8, v - 8), font, 0.4, colour, 1, cv2.LINE_AA)
        for x, y, f, victim, _ in tracks.deaths:
            if f != floor:
                continue
            r, g, b = team_rgb(team_ids[victim])
            u, v = px(x, y)
            for d in (1, -1):
                cv2.line(img, (u - 8, v - 8 * d), (u + 8, v + 8 * d), (b, g, r), 3, cv2.LINE_AA)
        note = "paths: ring at the start, dot where last alive; X: where each kill happened"
        cv2.putText(img, note, (MARGIN_PX, img.shape[0] - 12), font, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
        out[floor] = img
    return out
