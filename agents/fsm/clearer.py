"""The clearer: the baseline building-clearance agent, sweeping room by room, floor by floor.

States and transitions, in the order they are checked (the first that holds is taken)::

    * (not fallback) -> fallback   hit while under evade_health: back off to the last room
    * (not engage) -> engage       an enemy in view (not while mid-reload)
    engage -> reload               magazine empty, or low with nobody in view
    engage -> hunt                 the enemy out of sight for a moment: go where it was seen
    sweep|scan -> check            a sound of a fight, or steps close by: turn to it
    check -> sweep                 looked that way
    hunt -> sweep                  there and looked around, or gave up
    sweep -> scan                  inside the room it was heading for
    scan -> reload                 looked all round, magazine low (reload between rooms)
    scan -> sweep                  looked all round: on to the next room
    reload -> sweep                reloaded
    fallback -> sweep              held the fallback position long enough

The sweep plan: the rooms of the entrance floor first, then the next floors up (and down), each
floor's rooms visited nearest first along the navigation graph from where the clearer is. A
room passed through on the way counts as visited. When every room has been visited the sweep
starts again (defenders move), until the episode ends with no defender left.
"""

from __future__ import annotations

import math

import numpy as np

from hpsp.agents.fsm import skills as S
from hpsp.agents.fsm.core import ANY, State, StateMachine, Transition
from hpsp.agents.fsm.profiles import Profile
from hpsp.platform.env.perception import Perception
from hpsp.platform.sim.steering import wrap_angle

Vec3 = tuple[float, float, float]
LOST_CONTACT_S = 0.6
SCAN_S = 1.9  # one full turn at 200 deg/s
CHECK_S = 1.0
HUNT_S = 8.0
FALLBACK_HOLD_S = 8.0
ENTERED_M = 1.5  # this close to a room's centre (inside it) and the clearer scans
COVER_DOOR_M = 3.0  # nearer than this to the doorway of a room not yet cleared: face into it


class Clearer:
    """The clearer's state machine over ``Perception``; ``act`` returns an action.

    Args:
        profile: reaction, aim, bursts, nerve and hearing.
        rng: the policy's generator.
    """

    def __init__(self, profile: Profile, rng: np.random.Generator):
        self.profile = profile
        self.rng = rng
        self.gunner = S.Gunner(
            profile.reaction_time_s,
            math.radians(profile.aim_error_deg),
            profile.burst_rounds,
            profile.burst_pause_s,
            rng,
        )
        self.mover = S.Mover(rng)
        st = [
            State("sweep", self._sweep, self._enter_sweep),
            State("scan", self._scan),
            State("engage", self._engage),
            State("hunt", self._hunt, self._enter_hunt),
            State("check", self._check, self._enter_check),
            State("reload", self._reload),
            State("fallback", self._fallback, self._enter_fallback),
        ]
        tr = [
            Transition(ANY, "fallback", self._badly_hurt, "badly hurt"),
            Transition(ANY, "engage", self._enemy_ready, "contact"),
            Transition("engage", "reload", self._engage_reload, "magazine low"),
            Transition("engage", "hunt", self._lost_contact, "lost contact"),
            Transition("sweep", "check", self._heard_something, "heard"),
            Transition("scan", "check", self._heard_something, "heard"),
            Transition("check", "sweep", lambda p: self._in_state_for(p, CHECK_S), "checked"),
            Transition("hunt", "sweep", self._hunted, "nothing found"),
            Transition("sweep", "scan", self._entered, "entered room"),
            Transition("scan", "reload", self._scanned_and_low, "reload between rooms"),
            Transition("scan", "sweep", lambda p: self._in_state_for(p, SCAN_S), "room scanned"),
            Transition("reload", "sweep", self._reloaded, "reloaded"),
            Transition("fallback", "sweep", self._fallback_over, "held"),
        ]
        self.machine = StateMachine(st, tr, "sweep")
        self.reset()

    def reset(self) -> None:
        self.machine.reset()
        self.gunner.reset()
        self.mover.clear()
        self.visited: set[str] = set()
        self.visit_order: list[str] = []
        self.target_room = ""
        self.last_room_node = ""
        self.last_health = math.inf
        self.hit_at_s = -math.inf
        self.fell_back_at_s = -math.inf
        self.threat: Vec3 | None = None
        self.threat_seen_s = -math.inf
        self.sound_bearing = 0.0
        self.sound_heard_s = -math.inf
        self.checked_at_s = -math.inf
        self.state_since_s = 0.0
        self.look_until_s = math.inf
        self.rooms: list = []

    @property
    def state(self) -> str:
        return self.machine.state

    def act(self, p: Perception) -> np.ndarray:
        if not self.rooms:
            self.rooms = [r for r in p.plan.rooms if r.kind == "room" and r.name in p.nav.nodes]
            self.room_names = {r.name for r in self.rooms}
            self.start_floor = S.floor_of(p.plan, p.pos[2])
        if p.health < self.last_health - 1e-6:
            self.hit_at_s = p.time_s
        self.last_health = p.health
        room = S.room_at(p.plan, p.pos)
        if room is not None and room.kind == "room" and room.name not in self.visited:
            self.visited.add(room.name)
            self.visit_order.append(room.name)
            self.last_room_node = room.name
        enemy = S.closest_enemy(p)
        if enemy is not None:
            self.threat, self.threat_seen_s = enemy.pos, p.time_s
        self._listen(p)
        before = self.machine.state
        a = self.machine.step(p, p.tick)
        if self.machine.state != before:
            self.state_since_s = p.time_s
        return a

    def _listen(self, p: Perception) -> None:
        for h in p.heard:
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
            here = S.room_at(p.plan, p.pos)
            self.visited = {here.name} if here is not None and here.kind == "room" else set()
        left = [r for r in self.rooms if r.name not in self.visited]
        if not left:
            return ""
        floor = min((r.floor for r in left), key=lambda f: (abs(f - self.start_floor), f))
        dist = S.path_lengths(p.nav, S.nearest_node(p.nav, p.plan, p.pos))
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
        return p.health < self.profile.evade_health and p.time_s - self.hit_at_s < 0.5

    def _enemy_ready(self, p: Perception) -> bool:
        if self.machine.state == "fallback" and self.mover.active:
            return False  # still backing off; it fires on the way when the enemy lines up
        return bool(p.enemies_in_view) and not (p.reloading and p.magazine == 0)

    def _engage_reload(self, p: Perception) -> bool:
        if p.ammo <= p.magazine:
            return False
        low = p.magazine < self.profile.reload_below * p.magazine_size
        return p.magazine == 0 or (low and not p.enemies_in_view)

    def _lost_contact(self, p: Perception) -> bool:
        return not p.enemies_in_view and p.time_s - self.threat_seen_s > LOST_CONTACT_S

    def _heard_something(self, p: Perception) -> bool:
        if self.sound_heard_s != p.time_s or p.time_s - self.checked_at_s < 2.5:
            return False
        return abs(wrap_angle(self.sound_bearing - p.yaw)) > 0.6

    def _hunted(self, p: Perception) -> bool:
        looked = self.mover.done and p.time_s > self.look_until_s
        return looked or self._in_state_for(p, HUNT_S)

    def _entered(self, p: Perception) -> bool:
        if not self.target_room:
            return False
        room = S.room_at(p.plan, p.pos)
        if room is None or room.name != self.target_room:
            return False
        node = p.nav.nodes[self.target_room].pos
        return self.mover.done or math.dist(node[:2], p.pos[:2]) < ENTERED_M

    def _scanned_and_low(self, p: Perception) -> bool:
        low = p.magazine < self.profile.reload_below * p.magazine_size and p.ammo > p.magazine
        return low and self._in_state_for(p, SCAN_S)

    def _reloaded(self, p: Perception) -> bool:
        return not p.reloading and (p.magazine == p.magazine_size or p.ammo == p.magazine)

    def _fallback_over(self, p: Perception) -> bool:
        hold = FALLBACK_HOLD_S * (1.5 - self.profile.aggressiveness)
        return self.mover.done and self._in_state_for(p, hold)

    # --- states -------------------------------------------------------------------------------

    def _enter_sweep(self, p: Perception) -> None:
        if self.target_room and self.target_room in self.visited:
            self.target_room = ""
        if not self.target_room:
            self.target_room = self.next_room(p)
        if self.target_room:
            self.mover.to_node(p, self.target_room)
        else:
            self.mover.clear()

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
        here = S.room_at(p.plan, p.pos)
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

    def _scan(self, p: Perception) -> np.ndarray:
        return S.action(turn=S.LEFT, look=S.level_look(p))

    def _engage(self, p: Perception) -> np.ndarray:
        enemy = S.closest_enemy(p)
        if enemy is None:
            return self._face_threat(p)
        return self.gunner.engage(p, enemy)

    def _face_threat(self, p: Perception, stance: int = S.NONE) -> np.ndarray:
        if self.threat is None:
            return S.action(stance=stance)
        bearing = math.atan2(self.threat[1] - p.pos[1], self.threat[0] - p.pos[0])
        return S.action(turn=S.face(p, bearing), look=S.level_look(p), stance=stance)

    def _enter_hunt(self, p: Perception) -> None:
        self.look_until_s = math.inf
        if self.threat is not None:
            self.mover.to_point(p, (self.threat[0], self.threat[1], p.pos[2]))
        else:
            self.mover.clear()

    def _hunt(self, p: Perception) -> np.ndarray:
        if self.mover.active:
            return self.mover.step(p)
        if self.look_until_s == math.inf:
            self.look_until_s = p.time_s + SCAN_S
        return S.action(turn=S.LEFT, look=S.level_look(p))

    def _enter_check(self, p: Perception) -> None:
        self.checked_at_s = p.time_s

    def _check(self, p: Perception) -> np.ndarray:
        return S.action(turn=S.face(p, self.sound_bearing), look=S.level_look(p))

    def _reload(self, p: Perception) -> np.ndarray:
        weapon = S.RELOAD if not p.reloading and p.magazine < p.magazine_size else S.NONE
        a = self._face_threat(p) if p.time_s - self.threat_seen_s < 5.0 else S.action()
        return S.with_branch(a, "weapon", weapon)

    def _enter_fallback(self, p: Perception) -> None:
        self.fell_back_at_s = p.time_s
        here = S.room_at(p.plan, p.pos)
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
            a = self.mover.step(p)
            enemy = S.closest_enemy(p)
            if enemy is not None and abs(enemy.azimuth_rad) < 0.1 and p.magazine > 0:
                a = S.with_branch(a, "weapon", S.ATTACK)
            return a
        return self._face_threat(p, stance=S.CROUCH)
