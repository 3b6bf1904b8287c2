"""The clearer: the baseline building-clearance agent, sweeping room by room, floor by floor.

States and transitions, in the order they are checked (the first that holds is taken)::

    * (not fallback) -> fallback   hit while under evade_health by no enemy seen lately: back
                                   off to the last room (with one in sight it fights on)
    * (not engage) -> engage       an enemy in view (not while mid-reload)
    engage -> reload               magazine empty, or low with nobody in view
    engage -> hold                 out of sight and a body fell: hold for the next one
    engage -> peek                 lost contact while looking into a room: peek again, wait
    engage -> hunt                 the enemy out of sight for a moment: go where it was seen
    (moving or looking) -> reload  magazine empty, out of a fight: sweep, peek, enter, scan,
                                   check and hunt (its own empties in fights; a student's
                                   that it labels in imitation, anywhere)
    sweep|scan -> check            a sound of a fight, or steps close by: turn to it
    peek -> check                  such a sound from behind while looking into a room
    hold -> reload                 magazine low: reload where it holds
    hold -> sweep                  held long enough
    check -> sweep                 looked that way
    hunt -> sweep                  there and looked around, or gave up
    sweep -> peek                  near the point to look into the next room from
    peek -> enter                  looked in (held the aim past a reaction time), or gave up
    sweep|enter -> scan            inside the room it was heading for
    enter -> sweep                 cannot get in
    scan -> reload                 looked all round, magazine low (reload between rooms)
    scan -> sweep                  looked all round: on to the next room
    reload -> sweep                reloaded
    fallback -> sweep              held the fallback position long enough

Looking into a room (peek), as a room-clearer does before stepping through a doorway: from a
point outside, on a line from the room's centre (where a defender posts) out through the
doorway, as far back as the space outside allows, the clearer crouches, turns in whole turn
steps to the heading along that line and edges onto it, so that a defender at its post comes
into sight with the aim already on it, at a range where a standing defender's level aim passes
over a crouched head. In a fight it crouches beyond arm's length and fires at the zone its
level sight line meets (the torso of a standing target when crouched). Everything it uses is
in ``Perception``: the plan's rooms and doorways, its own heading, what it sees and hears.

A sound from far behind (a shot, steps) is met with the quick 180-degree turn, a quarter of a
second, before the last turn steps. After a kill the shots have told the other defenders where
the clearer is, and they come to look: it holds where it fought, crouched, facing the way they
will come (a sound heard since, else its room's nearest doorway), instead of walking out to them.

The sweep plan: the rooms of the entrance floor first, then the next floors up (and down), each
floor's rooms visited nearest first along the navigation graph from where the clearer is. A
room passed through on the way counts as visited. When every room has been visited the sweep
starts again (defenders move), until the episode ends with no defender left.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hpsp.agents.fsm import skills as S
from hpsp.agents.fsm.core import ANY, State, StateMachine, Transition
from hpsp.agents.fsm.profiles import Profile
from hpsp.platform.env.perception import Perception
from hpsp.platform.env.spaces import ACTION_NAMES
from hpsp.platform.sim.steering import wrap_angle
from hpsp.platform.world.plan import Doorway, Room

Vec3 = tuple[float, float, float]
TURN_BRANCH = ACTION_NAMES.index("turn")
SCAN_S = 1.9  # one full turn at 200 deg/s
CHECK_S = 1.0
BEHIND_RAD = math.pi / 2  # a sound farther off the heading than this came from behind
QUICK_TURN_RAD = 2.3  # farther than this (about 130 deg): the quick 180-degree turn first
HUNT_S = 8.0
# The states left for a reload when the magazine is empty (a fight's own rule is engage's).
DRY_RELOAD = ("sweep", "peek", "enter", "scan", "check", "hunt")
HOLD_S = 6.0  # after downing a defender: the others, alarmed by the shots, come within this
DOWNED_S = 2.0  # a death heard this lately counts as one downed in the fight
FALLBACK_HOLD_S = 8.0
ENTERED_M = 1.5  # this close to a room's centre (inside it) and the clearer scans
COVER_DOOR_M = 3.0  # nearer than this to the doorway of a room not yet cleared: face into it
# Looking into a room before going in: from a point on the line from the room's centre out
# through the doorway, as far back as the space outside allows (a standing defender's level aim
# passes over a crouched head from about 4 m on), crouched, heading fixed in whole turn steps
# and the point slid along the line so that the heading looks at the centre exactly.
PEEK_NEAR_M = 1.5  # from the doorway, the least distance of a peek point worth stopping at
PEEK_FAR_M = 3.5  # from the doorway, the most
PEEK_WALL_M = 0.45  # clearance of the peek point from the walls of the space outside
PEEK_SLOW_M = 1.2  # this far from the peek point: crouch and edge in
PEEK_JAMB_M = 0.12  # the sight line's clearance from a jamb
WALL_M = 0.2  # about how thick an interior wall is
PEEK_AT_M = 0.12  # at the peek point
PEEK_HOLD_S = 0.5  # at the peek point, aimed: a defender at its post is in sight by then
PEEK_WAIT_S = 4.0  # after a fight from the peek point: the defender comes back into view
PEEK_GIVE_UP_S = 10.0
CROUCH_FIGHT_M = 1.8  # farther than this a fight is fought crouched
STAND_AIM_TOL = 3.0  # the aim farther off than this many target radii: strafe standing, faster
TORSO_RADIUS_M = 0.19
HEAD_TO_TORSO_M = (0.12, 0.7)  # a level sight line this far under a standing head meets the torso


@dataclass(frozen=True)
class Peek:
    """Where the clearer looks into a room from before going in (see ``Clearer._peek_point``)."""

    centre: Vec3  # the room's centre, where its defender is likeliest to stand
    point: Vec3  # where to stand, outside the doorway
    heading: float  # the heading there, towards the centre
    door: Doorway  # the way in


def _point_behind(door: Doorway, outside: Room, centre: Vec3, back_rad: float) -> Vec3 | None:
    """The point farthest back (PEEK_NEAR_M to PEEK_FAR_M past the doorway) in ``outside`` on the
    ray from ``centre`` along ``back_rad``, if the ray passes through ``door``'s opening."""
    cx, cy = centre[0], centre[1]
    ux, uy = math.cos(back_rad), math.sin(back_rad)
    along, across = (uy, ux) if door.wall_axis == "x" else (ux, uy)  # normal, tangent parts
    if abs(along) < 0.3:
        return None  # too flat to see through the opening
    wall = door.center[1] - cy if door.wall_axis == "x" else door.center[0] - cx
    t = wall / along
    if t <= 0:
        return None
    offset = t * across - (door.center[0] - cx if door.wall_axis == "x" else door.center[1] - cy)
    clear = door.width / 2 - PEEK_JAMB_M - WALL_M * abs(across / along)
    if abs(offset) > clear:
        return None
    best = None
    back = t + PEEK_NEAR_M
    while back <= t + PEEK_FAR_M + 1e-9:
        x, y = cx + ux * back, cy + uy * back
        if outside.contains(x, y, PEEK_WALL_M):
            best = (x, y, door.center[2])
        back += 0.1
    return best


class Marksman(S.Gunner):
    """The clearer's gunner: the ``Gunner``'s reaction, aim error and bursts, but it fires at the
    zone its sight line meets (the torso when crouched against a standing target), crouches for
    a fight at range, and keeps still when the aim is on, so that spread stays at its least.
    The last degrees of aim (under half a turn step) are taken by strafing: while they are many
    (``STAND_AIM_TOL`` target radii) it strafes standing, at walking speed rather than the
    crouched two thirds of it, and crouches again as the aim comes on."""

    def reacting(self, p: Perception, target: S.SeenAgent) -> bool:
        """Whether ``target`` is a new contact whose reaction time has not yet passed."""
        return self.new_contact(p, target) or p.time_s < self.react_at_s - 1e-9

    def engage(self, p: Perception, target: S.SeenAgent, crouch: bool = False) -> np.ndarray:
        crouch = crouch or target.distance_m > CROUCH_FIGHT_M
        a = super().engage(p, target, crouch)
        if a[TURN_BRANCH] != S.NONE or p.time_s < self.react_at_s - 1e-9:
            return a
        # Where the sight line passes the target: under its head (the torso) or through it.
        dist = max(target.distance_m, 0.3)
        below_m = target.pos[2] - (p.eye[2] + dist * math.tan(p.pitch + self.offset[1]))
        lo, hi = HEAD_TO_TORSO_M
        radius = TORSO_RADIUS_M if lo < below_m < hi else S.HEAD_RADIUS_M
        err = self.azimuth_error_rad(target)
        tol = math.atan2(radius, dist)
        fire = self.ready(p) and p.magazine > 0 and abs(err) < 1.2 * tol
        a = S.with_branch(a, "strafe", S.sidestep(err, 0.6 * tol))
        if abs(err) > STAND_AIM_TOL * tol:
            a = S.with_branch(a, "stance", S.NONE)
        return S.with_branch(a, "weapon", S.ATTACK) if fire else a


class Clearer(S.Behaviour):
    """The clearer's state machine over ``Perception``; ``act`` returns an action.

    Args:
        profile: reaction, aim, bursts, nerve and hearing.
        rng: the policy's generator.
    """

    RETREAT = "fallback"

    def __init__(self, profile: Profile, rng: np.random.Generator):
        super().__init__(profile, rng, Marksman.from_profile(profile, rng))
        st = [
            State("sweep", self._sweep, self._enter_sweep),
            State("peek", self._peek, self._enter_peek),
            State("enter", self._enter, self._enter_enter),
            State("scan", self._scan),
            State("engage", self._engage),
            State("hunt", self._hunt, self._enter_hunt),
            State("check", self._check, self._enter_check),
            State("hold", self._hold, self._enter_hold),
            State("reload", self._reload),
            State("fallback", self._fallback, self._enter_fallback),
        ]
        tr = [
            Transition(ANY, "fallback", self._badly_hurt, "badly hurt"),
            Transition(ANY, "engage", self._enemy_ready, "contact"),
            Transition("engage", "reload", self._fight_reload, "magazine low"),
            Transition("engage", "hold", self._downed_one, "one down: hold for the next"),
            Transition("engage", "peek", self._lost_contact_at_peek, "lost contact: peek again"),
            Transition("engage", "hunt", self._lost_contact, "lost contact"),
            *(Transition(state, "reload", self._dry, "magazine empty") for state in DRY_RELOAD),
            Transition("sweep", "check", self._heard_something, "heard"),
            Transition("scan", "check", self._heard_something, "heard"),
            Transition("peek", "check", self._heard_behind, "heard behind"),
            Transition("hold", "reload", self._magazine_low, "reload while holding"),
            Transition("hold", "sweep", lambda p: self._in_state_for(p, HOLD_S), "held"),
            Transition("check", "sweep", lambda p: self._in_state_for(p, CHECK_S), "checked"),
            Transition("hunt", "sweep", self._hunted, "nothing found"),
            Transition("sweep", "peek", self._at_peek, "near the doorway"),
            Transition("peek", "enter", self._peeked, "room looked into"),
            Transition("peek", "enter", lambda p: self._in_state_for(p, PEEK_GIVE_UP_S), "gave up"),
            Transition("sweep", "scan", self._entered, "entered room"),
            Transition("enter", "scan", self._entered, "entered room"),
            Transition("enter", "sweep", self._entry_failed, "cannot get in"),
            Transition("scan", "reload", self._scanned_and_low, "reload between rooms"),
            Transition("scan", "sweep", lambda p: self._in_state_for(p, SCAN_S), "room scanned"),
            Transition("reload", "sweep", self._reloaded, "reloaded"),
            Transition("fallback", "sweep", self._fallback_over, "held"),
        ]
        self.machine = StateMachine(st, tr, "sweep")
        self.reset()

    def reset(self) -> None:
        super().reset()
        self.visited: set[str] = set()
        self.visit_order: list[str] = []
        self.target_room = ""
        self.last_room_node = ""
        self.fell_back_at_s = -math.inf
        self.sound_bearing = 0.0
        self.sound_heard_s = -math.inf
        self.death_heard_s = -math.inf
        self.hold_bearing = 0.0
        self.checked_at_s = -math.inf
        self.look_until_s = math.inf
        self.rooms: list = []
        self.peek: Peek | None = None
        self.peek_settled_s = math.inf
        self.peek_contact = False  # a fight since the peek began

    def act(self, p: Perception) -> np.ndarray:
        if not self.rooms:
            self.rooms = [r for r in p.plan.rooms if r.kind == "room" and r.name in p.nav.nodes]
            self.room_names = {r.name for r in self.rooms}
            self.start_floor = S.floor_of(p.plan, p.pos[2])
        self.track(p)
        room = p.plan.room_at(p.pos)
        if room is not None and room.kind == "room" and room.name not in self.visited:
            self.visited.add(room.name)
            self.visit_order.append(room.name)
            self.last_room_node = room.name
        self._listen(p)
        return self.step_machine(p)

    def _listen(self, p: Perception) -> None:
        for h in p.heard:
            if h.kind == "death":
                self.death_heard_s = p.time_s  # its own kill's too
            if h.own:
                continue
            dist = S.sound_distance_m(h.kind, h.level_db, h.muffled)
            alarm = h.kind in S.ALARM_KINDS and dist < self.profile.hearing_range_m
            close = h.kind in S.MOVEMENT_KINDS and dist < 0.3 * self.profile.hearing_range_m
            if alarm or close:
                self.sound_bearing, self.sound_heard_s = h.bearing_rad, p.time_s

    # --- the sweep plan -----------------------------------------------------------------------

    def next_room(self, p: Perception) -> str:
        """The nearest unvisited room on the nearest floor (from the entrance floor) that has
        one; a new sweep starts when every room has been visited."""
        if len(self.visited) >= len(self.rooms):
            here = p.plan.room_at(p.pos)
            self.visited = {here.name} if here is not None and here.kind == "room" else set()
        left = [r for r in self.rooms if r.name not in self.visited]
        if not left:
            return ""
        floor = min((r.floor for r in left), key=lambda f: (abs(f - self.start_floor), f))
        dist = p.nav.distances(S.nearest_node(p.nav, p.plan, p.pos))
        on_floor = [r for r in left if r.floor == floor and r.name in dist]
        if not on_floor:  # unreachable rooms cannot be cleared
            self.visited.update(r.name for r in left if r.floor == floor)
            return self.next_room(p) if len(self.visited) < len(self.rooms) else ""
        return min(on_floor, key=lambda r: (dist[r.name], r.name)).name

    # --- guards -------------------------------------------------------------------------------

    def _in_state_for(self, p: Perception, seconds: float) -> bool:
        return p.time_s - self.state_since_s >= seconds - 1e-9

    def _badly_hurt(self, p: Perception) -> bool:
        if self.machine.state == "fallback" or p.time_s - self.fell_back_at_s < 10.0:
            return False
        if p.time_s - self.threat_seen_s < S.LOST_CONTACT_S:
            return False  # running from an enemy in sight shows it the back: fight it out
        return self._hurt(p)

    def _heard_something(self, p: Perception) -> bool:
        if self.sound_heard_s != p.time_s or p.time_s - self.checked_at_s < 2.5:
            return False
        return abs(wrap_angle(self.sound_bearing - p.yaw)) > 0.6

    def _heard_behind(self, p: Perception) -> bool:
        """A sound from behind while looking into a room: someone coming up from the back."""
        return self._heard_something(p) and abs(wrap_angle(self.sound_bearing - p.yaw)) > BEHIND_RAD

    def _downed_one(self, p: Perception) -> bool:
        """Out of sight, and a body fell in the fight: the shots will bring the others."""
        return self._lost_contact(p) and p.time_s - self.death_heard_s < DOWNED_S

    def _hunted(self, p: Perception) -> bool:
        looked = self.mover.done and p.time_s > self.look_until_s
        return looked or self._in_state_for(p, HUNT_S)

    def _entered(self, p: Perception) -> bool:
        if not self.target_room:
            return False
        room = p.plan.room_at(p.pos)
        if room is None or room.name != self.target_room:
            return False
        node = p.nav.nodes[self.target_room].pos
        return self.mover.done or math.dist(node[:2], p.pos[:2]) < ENTERED_M

    def _at_peek(self, p: Perception) -> bool:
        if self.peek is None:
            return False
        point = self.peek.point
        if abs(point[2] - p.pos[2]) > 1.0:
            return False
        return math.dist(point[:2], p.pos[:2]) < PEEK_SLOW_M

    def _peeked(self, p: Perception) -> bool:
        hold = PEEK_WAIT_S if self.peek_contact else PEEK_HOLD_S
        return p.time_s - self.peek_settled_s >= hold - 1e-9

    def _lost_contact_at_peek(self, p: Perception) -> bool:
        return self.peek is not None and self._lost_contact(p)

    def _entry_failed(self, p: Perception) -> bool:
        return self.mover.failed or (self.mover.done and not self._entered(p))

    def _scanned_and_low(self, p: Perception) -> bool:
        return self._magazine_low(p) and self._in_state_for(p, SCAN_S)

    def _fallback_over(self, p: Perception) -> bool:
        hold = FALLBACK_HOLD_S * (1.5 - self.profile.aggressiveness)
        return self.mover.done and self._in_state_for(p, hold)

    # --- states -------------------------------------------------------------------------------

    def _enter_sweep(self, p: Perception) -> None:
        if self.target_room and self.target_room in self.visited:
            self.target_room = ""
        if not self.target_room:
            self.target_room = self.next_room(p)
            self.peek = self._peek_point(p, self.target_room) if self.target_room else None
            self.peek_contact = False
        if self.peek is not None and not self._at_peek(p):
            self.mover.to_point(p, self.peek.point)
        elif self.target_room:
            self.mover.to_node(p, self.target_room)
        else:
            self.mover.clear()

    def _peek_point(self, p: Perception, room_name: str) -> Peek | None:
        """Where to look into ``room_name`` from before going in, or None when the way in is
        not through a doorway or the space outside leaves no room to stand back.

        The heading is the whole number of turn steps from the present one nearest the bearing
        from the doorway to the room's centre (the heading only changes in whole steps); the
        point is on the line through the centre at that heading, as far back as the space
        outside the doorway allows, when that line passes through the doorway; else on the line
        through the doorway's middle, and the aim has to be finished in the fight.
        """
        start = S.nearest_node(p.nav, p.plan, p.pos)
        try:
            path = p.nav.shortest_path(start, room_name)
        except ValueError:
            return None
        if len(path) < 2 or p.nav.nodes[path[-2]].kind != "doorway":
            return None
        door = next((d for d in p.plan.doorways if d.name == path[-2]), None)
        if door is None:
            return None
        outside = next(
            (r for r in p.plan.rooms if r.name in door.connects and r.name != room_name), None
        )
        if outside is None:
            return None
        centre = p.nav.nodes[room_name].pos
        to_door = math.atan2(door.center[1] - centre[1], door.center[0] - centre[0])
        step = p.turn_step_rad
        heading = wrap_angle(p.yaw + step * round(wrap_angle(to_door + math.pi - p.yaw) / step))
        for back_rad in (wrap_angle(heading + math.pi), to_door):
            point = _point_behind(door, outside, centre, back_rad)
            if point is not None:
                return Peek(centre, point, heading, door)
        return None

    def _sweep(self, p: Perception) -> np.ndarray:
        if self.target_room in self.visited and not self._entered(p):
            # Passed through it on the way (or it was visited meanwhile): pick the next.
            self.target_room = ""
            self._enter_sweep(p)
        if self.mover.failed or (self.mover.done and not self._entered(p)):
            self.visited.add(self.target_room)  # cannot get in: leave it
            self.target_room = ""
            self._enter_sweep(p)
        return self.mover.step(p, self._cover_bearing(p))

    def _cover_bearing(self, p: Perception) -> float | None:
        """Passing or entering the doorway of a room not yet cleared, the clearer faces into that
        room (its centre) instead of the way it walks, as a clearing team covers each door."""
        here = p.plan.room_at(p.pos)
        here_name = here.name if here is not None else ""
        best, best_d = None, COVER_DOOR_M
        for d in p.plan.doorways:
            if abs(d.center[2] - p.pos[2]) > 1.0:
                continue
            dist = math.dist(d.center[:2], p.pos[:2])
            if dist >= best_d:
                continue
            for name in d.connects:
                if name != here_name and name not in self.visited and name in self.room_names:
                    best, best_d = name, dist
        if best is None:
            return None
        c = p.nav.nodes[best].pos
        return math.atan2(c[1] - p.pos[1], c[0] - p.pos[0])

    def _enter_peek(self, p: Perception) -> None:
        self.mover.clear()
        self.peek_settled_s = math.inf
        if not self.peek_contact:  # the heading has drifted a little since it was planned
            self.peek = self._peek_point(p, self.target_room) or self.peek

    def _peek(self, p: Perception) -> np.ndarray:
        """Crouched, turns to the peek heading (whole steps) and edges to the peek point; holds
        there, its sight on the room's centre."""
        pk = self.peek
        turn = S.face(p, pk.heading)
        if turn == S.NONE and math.dist(pk.point[:2], p.pos[:2]) < PEEK_AT_M:
            self.peek_settled_s = min(self.peek_settled_s, p.time_s)
            return S.action(stance=S.CROUCH, look=S.level_look(p))
        a = S.move_facing(p, pk.point, pk.heading)
        return S.with_branch(a, "stance", S.CROUCH)

    def _enter_enter(self, p: Perception) -> None:
        self.peek, self.peek_contact = None, False
        self.mover.to_node(p, self.target_room)

    def _enter(self, p: Perception) -> np.ndarray:
        return self.mover.step(p, self._cover_bearing(p))

    def _scan(self, p: Perception) -> np.ndarray:
        return S.action(turn=S.LEFT, look=S.level_look(p), stance=S.CROUCH)

    def _engage(self, p: Perception) -> np.ndarray:
        enemy = S.closest_enemy(p)
        if enemy is None:
            return self._face_threat(p)
        a = self.gunner.engage(p, enemy)
        self.peek_contact = self.peek is not None
        if self.peek is not None and self.gunner.reacting(p, enemy):
            return self._peek(p)  # the planned last steps on, until it reacts
        return a

    def _enter_hunt(self, p: Perception) -> None:
        self.look_until_s = math.inf
        if self.threat is not None:
            self.mover.to_point(p, (self.threat[0], self.threat[1], p.pos[2]))
        else:
            self.mover.clear()

    def _hunt(self, p: Perception) -> np.ndarray:
        return self._walk_and_look_round(p, SCAN_S)

    def _enter_check(self, p: Perception) -> None:
        self.checked_at_s = p.time_s

    def _check(self, p: Perception) -> np.ndarray:
        return self._turn_to(p, self.sound_bearing, quick=p.time_s == self.checked_at_s)

    def _turn_to(self, p: Perception, bearing_rad: float, quick: bool) -> np.ndarray:
        """Crouched, turns to a world bearing; with ``quick`` one farther than QUICK_TURN_RAD
        behind gets the quick 180-degree turn (a quarter second against almost a second)."""
        if quick and abs(wrap_angle(bearing_rad - p.yaw)) > QUICK_TURN_RAD:
            return S.action(look=S.level_look(p), stance=S.TURN180)
        return S.action(turn=S.face(p, bearing_rad), look=S.level_look(p), stance=S.CROUCH)

    def _enter_hold(self, p: Perception) -> None:
        """Faces the way the others will come: a sound heard since the body fell, else the
        nearest doorway of the room it is in, else where it looked."""
        self.mover.clear()
        self.hold_bearing = p.yaw
        if self.sound_heard_s >= self.death_heard_s:
            self.hold_bearing = self.sound_bearing
            return
        here = p.plan.room_at(p.pos)
        doors = [d for d in p.plan.doorways if here is not None and here.name in d.connects]
        if doors:
            c = min(doors, key=lambda d: math.dist(d.center[:2], p.pos[:2])).center
            self.hold_bearing = math.atan2(c[1] - p.pos[1], c[0] - p.pos[0])

    def _hold(self, p: Perception) -> np.ndarray:
        heard_now = p.time_s == self.sound_heard_s
        if heard_now:
            self.hold_bearing = self.sound_bearing
        return self._turn_to(p, self.hold_bearing, quick=heard_now)

    def _enter_fallback(self, p: Perception) -> None:
        self.fell_back_at_s = p.time_s
        here = p.plan.room_at(p.pos)
        back = self.last_room_node
        if here is not None and back == here.name:
            earlier = [r for r in self.visit_order if r != here.name]
            back = earlier[-1] if earlier else ""
        if back:
            self.mover.to_node(p, back)
        elif p.plan.entrance:
            self.mover.to_node(p, p.plan.entrance)
        else:
            self.mover.clear()

    def _fallback(self, p: Perception) -> np.ndarray:
        if self.mover.active:
            return self._retreat(p)
        return self._face_threat(p, stance=S.CROUCH)
