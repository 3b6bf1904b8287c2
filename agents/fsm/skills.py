"""Skills FSM behaviours share: discrete actions, aiming and firing bursts, walking the nav graph.

Everything here reads only a ``Perception`` (own state, what is seen and heard, the map) and
answers with a MultiDiscrete action of the shared action space, so an FSM agent is held to the
same body as every other agent: one agent step turns by ``Perception.turn_step_rad``, and aiming
finer than that takes strafing, as it would a player on a keyboard.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hpsp.agents.fsm.profiles import Profile
from hpsp.platform.env.perception import SOURCE_LEVEL_DB, Perception, SeenAgent
from hpsp.platform.env.spaces import ACTION_NAMES
from hpsp.platform.sim.steering import (
    FACING_RAD,
    heading_error,
    reached,
    step_towards,
    wrap_angle,
)
from hpsp.platform.world.plan import NavGraph, Plan

Vec3 = tuple[float, float, float]

# Values of the action branches (index in each branch's value list, spaces.ACTION_BRANCHES).
NONE, FORWARD, BACK = 0, 1, 2
LEFT, RIGHT = 1, 2
UP, DOWN = 1, 2
JUMP, CROUCH, TURN180 = 1, 2, 3
ATTACK, RELOAD = 1, 2
_BRANCH = {name: i for i, name in enumerate(ACTION_NAMES)}
_TOWARDS = (NONE, LEFT, RIGHT)  # by step_towards' answer: 0, +1 (left or up), -1 (right or down)

HEAD_RADIUS_M = 0.12  # a little under the head's half-width: a round inside it hits
ALARM_KINDS = ("shot", "impact", "hurt", "death")  # sounds of a fight
MOVEMENT_KINDS = ("footstep", "door", "land", "reload_start", "reload_end", "empty_click")
LOST_CONTACT_S = 0.6  # an enemy out of sight this long and the fight is over
OPEN_LOSS_LIMIT_DB = 32.0  # spreading loss at 40 m: quieter than that indoors means a wall
WALL_LOSS_DB = 30.0  # about what a concrete or brick wall takes off a sound


def action(
    move: int = NONE,
    strafe: int = NONE,
    turn: int = NONE,
    look: int = NONE,
    stance: int = NONE,
    zoom: int = NONE,
    weapon: int = NONE,
) -> np.ndarray:
    """A MultiDiscrete action from branch values (the module's constants)."""
    return np.array([move, strafe, turn, look, stance, zoom, weapon], dtype=np.int64)


def with_branch(a: np.ndarray, branch: str, value: int) -> np.ndarray:
    """``a`` with one branch set (in place), e.g. ``with_branch(a, "stance", CROUCH)``."""
    a[_BRANCH[branch]] = value
    return a


def towards(error_rad: float, step_rad: float) -> int:
    """The turn (LEFT, RIGHT) or look (UP, DOWN) value, or NONE, that steps an angle
    ``error_rad`` off (+ left or up) towards its target (``steering.step_towards``)."""
    return _TOWARDS[step_towards(error_rad, step_rad)]


def level_look(p: Perception) -> int:
    """Brings the view back to the horizontal."""
    return towards(-p.pitch, p.look_step_rad)


def floor_of(plan: Plan, z_m: float) -> int:
    return max(0, min(plan.floors - 1, round(z_m / plan.floor_height)))


def nearest_node(nav: NavGraph, plan: Plan, pos: Vec3) -> str:
    """The nearest navigation node in the room of ``pos`` (its own node or a doorway of it),
    else the nearest on its floor: never one behind a wall when the room has one."""
    room = plan.room_at(pos)
    if room is not None:
        mine = [
            n
            for n in nav.nodes.values()
            if abs(n.pos[2] - room.z) < 1.0
            and (n.room == room.name or room.contains(n.pos[0], n.pos[1], 0.2))
        ]
        if mine:
            return min(mine, key=lambda n: math.dist(n.pos, pos)).id
    return nav.nearest(pos, floor_of(plan, pos[2]))


def sound_distance_m(kind: str, level_db: float, muffled: bool = False) -> float:
    """A guess at how far a heard sound was, from its level and how loud such sounds are.

    Spreading alone (inverse distance) when the sound is clear and that gives a plausible
    distance indoors; otherwise the sound is taken to have come through a wall, which costs
    about ``WALL_LOSS_DB``.
    """
    loss_db = SOURCE_LEVEL_DB.get(kind, 80.0) - level_db
    if muffled or loss_db > OPEN_LOSS_LIMIT_DB:
        loss_db -= WALL_LOSS_DB
    return float(min(80.0, max(0.5, 10.0 ** (loss_db / 20.0))))


def sound_point(p: Perception, bearing_rad: float, distance_m: float) -> Vec3:
    """Where a sound heard in direction ``bearing_rad`` about ``distance_m`` away seems to be:
    the first room (other than the listener's) that direction crosses within that distance,
    else the point at that distance, kept inside the map's footprint, on the listener's floor."""
    xmin, ymin, xmax, ymax = p.plan.bounds
    here = p.plan.room_at(p.pos)
    c, s = math.cos(bearing_rad), math.sin(bearing_rad)
    r = 0.5
    while r < distance_m:
        q = (p.pos[0] + r * c, p.pos[1] + r * s, p.pos[2])
        room = p.plan.room_at(q)
        if room is not None and (here is None or room.name != here.name):
            if room.kind == "room" and room.name in p.nav.nodes:
                return p.nav.nodes[room.name].pos
            return q
        r += 0.5
    x = p.pos[0] + distance_m * c
    y = p.pos[1] + distance_m * s
    return (min(max(x, xmin + 0.5), xmax - 0.5), min(max(y, ymin + 0.5), ymax - 0.5), p.pos[2])


class Behaviour:
    """What the defender and the clearer share: hits taken, the last threat seen, when to fight
    and reload, backing off under fire, walking somewhere to look round, and stepping their
    machine (``state_since_s`` is when its current state began; ``RETREAT`` names the state in
    which it backs off; ``look_until_s`` is when a look round ends).

    Args:
        profile: reaction, aim, bursts, nerve and hearing.
        rng: the policy's generator.
        gunner: the role's gunner.
    """

    RETREAT: str
    machine: Any
    last_health: float
    hit_at_s: float
    threat: Vec3 | None
    threat_seen_s: float
    state_since_s: float
    look_until_s: float

    def __init__(self, profile: Profile, rng: np.random.Generator, gunner: Gunner):
        self.profile = profile
        self.rng = rng
        self.gunner = gunner
        self.mover = Mover(rng)

    def reset(self) -> None:
        """Back to the start of an episode: the machine, the gunner, the mover and what it saw."""
        self.machine.reset()
        self.gunner.reset()
        self.mover.clear()
        self.last_health = math.inf
        self.hit_at_s = -math.inf
        self.threat = None
        self.threat_seen_s = -math.inf
        self.state_since_s = 0.0

    @property
    def state(self) -> str:
        return self.machine.state

    def track(self, p: Perception) -> None:
        if p.health < self.last_health - 1e-6:
            self.hit_at_s = p.time_s
        self.last_health = p.health
        enemy = closest_enemy(p)
        if enemy is not None:
            self.threat, self.threat_seen_s = enemy.pos, p.time_s

    def step_machine(self, p: Perception) -> np.ndarray:
        before = self.machine.state
        a = self.machine.step(p, p.tick)
        if self.machine.state != before:
            self.state_since_s = p.time_s
        return a

    # --- guards -------------------------------------------------------------------------------

    def _hurt(self, p: Perception) -> bool:
        """Hit just now, with health under the profile's ``evade_health``."""
        return p.health < self.profile.evade_health and p.time_s - self.hit_at_s < 0.5

    def _enemy_ready(self, p: Perception) -> bool:
        if self.machine.state == self.RETREAT and self.mover.active:
            return False  # still backing off; it fires on the way when the enemy lines up
        return bool(p.enemies_in_view) and not (p.reloading and p.magazine == 0)

    def _fight_reload(self, p: Perception) -> bool:
        """In a fight: reload when empty, or when low and nobody is in view."""
        if p.ammo <= p.magazine:
            return False  # nothing left to load
        low = p.magazine < self.profile.reload_below * p.magazine_size
        return p.magazine == 0 or (low and not p.enemies_in_view)

    def _lost_contact(self, p: Perception) -> bool:
        return not p.enemies_in_view and p.time_s - self.threat_seen_s > LOST_CONTACT_S

    def _dry(self, p: Perception) -> bool:
        """The magazine empty, with rounds left to load."""
        return p.magazine == 0 and p.ammo > 0

    def _magazine_low(self, p: Perception) -> bool:
        return p.ammo > p.magazine and p.magazine < self.profile.reload_below * p.magazine_size

    def _reloaded(self, p: Perception) -> bool:
        return not p.reloading and (p.magazine == p.magazine_size or p.ammo == p.magazine)

    # --- actions ------------------------------------------------------------------------------

    def _face_threat(self, p: Perception, stance: int = NONE) -> np.ndarray:
        if self.threat is None:
            return action(stance=stance)
        bearing = math.atan2(self.threat[1] - p.pos[1], self.threat[0] - p.pos[0])
        return action(turn=face(p, bearing), look=level_look(p), stance=stance)

    def _reload(self, p: Perception) -> np.ndarray:
        """Reloads, facing the threat if it was seen lately."""
        weapon = RELOAD if not p.reloading and p.magazine < p.magazine_size else NONE
        a = self._face_threat(p) if p.time_s - self.threat_seen_s < 5.0 else action()
        return with_branch(a, "weapon", weapon)

    def _walk_and_look_round(self, p: Perception, look_s: float) -> np.ndarray:
        """Walks the mover's path; there, turns round for ``look_s`` (until ``look_until_s``, set
        on arrival when it is infinite)."""
        if self.mover.active:
            return self.mover.step(p)
        if self.look_until_s == math.inf:
            self.look_until_s = p.time_s + look_s
        return action(turn=LEFT, look=level_look(p))

    def _retreat(self, p: Perception) -> np.ndarray:
        """Backs off along the mover's path, firing on the way when the enemy lines up."""
        a = self.mover.step(p)
        enemy = closest_enemy(p)
        if enemy is not None and abs(enemy.azimuth_rad) < 0.1 and p.magazine > 0:
            a = with_branch(a, "weapon", ATTACK)
        return a


class Gunner:
    """Fights one enemy in view: reaction time, aim error, bursts, reloading when empty.

    Aim is a feedback loop on what is seen: whole turn steps while the target is more than half
    a turn step off, then strafing sideways (which swings the bearing slowly) until the aim
    point, offset by this burst's aim error, is inside the target's head; then a burst.

    Args:
        reaction_time_s: from a new contact to the first response.
        aim_error_rad: standard deviation of the aim offset, drawn for each burst.
        burst_rounds: rounds per burst.
        burst_pause_s: pause between bursts.
        rng: the policy's generator.
    """

    def __init__(
        self,
        reaction_time_s: float,
        aim_error_rad: float,
        burst_rounds: int,
        burst_pause_s: float,
        rng: np.random.Generator,
    ):
        self.reaction_time_s = reaction_time_s
        self.aim_error_rad = aim_error_rad
        self.burst_rounds = burst_rounds
        self.burst_pause_s = burst_pause_s
        self.rng = rng
        self.reset()

    @classmethod
    def from_profile(cls, profile, rng: np.random.Generator) -> Gunner:
        """A gunner with a profile's reaction time, aim error and bursts."""
        return cls(
            profile.reaction_time_s,
            math.radians(profile.aim_error_deg),
            profile.burst_rounds,
            profile.burst_pause_s,
            rng,
        )

    def reset(self) -> None:
        self.target = -1
        self.last_seen_s = -math.inf
        self.react_at_s = 0.0
        self.burst_fired = 0
        self.pause_until_s = -math.inf
        self.last_magazine = -1
        self.offset = (0.0, 0.0)

    def _new_offset(self) -> None:
        az, el = (
            self.rng.normal(0.0, self.aim_error_rad, 2).tolist() if self.aim_error_rad else (0, 0)
        )
        self.offset = (az, el)

    def new_contact(self, p: Perception, target: SeenAgent) -> bool:
        """Whether ``target`` is another enemy than the last, or the last one after a second out
        of sight: a contact to react to afresh."""
        return target.index != self.target or p.time_s - self.last_seen_s > 1.0

    def azimuth_error_rad(self, target: SeenAgent) -> float:
        """How far (+ left) this burst's aim point on ``target`` is from the centre of view."""
        return wrap_angle(target.azimuth_rad + self.offset[0])

    def ready(self, p: Perception) -> bool:
        """Not pausing between bursts and not reloading."""
        return p.time_s >= self.pause_until_s - 1e-9 and not p.reloading

    def engage(self, p: Perception, target: SeenAgent, crouch: bool = False) -> np.ndarray:
        """This step's action against ``target`` (which ``p`` sees)."""
        now = p.time_s
        if self.new_contact(p, target):
            self.target = target.index
            self.react_at_s = now + self.reaction_time_s
            self.burst_fired = 0
            self._new_offset()
        self.last_seen_s = now
        stance = CROUCH if crouch else NONE
        if self.last_magazine >= 0 and p.magazine < self.last_magazine:
            self.burst_fired += self.last_magazine - p.magazine
        self.last_magazine = p.magazine
        if now < self.react_at_s - 1e-9:
            return action(stance=stance)
        if p.magazine == 0:
            return action(stance=stance, weapon=RELOAD if not p.reloading else NONE)
        if self.burst_fired >= self.burst_rounds:
            self.burst_fired = 0
            self.pause_until_s = now + self.burst_pause_s
            self._new_offset()
        err = self.azimuth_error_rad(target)
        el_err = target.elevation_rad + self.offset[1] - p.pitch
        tol = math.atan2(HEAD_RADIUS_M, max(target.distance_m, 0.3))  # the head, either way
        look = towards(el_err, p.look_step_rad)
        # A look step (0.3 rad) is too coarse for a low target at range: drop to its level.
        if (
            (look == NONE and el_err < -tol and not p.crouched)
            or crouch
            or (p.crouched and el_err < tol)
        ):
            stance = CROUCH
        turn = towards(err, p.turn_step_rad)
        strafe = sidestep(err, tol) if turn == NONE else NONE
        fire = self.ready(p) and turn == NONE and abs(err) < 2.5 * tol
        return action(
            strafe=strafe, turn=turn, look=look, stance=stance, weapon=ATTACK if fire else NONE
        )


@dataclass
class _Progress:
    pos: Vec3
    time_s: float


class Mover:
    """Walks the navigation graph to a node or a point, and gets itself unstuck.

    ``done`` once there (or given up: ``failed``). A body that has not moved 0.4 m in 1.5 s
    while walking sidesteps for a moment and, after a few tries, plans again from where it is.
    """

    REACH_M = 0.6  # waypoints on the way
    FINAL_REACH_M = 0.4

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.clear()

    def clear(self) -> None:
        self.waypoints: list[Vec3] = []
        self.nodes: list[str] = []
        self.index = 0
        self.goal: Vec3 | None = None
        self.failed = False
        self._progress: _Progress | None = None
        self._unstick_steps = 0
        self._unstick_dir = LEFT
        self._tries = 0
        self._goal_node = ""
        self._point: Vec3 | None = None
        self.banned: frozenset[str] = frozenset()

    @property
    def done(self) -> bool:
        return self.failed or self.index >= len(self.waypoints)

    @property
    def active(self) -> bool:
        return bool(self.waypoints) and not self.done

    def to_node(self, p: Perception, node: str) -> None:
        self._plan(p, node, None)

    def to_point(self, p: Perception, point: Vec3) -> None:
        self._plan(p, nearest_node(p.nav, p.plan, point), point)

    def _plan(self, p: Perception, node: str, point: Vec3 | None, keep_tries: bool = False):
        tries, banned = (self._tries, self.banned) if keep_tries else (0, frozenset())
        self.clear()
        self._tries, self.banned = tries, banned
        self._goal_node, self._point = node, point
        start = nearest_node(p.nav, p.plan, p.pos)
        try:
            self.nodes = p.nav.shortest_path(start, node, self.banned)
        except ValueError:
            self.failed = True
            return
        self.waypoints = [p.nav.nodes[n].pos for n in self.nodes]
        if point is not None:
            self.waypoints.append(tuple(point))
        self.goal = self.waypoints[-1]
        # Skip the start node when the body is already past it towards the next.
        if len(self.waypoints) > 1:
            a, b = self.waypoints[0], self.waypoints[1]
            if math.dist(p.pos[:2], b[:2]) < math.dist(a[:2], b[:2]):
                self.index = 1
        self._progress = _Progress(p.pos, p.time_s)

    def step(self, p: Perception, face_rad: float | None = None) -> np.ndarray:
        """This step's action along the path (NONE everywhere once done); with ``face_rad`` the
        body keeps turning to face that world bearing while it walks."""
        while not self.done:
            w = self.waypoints[self.index]
            reach = self.FINAL_REACH_M if self.index == len(self.waypoints) - 1 else self.REACH_M
            if reached(p.pos, w, reach):
                self.index += 1
            else:
                break
        if self.done:
            return action(look=level_look(p))
        if self._unstick_steps > 0:
            self._unstick_steps -= 1
            back = self._unstick_steps % 2 == 0
            return action(move=BACK if back else NONE, strafe=self._unstick_dir)
        prog = self._progress
        if prog is None or math.dist(prog.pos, p.pos) > 0.4:
            self._progress = _Progress(p.pos, p.time_s)
        elif p.time_s - prog.time_s > 1.5:
            self._tries += 1
            if self._tries > 4:
                self.failed = True
                return action()
            if self._tries % 2 == 0:
                # Stuck twice on the way to the same node (a jammed door): go round it.
                k = min(self.index, len(self.nodes) - 1)
                if self.nodes:
                    self.banned = self.banned | {self.nodes[k]}
                self._plan(p, self._goal_node, self._point, True)
                if self.done:  # no way round
                    return action()
            self._unstick_steps = 4
            self._unstick_dir = LEFT if self.rng.random() < 0.5 else RIGHT
            self._progress = _Progress(p.pos, p.time_s)
        w = self.waypoints[self.index]
        if face_rad is not None:
            return move_facing(p, w, face_rad)
        err = heading_error(p.pos, p.yaw, w)
        turn = towards(err, p.turn_step_rad)
        move = FORWARD if abs(err) < FACING_RAD else NONE
        return action(move=move, turn=turn, look=level_look(p))


def sidestep(error_rad: float, tolerance_rad: float) -> int:
    """The strafe (LEFT, RIGHT) that swings an aim ``error_rad`` off (+ left) inwards, stepping
    towards the target's side, or NONE within ``tolerance_rad``."""
    if abs(error_rad) <= tolerance_rad:
        return NONE
    return LEFT if error_rad > 0 else RIGHT


def face(p: Perception, bearing_rad: float) -> int:
    """The turn that brings the heading towards a world bearing."""
    return towards(wrap_angle(bearing_rad - p.yaw), p.turn_step_rad)


def closest_enemy(p: Perception) -> SeenAgent | None:
    enemies = p.enemies_in_view
    return min(enemies, key=lambda s: s.distance_m) if enemies else None


# Body-frame directions of the (move, strafe) pairs, + left of facing.
_MOVES = (
    (0.0, FORWARD, NONE),
    (math.pi / 4, FORWARD, LEFT),
    (math.pi / 2, NONE, LEFT),
    (3 * math.pi / 4, BACK, LEFT),
    (math.pi, BACK, NONE),
    (-3 * math.pi / 4, BACK, RIGHT),
    (-math.pi / 2, NONE, RIGHT),
    (-math.pi / 4, FORWARD, RIGHT),
)


def move_facing(p: Perception, target: Vec3, bearing_rad: float) -> np.ndarray:
    """Moves towards ``target`` while turning to face ``bearing_rad`` (covering a doorway while
    walking past or through it): the move/strafe pair nearest the direction of travel."""
    travel = math.atan2(target[1] - p.pos[1], target[0] - p.pos[0]) - p.yaw
    _, move, strafe = min(_MOVES, key=lambda m: abs(wrap_angle(travel - m[0])))
    return action(move=move, strafe=strafe, turn=face(p, bearing_rad), look=level_look(p))
