"""Procedural building of 1-8 storeys: rooms off a corridor, a U-stair core, doors, windows."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np

from hpsp.platform.world.geometry import Opening, SurfaceList
from hpsp.platform.world.params import BuildingParams, from_kwargs
from hpsp.platform.world.plan import Door, Doorway, Plan, Room, Spawn, Stairwell, Window

EXTERIOR_T = 0.3  # exterior wall thickness
CORRIDOR_T = 0.2  # corridor and stair-core walls
PARTITION_T = 0.12
SLAB_T = 0.2
CORRIDOR_W = 2.6  # interior width of corridor and stair core (two 1.25 m stair lanes)
DIVIDER_T = 0.1
LANDING_W = 1.3  # half landing (far end of the core)
LANDING_E = 1.6  # floor landing (corridor end of the core)
TREAD = 0.28
TARGET_RISER = 0.17
DOOR_W = 0.9
DOOR_H = 2.1
CORE_DOOR_W = 1.1
ENTRANCE_W = 1.4
LEAF_T = 0.04
LEAF_GAP = 0.02
WINDOW_W = 1.2
SILL = 0.9
WINDOW_TOP = 2.1
RAILING_H = 1.1
MIN_ROOM_W = 2.6


def generate_building(seed: int, floors: int = 4, **params) -> Plan:
    """Generates the plan of a building from a seed and validated parameters.

    Args:
        seed: any integer; the same seed and parameters give the same plan.
        floors: number of storeys, 1 to 8.
        **params: the other fields of ``BuildingParams`` (rooms_per_floor, floor_height,
            footprint, door_density, window_density).

    Raises:
        ValueError: a parameter is unknown or outside its range (the message names it).
    """
    if "footprint" in params and isinstance(params["footprint"], list):
        params["footprint"] = tuple(params["footprint"])
    p = from_kwargs(BuildingParams, floors=floors, **params)
    return _BuildingGenerator(int(seed), p).plan


class _BuildingGenerator:
    def __init__(self, seed: int, p: BuildingParams):
        self.rng = np.random.default_rng(seed)
        self.p = p
        self.W, self.D = (float(v) for v in p.footprint)
        self.h = float(p.floor_height)
        self.ym = self.D / 2
        self.n_half = max(2, round(self.h / TARGET_RISER / 2))
        self.riser = self.h / (2 * self.n_half)
        flight = (self.n_half - 1) * TREAD
        # Stair core interior along x: half landing | flight | floor landing.
        self.x0s = EXTERIOR_T
        self.xW1 = self.x0s + LANDING_W
        self.xE0 = self.xW1 + flight
        self.x1s = self.xE0 + LANDING_E
        self.xcw = self.x1s + CORRIDOR_T / 2  # centreline of the core's corridor-side wall
        self.corr_x0 = self.x1s + CORRIDOR_T
        self.yS = self.ym - CORRIDOR_W / 2 - CORRIDOR_T / 2
        self.yN = self.ym + CORRIDOR_W / 2 + CORRIDOR_T / 2
        self.yA = self.ym - (CORRIDOR_W / 2 + DIVIDER_T / 2) / 2
        self.yB = self.ym + (CORRIDOR_W / 2 + DIVIDER_T / 2) / 2
        self._check_fit()
        self.s = SurfaceList()
        self.plan = Plan(
            kind="building",
            seed=seed,
            params={
                k: (list(v) if isinstance(v, tuple) else v)
                for k, v in dataclasses.asdict(p).items()
            },
            floor_height=self.h,
            floors=p.floors,
            bounds=(0.0, 0.0, self.W, self.D),
        )
        self.nav = self.plan.nav
        self.exterior_mat = str(self.rng.choice(["brick", "concrete"]))
        self._ground()
        for k in range(p.floors):
            self._floor(k)
        self._slabs()
        self._stairs()
        self._outside()
        # Spawns listed from the way in: entrance, outside, corridors, then rooms.
        rank = {"outside": 0, "corridor": 1}
        self.plan.spawns.sort(
            key=lambda sp: (sp.name != "entrance", rank.get(sp.room.split("_")[-1], 2))
        )
        self.plan.surfaces = list(self.s)
        self.plan.validate()

    # --- layout -----------------------------------------------------------------------------

    def _first_room_min(self) -> float:
        """The least width of a side's first room: it clears the stair core, then a door."""
        return self.corr_x0 + 0.3 + DOOR_W + 0.3 - EXTERIOR_T + PARTITION_T / 2

    def _most_per_side(self) -> int:
        """The most rooms one side of the corridor holds."""
        side_len = self.W - 2 * EXTERIOR_T
        return 1 + int((side_len - self._first_room_min()) // (MIN_ROOM_W + PARTITION_T))

    def _check_fit(self) -> None:
        if math.ceil(self.p.rooms_per_floor / 2) > self._most_per_side():
            most = 2 * self._most_per_side()
            raise ValueError(
                f"rooms_per_floor must be in [2, {most}] for a footprint {self.W:g} m wide "
                f"(got {self.p.rooms_per_floor}); widen the footprint or use fewer rooms"
            )
        if self.x1s + CORRIDOR_T + 2.0 > self.W - EXTERIOR_T:
            raise ValueError(f"footprint width {self.W:g} m leaves no corridor beside the stairs")

    def _room_spans(self, n: int) -> list[tuple[float, float]]:
        """Interior x spans of n rooms along one side; the first clears the stair core."""
        x0, x1 = EXTERIOR_T, self.W - EXTERIOR_T
        mins = np.full(n, MIN_ROOM_W + PARTITION_T)
        mins[0] = self._first_room_min()
        extra = (x1 - x0) - mins.sum()
        weights = self.rng.uniform(0.4, 1.6, n)
        widths = mins + extra * weights / weights.sum()
        edges = x0 + np.concatenate([[0.0], np.cumsum(widths)])
        edges[-1] = x1
        edges = np.round(edges, 3)
        spans = []
        for i in range(n):
            a = edges[i] + (PARTITION_T / 2 if i > 0 else 0.0)
            b = edges[i + 1] - (PARTITION_T / 2 if i < n - 1 else 0.0)
            spans.append((float(a), float(b)))
        return spans

    def _floor(self, k: int) -> None:
        z0, z1 = k * self.h, (k + 1) * self.h - SLAB_T
        rng, s, nav = self.rng, self.s, self.nav
        n_north = int(rng.integers(self.p.rooms_per_floor // 2, self.p.rooms_per_floor // 2 + 2))
        # Neither side gets more rooms than fit along it (a narrow footprint: an even split).
        r, most = self.p.rooms_per_floor, self._most_per_side()
        n_north = min(max(n_north, 1, r - most), r - 1, most)
        sides = {
            "s": (
                self.p.rooms_per_floor - n_north,
                EXTERIOR_T,
                self.yS - CORRIDOR_T / 2,
                self.yS,
                EXTERIOR_T / 2,
            ),
            "n": (
                n_north,
                self.yN + CORRIDOR_T / 2,
                self.D - EXTERIOR_T,
                self.yN,
                self.D - EXTERIOR_T / 2,
            ),
        }
        corridor = Room(
            f"f{k}_corridor",
            k,
            "corridor",
            self.corr_x0,
            self.ym - CORRIDOR_W / 2,
            self.W - EXTERIOR_T,
            self.ym + CORRIDOR_W / 2,
            z0,
        )
        core = Room(
            f"f{k}_stair",
            k,
            "stairwell",
            self.x0s,
            self.ym - CORRIDOR_W / 2,
            self.x1s,
            self.ym + CORRIDOR_W / 2,
            z0,
        )
        self.plan.rooms += [corridor, core]
        corridor_mat = str(rng.choice(["concrete", "brick", "drywall"], p=[0.4, 0.3, 0.3]))
        corridor_x = {}  # x of corridor navigation nodes -> node id
        ext_openings = {"s": [], "n": [], "w": [], "e": []}

        def corridor_node(x: float) -> str:
            key = round(x, 3)
            if key not in corridor_x:
                corridor_x[key] = nav.add_node(
                    f"f{k}_corridor@{key:g}", (x, self.ym, z0), "corridor", k, corridor.name
                )
            return corridor_x[key]

        for side, (n, ry0, ry1, wall_y, ext_y) in sides.items():
            spans = self._room_spans(n)
            door_openings = []
            rooms = []
            for i, (ax, bx) in enumerate(spans):
                room = Room(f"f{k}_{side}{i}", k, "room", ax, ry0, bx, ry1, z0)
                rooms.append(room)
                self.plan.rooms.append(room)
                nav.add_node(room.name, room.center, "room", k, room.name)
                yaw = float(rng.uniform(-math.pi, math.pi))
                self.plan.spawns.append(Spawn(room.name, room.center, round(yaw, 4), k, room.name))
                # Door to the corridor.
                lo = max(ax, self.corr_x0) + 0.3 + DOOR_W / 2
                hi = bx - 0.3 - DOOR_W / 2
                x = round(float(rng.uniform(lo, hi)), 3)
                door_openings.append(Opening(x, DOOR_W, 0.0, DOOR_H))
                leaf = self._maybe_door(
                    f"{room.name}_door", "x", x, wall_y, z0, DOOR_W, self.p.door_density, "wood"
                )
                dw = self._doorway(
                    f"{room.name}_door",
                    k,
                    (x, wall_y, z0),
                    "x",
                    DOOR_W,
                    (room.name, corridor.name),
                    leaf,
                )
                nav.connect(room.name, dw)
                nav.connect(dw, corridor_node(x))
                # Windows in the exterior wall.
                self._windows(k, room, "x", ext_y, ax, bx, ext_openings, side)
                if i == 0:  # the end rooms have a window wall at the end too (both, alone)
                    self._windows(k, room, "y", EXTERIOR_T / 2, ry0, ry1, ext_openings, "w")
                if i == n - 1:
                    self._windows(
                        k, room, "y", self.W - EXTERIOR_T / 2, ry0, ry1, ext_openings, "e"
                    )
            # Partitions between neighbours, some with a connecting doorway.
            for i in range(n - 1):
                a, b = rooms[i], rooms[i + 1]
                px = round((a.xmax + b.xmin) / 2, 4)
                openings = []
                if rng.random() < 0.6 * self.p.door_density:
                    y = round(float(rng.uniform(ry0 + 0.3 + DOOR_W / 2, ry1 - 0.3 - DOOR_W / 2)), 3)
                    openings.append(Opening(y, DOOR_W, 0.0, DOOR_H))
                    leaf = self._maybe_door(
                        f"{a.name}_{b.name}_door", "y", y, px, z0, DOOR_W, 0.5, "wood"
                    )
                    dw = self._doorway(
                        f"{a.name}_{b.name}_door",
                        k,
                        (px, y, z0),
                        "y",
                        DOOR_W,
                        (a.name, b.name),
                        leaf,
                    )
                    nav.connect(a.name, dw)
                    nav.connect(dw, b.name)
                mat = "drywall" if rng.random() < 0.8 else "brick"
                s.wall(
                    f"f{k}_{side}_partition{i}",
                    "y",
                    px,
                    ry0,
                    ry1,
                    z0,
                    z1,
                    PARTITION_T,
                    mat,
                    k,
                    openings,
                )
            # Corridor-side wall: concrete along the stair core, then the floor's corridor material.
            s.wall(
                f"f{k}_{side}_core_wall",
                "x",
                wall_y,
                EXTERIOR_T,
                self.corr_x0,
                z0,
                z1,
                CORRIDOR_T,
                "concrete",
                k,
            )
            s.wall(
                f"f{k}_{side}_corridor_wall",
                "x",
                wall_y,
                self.corr_x0,
                self.W - EXTERIOR_T,
                z0,
                z1,
                CORRIDOR_T,
                corridor_mat,
                k,
                door_openings,
            )

        # Stair core door to the corridor (a fire door, always hinged).
        leaf = self._maybe_door(
            f"f{k}_stair_door", "y", self.ym, self.xcw, z0, CORE_DOOR_W, 1.0, "metal"
        )
        self.s.wall(
            f"f{k}_core_end_wall",
            "y",
            self.xcw,
            self.ym - CORRIDOR_W / 2,
            self.ym + CORRIDOR_W / 2,
            z0,
            z1,
            CORRIDOR_T,
            "concrete",
            k,
            [Opening(self.ym, CORE_DOOR_W, 0.0, DOOR_H)],
        )
        dw = self._doorway(
            f"f{k}_stair_door",
            k,
            (self.xcw, self.ym, z0),
            "y",
            CORE_DOOR_W,
            (core.name, corridor.name),
            leaf,
        )
        landing = nav.add_node(
            f"f{k}_landing", ((self.xE0 + self.x1s) / 2 + 0.2, self.ym, z0), "stair", k, core.name
        )
        nav.connect(landing, dw)
        nav.connect(dw, corridor_node(self.corr_x0 + 0.8))
        self.plan.spawns.append(
            Spawn(f"f{k}_corridor", (self.corr_x0 + 2.0, self.ym, z0), 0.0, k, corridor.name)
        )
        # The east end: entrance on the ground floor, a window above.
        if k == 0:
            x_door = self.W - EXTERIOR_T / 2
            ext_openings["e"].append(Opening(self.ym, ENTRANCE_W, 0.0, DOOR_H))
            leaf = self._maybe_door(
                "entrance_door", "y", self.ym, x_door, z0, ENTRANCE_W, 1.0, "metal"
            )
            dw = self._doorway(
                "entrance_door",
                k,
                (x_door, self.ym, z0),
                "y",
                ENTRANCE_W,
                ("outside", corridor.name),
                leaf,
            )
            outside = nav.add_node("entrance", (self.W + 1.5, self.ym, 0.0), "spawn", 0, "outside")
            nav.connect(outside, dw)
            nav.connect(dw, corridor_node(self.W - EXTERIOR_T - 0.8))
            self.plan.entrance = outside
            self.plan.spawns.append(
                Spawn("entrance", (self.W + 2.0, self.ym, 0.0), math.pi, 0, "outside")
            )
        elif rng.random() < self.p.window_density:
            name = f"f{k}_corridor_window"
            ext_openings["e"].append(Opening(self.ym, WINDOW_W, SILL, WINDOW_TOP, name))
            self.plan.windows.append(
                Window(
                    name,
                    k,
                    (self.W - EXTERIOR_T / 2, self.ym, z0 + (SILL + WINDOW_TOP) / 2),
                    "y",
                    WINDOW_W,
                    SILL,
                    WINDOW_TOP,
                    corridor.name,
                )
            )
        corridor_node(self.W - EXTERIOR_T - 0.8)
        ids = [corridor_x[x] for x in sorted(corridor_x)]
        for a, b in itertools.pairwise(ids):
            nav.connect(a, b)
        # Exterior walls: south and north run the full length; west and east fit between them.
        ext = self.exterior_mat
        s.wall(
            f"f{k}_ext_s",
            "x",
            EXTERIOR_T / 2,
            0.0,
            self.W,
            z0,
            z1,
            EXTERIOR_T,
            ext,
            k,
            ext_openings["s"],
        )
        s.wall(
            f"f{k}_ext_n",
            "x",
            self.D - EXTERIOR_T / 2,
            0.0,
            self.W,
            z0,
            z1,
            EXTERIOR_T,
            ext,
            k,
            ext_openings["n"],
        )
        s.wall(
            f"f{k}_ext_w",
            "y",
            EXTERIOR_T / 2,
            EXTERIOR_T,
            self.D - EXTERIOR_T,
            z0,
            z1,
            EXTERIOR_T,
            ext,
            k,
            ext_openings["w"],
        )
        s.wall(
            f"f{k}_ext_e",
            "y",
            self.W - EXTERIOR_T / 2,
            EXTERIOR_T,
            self.D - EXTERIOR_T,
            z0,
            z1,
            EXTERIOR_T,
            ext,
            k,
            ext_openings["e"],
        )

    def _windows(self, k, room, axis, fixed, a0, a1, ext_openings, wall) -> None:
        """Windows along one exterior ``wall`` (s, n, w, e) of a room, named after it."""
        openings = ext_openings[wall]
        tag = "x" if axis == "x" else wall  # the long walls' names as they were
        slots = int((a1 - a0 - 0.6) // 2.2)
        if slots <= 0:
            return
        pitch = (a1 - a0) / slots
        for j in range(slots):
            if self.rng.random() >= self.p.window_density:
                continue
            along = round(a0 + pitch * (j + 0.5), 3)
            name = f"{room.name}_window{tag}{j}"
            openings.append(Opening(along, WINDOW_W, SILL, WINDOW_TOP, name))
            zc = k * self.h + (SILL + WINDOW_TOP) / 2
            center = (along, fixed, zc) if axis == "x" else (fixed, along, zc)
            self.plan.windows.append(
                Window(name, k, center, axis, WINDOW_W, SILL, WINDOW_TOP, room.name)
            )

    def _maybe_door(self, name, wall_axis, along, fixed, z0, width, chance, material):
        if self.rng.random() >= chance:
            return None
        leaf_w = width - 2 * LEAF_GAP
        if wall_axis == "x":
            hinge, closed = (along - leaf_w / 2, fixed, z0 + 0.005), (1.0, 0.0)
        else:
            hinge, closed = (fixed, along - leaf_w / 2, z0 + 0.005), (0.0, 1.0)
        return Door(
            name,
            tuple(round(v, 4) for v in hinge),
            closed,
            round(leaf_w, 4),
            DOOR_H - 0.03,
            LEAF_T,
            material,
        )

    def _doorway(self, name, k, center, axis, width, connects, door) -> str:
        self.plan.doorways.append(Doorway(name, k, center, axis, width, DOOR_H, connects, door))
        return self.nav.add_node(name, center, "doorway", k, connects[1])

    # --- slabs and stairs --------------------------------------------------------------------

    def _ground(self) -> None:
        self.s.box(
            "ground",
            "ground",
            (-40.0, -40.0, -1.0),
            (self.W + 40.0, self.D + 40.0, -0.03),
            "earth",
            0,
        )

    def _slabs(self) -> None:
        rect = (0.0, 0.0, self.W, self.D)
        hole = (self.x0s, self.ym - CORRIDOR_W / 2, self.xE0, self.ym + CORRIDOR_W / 2)
        for k in range(self.p.floors + 1):
            z = k * self.h
            kind = "roof" if k == self.p.floors else "floor"
            self.s.slab(
                f"slab{k}",
                kind,
                rect,
                hole if 0 < k < self.p.floors else None,
                z - SLAB_T,
                z,
                "concrete",
                min(k, self.p.floors - 1),
            )

    def _stairs(self) -> None:
        s, nav, h, r = self.s, self.nav, self.h, self.riser
        F = self.p.floors
        laneA = (self.ym - CORRIDOR_W / 2, self.ym - DIVIDER_T / 2)
        laneB = (self.ym + DIVIDER_T / 2, self.ym + CORRIDOR_W / 2)
        for k in range(F - 1):
            z = k * h
            for i in range(1, self.n_half):
                top = z + i * r
                s.box(
                    f"stair{k}_a{i}",
                    "stair",
                    (self.xE0 - i * TREAD, laneA[0], top - 2 * r),
                    (self.xE0 - (i - 1) * TREAD, laneA[1], top),
                    "concrete",
                    k,
                )
                top_b = z + h / 2 + i * r
                s.box(
                    f"stair{k}_b{i}",
                    "stair",
                    (self.xW1 + (i - 1) * TREAD, laneB[0], top_b - 2 * r),
                    (self.xW1 + i * TREAD, laneB[1], top_b),
                    "concrete",
                    k,
                )
            s.box(
                f"stair{k}_half_landing",
                "landing",
                (self.x0s, laneA[0], z + h / 2 - SLAB_T),
                (self.xW1, laneB[1], z + h / 2),
                "concrete",
                k,
            )
            bottom = nav.add_node(
                f"f{k}_flight_a", (self.xE0 + 0.3, self.yA, z), "stair", k, f"f{k}_stair"
            )
            half_a = nav.add_node(
                f"f{k}_half_a", (self.xW1 - 0.6, self.yA, z + h / 2), "stair", k, f"f{k}_stair"
            )
            half_b = nav.add_node(
                f"f{k}_half_b", (self.xW1 - 0.6, self.yB, z + h / 2), "stair", k, f"f{k}_stair"
            )
            top_b = nav.add_node(
                f"f{k + 1}_flight_b",
                (self.xE0 + 0.3, self.yB, z + h),
                "stair",
                k + 1,
                f"f{k + 1}_stair",
            )
            nav.connect(f"f{k}_landing", bottom)
            nav.connect(bottom, half_a)
            nav.connect(half_a, half_b)
            nav.connect(half_b, top_b)
            nav.connect(top_b, f"f{k + 1}_landing")
        if F > 1:
            s.box(
                "stair_divider",
                "wall",
                (self.xW1, laneA[1], 0.0),
                (self.xE0, laneB[0], F * h - SLAB_T),
                "concrete",
                0,
            )
            top = (F - 1) * h
            s.box(
                "stair_top_railing",
                "railing",
                (self.xE0 - 0.05, laneA[0], top),
                (self.xE0, laneA[1], top + RAILING_H),
                "metal",
                F - 1,
            )
            s.box(
                "stair_ground_railing",
                "railing",
                (self.xE0 - 0.05, laneB[0], 0.0),
                (self.xE0, laneB[1], RAILING_H),
                "metal",
                0,
            )
        self.plan.stairwells.append(
            Stairwell(
                "stair",
                self.x0s,
                self.ym - CORRIDOR_W / 2,
                self.x1s,
                self.ym + CORRIDOR_W / 2,
                F,
                round(r, 5),
                TREAD,
                self.n_half - 1,
            )
        )

    def _outside(self) -> None:
        """Spawn points around the building for attackers waiting to go in."""
        for i, (dx, dy) in enumerate(((4.0, -2.0), (4.0, 2.0), (6.0, 0.0))):
            self.plan.spawns.append(
                Spawn(f"outside{i}", (self.W + dx, self.ym + dy, 0.0), math.pi, 0, "outside")
            )
