"""The objective feature: the route to the nearest room not yet cleared, as a squad is given it.

A scenario turns it on with ``[observation] objective = true``; every learned slot's observation
then has the key ``"objective"``, the elements of ``spaces.OBJECTIVE`` (the shared contract's
table of names, units and scales) in that order. The target is the
room (kind "room") not yet cleared by the clearing team (``RoomTracker.cleared``) that is nearest
along the plan's navigation graph; the bearing is that of the next waypoint on the shortest path
to it. With ``keep`` (``[observation] objective_target = "kept"``) a body's target, once chosen,
is kept until it is cleared (the FSM clearer's rule: it goes on to the room it set out for, however
near another one comes on the way), then the nearest left from there. It tells the learner where
to go and nothing of the simulator's hidden state (no enemy).

Path lengths are tabled once per layout (one Dijkstra from every room over the graph), so a step
costs a few array operations (docs/objective.md has the measurement).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from hpsp.platform.env.spaces import NO_ROOM_LEFT
from hpsp.platform.world.plan import ROOM_LEVEL_TOLERANCE_M, Plan

if TYPE_CHECKING:
    from hpsp.platform.env.rooms import RoomTracker


# Standing this close to a node, its bearing is noise: the waypoint is the node after it.
REACHED_M = 1.0
# A node belongs to a room's candidates (where a body in it joins the graph) when it lies this
# close to the room's walking surface and inside it by this margin, or is named for it.
NODE_LEVEL_M = 1.0
NODE_MARGIN_M = 0.2


class Route(NamedTuple):
    """Where the objective leads a body: the target room and the next waypoint on the way."""

    room: str
    waypoint: str  # a navigation node's id
    waypoint_pos: tuple[float, float, float]
    path_m: float
    floor_delta: int


class Objective:
    """The objective vectors of one layout: shortest-path tables built on first use, then a
    few array operations a step.

    Args:
        plan: the layout's plan (its rooms and navigation graph).
        rooms: the match's tracker, whose ``cleared`` set is read at every call.
        keep: each body keeps its target room until it is cleared (``reset`` forgets them all).
    """

    def __init__(self, plan: Plan, rooms: RoomTracker, keep: bool = False):
        self.plan, self.rooms, self.keep = plan, rooms, keep
        self.kept: dict[int, str] = {}  # with keep: body -> the room it is led to
        self._tables: tuple | None = None
        self._ids: list[str] = []

    def _build(self) -> tuple:
        plan, nav = self.plan, self.plan.nav
        ids = list(nav.nodes)
        index = {node: k for k, node in enumerate(ids)}
        points = np.array([nav.nodes[n].pos for n in ids], dtype=float).reshape(-1, 3)
        targets = [r for r in self.rooms.rooms if r.name in index]
        # dist[t, n]: path length from node n to target t's node; hop[t, n]: n's next node
        # towards it (-1 at the target itself or where it cannot be reached).
        dist = np.full((len(targets), len(ids)), np.inf)
        hop = np.full((len(targets), len(ids)), -1, dtype=np.int64)
        adjacency = nav.neighbours()
        for t, room in enumerate(targets):
            reached = nav.distances(room.name)
            for node, d in reached.items():
                dist[t, index[node]] = d
            for node in reached:
                if node == room.name:
                    continue
                # the neighbour through which the shortest path runs (first of equals)
                nxt = min(adjacency[node], key=lambda e: (e[1] + dist[t, index[e[0]]], e[0]))
                hop[t, index[node]] = index[nxt[0]]
        # Where a body standing in each plan room joins the graph (as the FSM agents' rule:
        # never a node behind a wall when the room has one of its own).
        tol = ROOM_LEVEL_TOLERANCE_M
        lo = np.array([(r.xmin, r.ymin, r.z - tol) for r in plan.rooms], float).reshape(-1, 3)
        hi = np.array([(r.xmax, r.ymax, r.z + tol) for r in plan.rooms], float).reshape(-1, 3)
        members = [
            np.array(
                [
                    k
                    for k, n in enumerate(nav.nodes.values())
                    if abs(n.pos[2] - r.z) < NODE_LEVEL_M
                    and (n.room == r.name or r.contains(n.pos[0], n.pos[1], NODE_MARGIN_M))
                ],
                dtype=np.int64,
            )
            for r in plan.rooms
        ]
        target_floor = np.array([r.floor for r in targets], dtype=float)
        names = [r.name for r in targets]
        self._ids = ids
        return index, points, names, target_floor, dist, hop, lo, hi, members

    def reset(self) -> None:
        """A new episode: no body keeps a target."""
        self.kept.clear()

    def route(self, feet: tuple[float, float, float], body: int | None = None) -> Route | None:
        """The route from feet at ``feet`` to the nearest room left to clear (with ``keep``, to
        the room ``body`` was led to while it is left and can be reached); None when no room is
        left or none can be reached."""
        if self._tables is None:
            self._tables = self._build()
        index, points, names, target_floor, dist, hop, lo, hi, members = self._tables
        left = [t for t, name in enumerate(names) if name not in self.rooms.cleared]
        if not left:
            return None
        p = np.asarray(feet, dtype=float)
        inside = np.flatnonzero(np.all((lo <= p) & (p <= hi), axis=1))
        joins = members[inside[0]] if inside.size else np.empty(0, np.int64)
        if not joins.size:
            joins = np.array([index[self.plan.nav.nearest(feet, self._floor(p[2]))]])
        off = np.linalg.norm(points[joins] - p, axis=1)
        total = dist[left][:, joins] + off  # (rooms left, nodes to join the graph at)
        best = int(np.argmin(total))
        kept = self.kept.get(body, "") if self.keep and body is not None else ""
        if kept in names and names.index(kept) in left:
            row = left.index(names.index(kept))
            if np.isfinite(total[row]).any():
                best = row * joins.size + int(np.argmin(total[row]))
        if not np.isfinite(total.flat[best]):
            return None
        t, c = left[best // joins.size], best % joins.size
        if self.keep and body is not None:
            self.kept[body] = names[t]
        waypoint = int(joins[c])
        if off[c] < REACHED_M and hop[t, waypoint] >= 0:
            waypoint = int(hop[t, waypoint])
        path_m = math.dist(points[waypoint], p) + float(dist[t, waypoint])
        floor_delta = int(target_floor[t]) - self._floor(p[2])
        return Route(names[t], self._ids[waypoint], tuple(points[waypoint]), path_m, floor_delta)

    def vector(
        self, feet: tuple[float, float, float], yaw_rad: float, body: int | None = None
    ) -> np.ndarray:
        """``spaces.OBJECTIVE``'s elements for a body with feet at ``feet`` facing ``yaw_rad``
        (``body``: whose target is kept, with ``keep``)."""
        route = self.route(feet, body)
        if route is None:
            return NO_ROOM_LEFT.copy()
        bearing = math.atan2(route.waypoint_pos[1] - feet[1], route.waypoint_pos[0] - feet[0])
        relative = bearing - yaw_rad
        return np.array(
            [math.sin(relative), math.cos(relative), route.path_m, route.floor_delta, 0.0],
            dtype=np.float32,
        )

    def _floor(self, z_m: float) -> int:
        plan = self.plan
        return max(0, min(plan.floors - 1, round(z_m / plan.floor_height)))
