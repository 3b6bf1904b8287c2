"""The plan: a world as plain data (surfaces, rooms, doors, windows, stairs, spawns, navigation)."""

from __future__ import annotations

import heapq
import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from hpsp.platform.world.materials import MaterialTable, default_materials
from hpsp.platform.world.validation import Where, build, check_fields, field_spec

Vec3 = tuple[float, float, float]
PATH_CACHE_SIZE = 4096  # shortest paths kept per graph
ROOM_LEVEL_TOLERANCE_M = 1.5  # feet this close to a room's walking surface are on its level

SURFACE_KINDS = (
    "ground",
    "floor",
    "roof",
    "wall",
    "pane",
    "stair",
    "landing",
    "railing",
    "pillar",
    "cover",
)


@dataclass(frozen=True)
class Surface:
    """A static axis-aligned box of one material: a wall piece, a slab, a step, a pane."""

    name: str
    kind: str
    center: Vec3
    half_size: Vec3
    material: str
    floor: int


@dataclass(frozen=True)
class Room:
    """An interior rectangle (between wall faces) on one floor."""

    name: str
    floor: int
    kind: str  # room | corridor | stairwell | hall
    xmin: float
    ymin: float
    xmax: float
    ymax: float
    z: float  # walking surface height

    @property
    def center(self) -> Vec3:
        return ((self.xmin + self.xmax) / 2, (self.ymin + self.ymax) / 2, self.z)

    @property
    def area_m2(self) -> float:
        return (self.xmax - self.xmin) * (self.ymax - self.ymin)

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        return (
            self.xmin + margin <= x <= self.xmax - margin
            and self.ymin + margin <= y <= self.ymax - margin
        )

    def holds(self, pos: Vec3) -> bool:
        """Whether a body whose feet are at ``pos`` is in this room: within its floor area and
        within ``ROOM_LEVEL_TOLERANCE_M`` of its walking surface (the one rule for "in a room")."""
        return abs(pos[2] - self.z) < ROOM_LEVEL_TOLERANCE_M and self.contains(pos[0], pos[1])


@dataclass(frozen=True)
class Door:
    """A hinged leaf in a doorway. Closed, it spans from the hinge along ``closed_dir``."""

    name: str
    hinge: Vec3  # bottom of the hinge axis
    closed_dir: tuple[float, float]  # unit vector from hinge to the free edge, closed
    width: float
    height: float
    thickness: float
    material: str
    swing_rad: float = math.radians(95.0)


@dataclass(frozen=True)
class Doorway:
    """An opening in a wall between two spaces, optionally with a door."""

    name: str
    floor: int
    center: Vec3  # centre of the opening at floor level
    wall_axis: str  # "x" if the wall runs along x, "y" if along y
    width: float
    height: float
    connects: tuple[str, str]
    door: Door | None = None


@dataclass(frozen=True)
class Window:
    """A glazed opening in an exterior wall; its pane is a ``pane`` surface of the same name."""

    name: str
    floor: int
    center: Vec3  # centre of the pane
    wall_axis: str
    width: float
    sill: float
    top: float
    room: str


@dataclass(frozen=True)
class Stairwell:
    """A U-shaped stair core: two half flights and a half landing per storey."""

    name: str
    xmin: float
    ymin: float
    xmax: float
    ymax: float
    floors: int
    riser_m: float
    tread_m: float
    steps_per_flight: int


@dataclass(frozen=True)
class Spawn:
    """A named place an agent may start, facing ``yaw`` (radians about +z); with an ``extent``
    (half-sizes in m along x and y), anywhere in that rectangle about ``pos``, drawn uniformly
    at each episode's start."""

    name: str
    pos: Vec3
    yaw: float
    floor: int
    room: str
    extent: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True)
class NavNode:
    id: str
    pos: Vec3
    kind: str  # room | corridor | doorway | stair | spawn | grid
    floor: int
    room: str


@dataclass(frozen=True)
class NavEdge:
    a: str
    b: str
    length: float


@dataclass
class NavGraph:
    """Undirected graph of walkable straight segments between nodes."""

    nodes: dict[str, NavNode] = field(default_factory=dict)
    edges: list[NavEdge] = field(default_factory=list)
    _adjacency: dict | None = field(default=None, init=False, repr=False, compare=False)
    # Derived from the adjacency and dropped with it: components and shortest paths asked for.
    _components: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    _paths: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    _tables: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def add_node(self, node_id: str, pos: Vec3, kind: str, floor: int, room: str) -> str:
        if node_id in self.nodes:
            raise ValueError(f"duplicate navigation node '{node_id}'")
        self.nodes[node_id] = NavNode(node_id, tuple(float(v) for v in pos), kind, floor, room)
        self._adjacency = None
        self._tables.clear()
        return node_id

    def connect(self, a: str, b: str) -> None:
        pa, pb = self.nodes[a].pos, self.nodes[b].pos
        self.edges.append(NavEdge(a, b, round(math.dist(pa, pb), 4)))
        self._adjacency = None

    def neighbours(self) -> dict[str, list[tuple[str, float]]]:
        """Adjacency lists (node -> [(neighbour, length)]), cached until the graph changes."""
        if self._adjacency is None or sum(map(len, self._adjacency.values())) != 2 * len(
            self.edges
        ):
            adj: dict[str, list[tuple[str, float]]] = {n: [] for n in self.nodes}
            for e in self.edges:
                adj[e.a].append((e.b, e.length))
                adj[e.b].append((e.a, e.length))
            self._adjacency = adj
            self._components.clear()
            self._paths.clear()
            self._tables.clear()
        return self._adjacency

    def reachable(self, start: str) -> set[str]:
        """Every node connected to ``start`` (itself included)."""
        return set(self.component(start))

    def component(self, start: str) -> tuple[str, ...]:
        """The nodes connected to ``start`` (itself included), sorted; cached."""
        adj = self.neighbours()
        component = self._components.get(start)
        if component is None:
            seen, todo = {start}, [start]
            while todo:
                for nxt, _ in adj[todo.pop()]:
                    if nxt not in seen:
                        seen.add(nxt)
                        todo.append(nxt)
            component = tuple(sorted(seen))
            for node in component:
                self._components[node] = component
        return component

    def shortest_path(
        self, start: str, goal: str, banned: frozenset[str] = frozenset()
    ) -> list[str]:
        """A shortest path by edge length (A*) that passes through no node of ``banned`` (``start``
        and ``goal`` excepted); raises ValueError if the goal is unreachable.

        Edges are straight segments, so the straight line to the goal never overestimates what
        is left (shrunk by a thousandth for the edge lengths' rounding). Paths are cached until
        the graph changes: bots ask for the same ones over and over.
        """
        banned = frozenset(banned) - {start, goal}
        self.neighbours()  # drops the cache if the graph changed
        key = (start, goal, banned)
        cached = self._paths.get(key)
        if cached is not None:
            return list(cached)
        _, prev = self._search(start, goal, banned)
        if goal not in prev and goal != start:
            raise ValueError(f"navigation node '{goal}' is not reachable from '{start}'")
        path = [goal]
        while path[-1] != start:
            path.append(prev[path[-1]])
        path.reverse()
        if len(self._paths) >= PATH_CACHE_SIZE:
            self._paths.clear()
        self._paths[key] = tuple(path)
        return path

    def distances(self, start: str) -> dict[str, float]:
        """The shortest path length from ``start`` to every node connected to it (itself 0)."""
        return self._search(start, None, frozenset())[0]

    def _search(
        self, start: str, goal: str | None, banned: frozenset[str]
    ) -> tuple[dict[str, float], dict[str, str]]:
        """The one shortest-path search: A* towards ``goal`` (stopping there), or Dijkstra to every
        node without one. Returns path lengths and each reached node's predecessor."""
        adj = self.neighbours()
        nodes = self.nodes
        target = nodes[goal].pos if goal is not None else None

        def ahead(node: str) -> float:
            return 0.0 if target is None else 0.999 * math.dist(nodes[node].pos, target)

        dist, prev = {start: 0.0}, {}
        heap = [(ahead(start), 0.0, start)]
        while heap:
            _, d, node = heapq.heappop(heap)
            if node == goal:
                break
            if d > dist[node]:
                continue
            for nxt, length in adj[node]:
                nd = d + length
                if nd < dist.get(nxt, math.inf) and nxt not in banned:
                    dist[nxt], prev[nxt] = nd, node
                    heapq.heappush(heap, (nd + ahead(nxt), nd, nxt))
        return dist, prev

    def nearest(self, pos: Vec3, floor: int | None = None) -> str:
        """The node nearest to ``pos`` (on ``floor`` if given); the first of equals."""
        key = (len(self.nodes), floor)
        table = self._tables.get(key)
        if table is None:
            cands = [n for n in self.nodes.values() if floor is None or n.floor == floor]
            table = self._tables[key] = (
                [n.id for n in cands],
                np.array([n.pos for n in cands], dtype=float).reshape(len(cands), 3),
            )
        ids, points = table
        if not ids:
            raise ValueError(f"no navigation node on floor {floor}")
        d = points - np.asarray(pos, dtype=float)
        return ids[int(np.argmin(np.einsum("ij,ij->i", d, d)))]


@dataclass
class Plan:
    """A world as plain data: everything the compiler, the exporters and the agents read."""

    kind: str  # building | arena
    seed: int
    params: dict[str, Any]
    floor_height: float
    floors: int
    bounds: tuple[float, float, float, float]  # xmin, ymin, xmax, ymax of the footprint
    surfaces: list[Surface] = field(default_factory=list)
    rooms: list[Room] = field(default_factory=list)
    doorways: list[Doorway] = field(default_factory=list)
    windows: list[Window] = field(default_factory=list)
    stairwells: list[Stairwell] = field(default_factory=list)
    spawns: list[Spawn] = field(default_factory=list)
    nav: NavGraph = field(default_factory=NavGraph)
    entrance: str = ""  # navigation node id of the way in

    @property
    def doors(self) -> list[Door]:
        return [d.door for d in self.doorways if d.door is not None]

    def room_at(self, pos: Vec3, kinds: tuple[str, ...] | None = None) -> Room | None:
        """The room (of one of ``kinds``, default any) that holds feet at ``pos``, or None."""
        for r in self.rooms:
            if (kinds is None or r.kind in kinds) and r.holds(pos):
                return r
        return None

    def room(self, name: str) -> Room:
        for r in self.rooms:
            if r.name == name:
                return r
        raise KeyError(f"no room named '{name}'")

    def spawn(self, name: str) -> Spawn:
        for s in self.spawns:
            if s.name == name:
                return s
        raise KeyError(f"no spawn point named '{name}'; known: {[s.name for s in self.spawns]}")

    def validate(self, materials: MaterialTable | None = None) -> None:
        """Checks every surface's kind, material and finite, positive size, every door's material,
        and that surface names are unique."""
        materials = materials or default_materials()
        names: set[str] = set()
        for s in self.surfaces:
            if s.kind not in SURFACE_KINDS:
                raise ValueError(f"surface '{s.name}' has unknown kind '{s.kind}'")
            if s.material not in materials:
                raise ValueError(
                    f"surface '{s.name}' names unknown material '{s.material}'; "
                    f"known materials: {list(materials.names)}"
                )
            if not all(math.isfinite(v) for v in s.center):
                raise ValueError(f"surface '{s.name}': center must be finite (m), got {s.center}")
            if not all(0 < v < math.inf for v in s.half_size):
                raise ValueError(
                    f"surface '{s.name}': half_size must be positive and finite (m), "
                    f"got {s.half_size}"
                )
            if s.name in names:
                raise ValueError(f"duplicate surface name '{s.name}'")
            names.add(s.name)
        for d in self.doors:
            if d.material not in materials:
                raise ValueError(f"door '{d.name}' names unknown material '{d.material}'")

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["nav"] = {
            "nodes": [asdict(n) for n in self.nav.nodes.values()],
            "edges": [asdict(e) for e in self.nav.edges],
        }
        return out

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1, sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Plan:
        """The plan ``to_dict`` gave; a missing or malformed key raises ValueError naming it."""
        where = Where("plan data", noun="key")
        if isinstance(data, dict) and isinstance(data.get("nav"), dict):
            # The graph is stored as lists of nodes and edges.
            graph = check_fields(data["nav"], _NAV_FIELDS, where.within(" [nav]"))
            nav = NavGraph({n.id: n for n in graph["nodes"]}, graph["edges"])
            data = {**data, "nav": nav}
        return build(cls, data, where)


_NAV_FIELDS = (field_spec("nodes", list[NavNode]), field_spec("edges", list[NavEdge]))


def open_ground(size: float = 20.0, surfaces=(), floors: int = 1, doorways=()) -> Plan:
    """A square of concrete ground under the sky with the given extra surfaces and doorways.

    The small hand-made world of tests, demos and benchmarks: no walls unless given.
    """
    ground = Surface(
        "ground", "ground", (size / 2, size / 2, -0.1), (size / 2, size / 2, 0.1), "concrete", 0
    )
    return Plan(
        kind="arena",
        seed=0,
        params={},
        floor_height=3.0,
        floors=floors,
        bounds=(0.0, 0.0, size, size),
        surfaces=[ground, *surfaces],
        doorways=list(doorways),
    )
