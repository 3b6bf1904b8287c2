"""Combat: the System that fires weapons, applies hits to health and armour, and keeps the score.

Wire it into a simulation as ``Simulation(world, systems=[Combat(world, CombatConfig(), seed=s)])``.
Per tick it reads each live agent's command (attack, reload, zoom), fires rounds into its
``Ballistics``, advances them every physics substep, turns hits into damage, deaths and kills,
and records events (shot, hit, hurt, kill, death, reload_start, reload_end, empty_click, impact)
in ``sim.events``. Scenarios decide about respawning: set ``respawn_delay_s``, or call
``respawn`` from an ``on_death`` callback or whenever they like.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Annotated

import mujoco
import numpy as np

from hpsp.platform.sim.ballistics import (
    DEFAULT_CAPACITY,
    Ballistics,
    BodyHit,
    Impact,
    perturb_direction,
    vec3,
)
from hpsp.platform.sim.events import Event
from hpsp.platform.sim.weapons import (
    HIT_ZONES,
    WeaponSpec,
    WeaponState,
    default_weapons,
    spread_deg,
)
from hpsp.platform.timebase import ticks
from hpsp.platform.world import body
from hpsp.platform.world.compile import World
from hpsp.platform.world.validation import Check, Where, validate_fields

ZERO_RANGE_M = 100.0  # where the sights meet the bore when the sight line meets nothing
MIN_AIM_RANGE_M = 1.0  # nearer than this, the round leaves from the eye along the sight line
AIM_REACH_M = 500.0

DeathCallback = Callable[["object", int, int], None]  # (sim, victim, killer)


# A killed body's geoms that would stand higher than this once it lies (the rifle, held out
# forward) are dropped flat on the floor at this height instead.
DROPPED_ABOVE_M, DROPPED_AT_M = 0.3, 0.05


@dataclass(frozen=True)
class CombatConfig:
    """How combat is scored and what bodies carry.

    Attributes:
        loadout: weapon names (table entries) every agent carries; the first is selected.
        start_health: health at episode start and respawn (0-100).
        start_armour: armour points at episode start and respawn (0-max_armour).
        max_armour: most armour points a body can carry.
        armour_absorption: share of a hit's damage the armour takes while it lasts (0-1).
        armour_wear: armour points lost per point of damage it absorbs.
        armour_zones: hit zones the armour covers.
        friendly_fire: whether rounds hurt team-mates (counted apart from enemy hits either way).
        teams: team id per agent; None puts every agent on its own team.
        auto_reload: start a reload when the trigger is pulled on an empty magazine.
        max_rounds: capacity of the projectile arrays.
        respawn_delay_s: respawn at the spawn point this long after death; None stays dead.
    """

    loadout: Annotated[tuple[str, ...], Check(min_items=1)] = ("rifle",)
    start_health: Annotated[float, Check(0.0, 100.0, low_open=True)] = 100.0
    start_armour: Annotated[float, Check(0.0, 1000.0)] = 0.0
    max_armour: Annotated[float, Check(0.0, 1000.0)] = 100.0
    armour_absorption: Annotated[float, Check(0.0, 1.0)] = 0.5
    armour_wear: Annotated[float, Check(0.0, 100.0, low_open=True)] = 1.0
    armour_zones: Annotated[tuple[str, ...], Check(choices=HIT_ZONES)] = HIT_ZONES
    friendly_fire: bool = True
    teams: tuple[int, ...] | None = None
    auto_reload: bool = False
    max_rounds: Annotated[int, Check(1, 100_000)] = DEFAULT_CAPACITY
    respawn_delay_s: Annotated[float, Check(0.0, 3600.0)] | None = None

    def __post_init__(self):
        where = Where("CombatConfig")
        validate_fields(self, where)
        if self.start_armour > self.max_armour:
            where.bad("start_armour", f"in [0, max_armour={self.max_armour}]", self.start_armour)


@dataclass
class AgentCounters:
    """What one agent has done this episode, read by observations and metrics."""

    shots_fired: int = 0
    hits: int = 0
    kills: int = 0
    deaths: int = 0
    damage_dealt: float = 0.0
    damage_taken: float = 0.0
    friendly_hits: int = 0
    friendly_damage: float = 0.0
    friendly_kills: int = 0
    ammo_left: int = 0  # the selected weapon's rounds, magazine and reserve

    def as_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class Combat:
    """Weapons, health, armour, death and the score for every agent of a world.

    Args:
        world: the compiled world.
        config: scoring and body settings.
        seed: seeds the Generator behind spread, deflection and material variation; every
            episode starts from it again (``set_seed`` changes it for the next episode).
        weapons: the weapon table (default: the shipped ``assets/weapons.toml``).
    """

    def __init__(
        self,
        world: World,
        config: CombatConfig | None = None,
        *,
        seed: int = 0,
        weapons: Mapping[str, WeaponSpec] | None = None,
    ):
        self.world = world
        self.config = config = config or CombatConfig()
        self.weapon_table = dict(weapons if weapons is not None else default_weapons())
        for name in config.loadout:
            if name not in self.weapon_table:
                raise ValueError(
                    f"CombatConfig.loadout names unknown weapon '{name}'; "
                    f"known: {sorted(self.weapon_table)}"
                )
        self.weapon_specs = tuple(self.weapon_table[n] for n in config.loadout)
        self._by_index = {s.index: s for s in self.weapon_table.values()}
        n = len(world.agents)
        if config.teams is not None and len(config.teams) != n:
            raise ValueError(
                f"CombatConfig.teams must have one entry per agent ({n}), got {len(config.teams)}"
            )
        self.teams = np.array(config.teams if config.teams is not None else range(n), dtype=int)
        self._seed = int(seed)
        self.rng = np.random.default_rng(self._seed)
        self.ballistics = Ballistics(world, config.max_rounds)
        self.health = np.full(n, config.start_health)
        self.armour = np.full(n, config.start_armour)
        self.counters = [AgentCounters() for _ in range(n)]
        self.arsenal = [[WeaponState(s, world.tick_s) for s in self.weapon_specs] for _ in range(n)]
        self.selected = [0] * n
        self.death_tick = np.full(n, -1, dtype=np.int64)
        self.on_death: list[DeathCallback] = []
        self._clicked = np.zeros(n, dtype=bool)  # empty click heard this trigger pull
        m = world.model
        self._collider_bits = {
            g: (int(m.geom_contype[g]), int(m.geom_conaffinity[g]))
            for a in world.agents
            for g in a.collider_geoms
        }
        self._fovy = np.array([m.cam_fovy[a.camera_id] for a in world.agents], dtype=float)
        # What each body shows (hit zones, clothes, weapon): laid on the floor at its death, so
        # a killed body looks killed, and stood up again when it comes back.
        self._shown = world.shown_geoms()
        self._standing = [
            (m.geom_pos[g].copy(), m.geom_quat[g].copy(), m.geom_sameframe[g].copy())
            for g in self._shown
        ]
        self._lying = [False] * n
        self._zoomed = [False] * n  # whether each camera is set to its weapon's zoom now

    # --- scenario API -------------------------------------------------------------------------

    def set_seed(self, seed: int) -> None:
        """The seed of the next episode's Generator (takes effect at ``init_episode``)."""
        self._seed = int(seed)

    def weapon(self, agent: int) -> WeaponState:
        """The agent's selected weapon."""
        return self.arsenal[agent][self.selected[agent]]

    def select_weapon(self, agent: int, name: str) -> None:
        """Switches the agent to the loadout's weapon ``name``; a reload in progress is lost."""
        names = [s.name for s in self.weapon_specs]
        if name not in names:
            raise ValueError(f"weapon '{name}' is not in the loadout {names}")
        self.weapon(agent).interrupt()
        self.selected[agent] = names.index(name)
        self.counters[agent].ammo_left = self.weapon(agent).ammo_left

    def is_friendly(self, a: int, b: int) -> bool:
        return a != b and self.teams[a] == self.teams[b]

    def respawn(
        self, sim, agent: int, pos: Sequence[float] | None = None, yaw: float | None = None
    ) -> None:
        """Brings an agent back (default: at its spawn) with full health, armour and ammunition."""
        cfg, a = self.config, self.world.agents[agent]
        x, y, z = pos if pos is not None else a.spawn.pos
        yaw = a.spawn.yaw if yaw is None else yaw
        d = sim.data
        for joint, value in (
            ("x", x),
            ("y", y),
            ("z", z),
            ("yaw", yaw),
            ("crouch", 0.0),
            ("pitch", 0.0),
        ):
            d.qpos[a.qpos[joint]] = value
            d.qvel[a.dof[joint]] = 0.0
        d.ctrl[a.actuator["lift"]] = z
        sim.locomotion.place(agent, z)
        self._revive(agent)
        self.health[agent], self.armour[agent] = cfg.start_health, cfg.start_armour
        for w in self.arsenal[agent]:
            w.refill()
        self.selected[agent] = 0
        self.counters[agent].ammo_left = self.weapon(agent).ammo_left
        sim.alive[agent] = True
        self.death_tick[agent] = -1
        mujoco.mj_forward(sim.model, d)

    def kill(self, sim, agent: int, killer: int = -1) -> None:
        """Kills an agent outright (scenario rules: falls, out of bounds); credits ``killer``."""
        if sim.alive[agent]:
            self.health[agent] = 0.0
            self._die(sim, agent, killer, substep=0)

    # --- system hooks -------------------------------------------------------------------------

    def init_episode(self, sim) -> None:
        cfg = self.config
        # Separate streams for aim (spread) and for materials (deflection, resistance).
        aim_seed, material_seed = np.random.SeedSequence(self._seed).spawn(2)
        self.rng = np.random.default_rng(aim_seed)
        self.ballistics.reset(np.random.default_rng(material_seed))
        self.health[:] = cfg.start_health
        self.armour[:] = cfg.start_armour
        self.death_tick[:] = -1
        self._clicked[:] = False
        for i in range(len(self.world.agents)):
            self.counters[i] = AgentCounters()
            for w in self.arsenal[i]:
                w.refill()
            self.selected[i] = 0
            self.counters[i].ammo_left = self.weapon(i).ammo_left
            self._revive(i)

    def before_tick(self, sim) -> None:
        tick, kinematics_fresh = sim.tick, False
        alive = sim.alive.tolist()
        for i, a in enumerate(self.world.agents):
            if not alive[i]:
                continue
            cmd = sim.commands[i]
            w = self.arsenal[i][self.selected[i]]
            if w.reload_done_tick >= 0 and w.reload_due(tick):
                w.finish_reload()
                self._event(sim, "reload_end", i, a, w)
                self.counters[i].ammo_left = w.ammo_left
            if cmd is None:
                self._set_zoom(a, i, False)
                self._clicked[i] = False
                continue
            self._set_zoom(a, i, cmd.zoom)
            if cmd.reload and w.start_reload(tick):
                self._event(sim, "reload_start", i, a, w)
            if cmd.attack and not w.reloading:
                if w.magazine == 0:
                    # The hammer falls once per pull, when the next round would have been due.
                    if not self._clicked[i] and w.cycled(tick):
                        self._clicked[i] = True
                        self._event(sim, "empty_click", i, a, w)
                        if self.config.auto_reload and w.start_reload(tick):
                            self._event(sim, "reload_start", i, a, w)
                elif w.cycled(tick):
                    if not kinematics_fresh:
                        # After mj_step the positions lag qpos by one substep; bring them level.
                        mujoco.mj_kinematics(sim.model, sim.data)
                        kinematics_fresh = True
                    self._fire(sim, i, a, w, cmd.zoom)
                    self.counters[i].ammo_left = w.ammo_left
            elif not cmd.attack:
                self._clicked[i] = False

    def substeps_busy(self) -> bool:
        """Whether rounds are in flight (the substeps then need ``after_substep``)."""
        return self.ballistics.count > 0

    def after_substep(self, sim) -> None:
        b = self.ballistics
        if b.count == 0:
            return
        b.advance(sim.data, sim.model.opt.timestep, sim.substep)
        if b.impacts:
            for imp in b.impacts:
                self._impact_event(sim, imp)
            b.impacts.clear()
        if b.body_hits:
            for hit in b.body_hits:
                self._apply_hit(sim, hit)
            b.body_hits.clear()

    def after_tick(self, sim) -> None:
        self.ballistics.end_tick()
        delay = self.config.respawn_delay_s
        if delay is not None:
            due = ticks(delay)
            for i in np.flatnonzero(~sim.alive & (self.death_tick >= 0)):
                if sim.tick - self.death_tick[i] >= due:
                    self.respawn(sim, int(i))

    # --- internals ----------------------------------------------------------------------------

    def _set_zoom(self, a, i: int, zoomed: bool) -> None:
        if zoomed == self._zoomed[i]:  # plain lists: reading the model costs microseconds
            return
        self._zoomed[i] = zoomed
        fovy = self.weapon(i).spec.zoom_fovy_deg if zoomed else float(self._fovy[i])
        self.world.model.cam_fovy[a.camera_id] = fovy

    def _lay_down(self, sim, i: int, killer: int) -> None:
        """Lays agent ``i``'s body on the floor, fallen away from ``killer`` (backwards where
        there is none): each geom it shows turned a quarter about a horizontal axis through
        the feet, then raised by most of a limb's thickness so it lies on the floor, not in
        it. Only how it looks changes: a dead body has no colliders or hit zones."""
        m, d, a = self.world.model, sim.data, self.world.agents[i]
        # Upright first, as the body's idle joints go on to hold it: the laid geoms ride on the
        # upper body's crouch slide and the head's pitch hinge.
        for joint in ("crouch", "pitch"):
            d.qpos[a.qpos[joint]], d.qvel[a.dof[joint]] = 0.0, 0.0
        sim.locomotion.pitch_target[i] = 0.0
        mujoco.mj_kinematics(m, d)
        feet = np.array(self._agent_pos(sim, i))
        yaw = float(d.qpos[a.qpos["yaw"]]) + math.pi  # backwards
        if 0 <= killer != i:
            away = feet - np.array(self._agent_pos(sim, killer))
            if math.hypot(away[0], away[1]) > 1e-6:
                yaw = math.atan2(away[1], away[0])
        axis = np.array([-math.sin(yaw), math.cos(yaw), 0.0])  # turns +z onto the fall
        turn = np.zeros(4)
        mujoco.mju_axisAngle2Quat(turn, axis, math.pi / 2)
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, turn)
        rot = rot.reshape(3, 3)
        lift = np.array([0.0, 0.0, body.RADIUS_M * 0.6])
        c, s_ = math.cos(yaw), math.sin(yaw)
        flat = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])  # along the fall
        for g in self._shown[i]:
            b = m.geom_bodyid[g]
            body_rot = d.xmat[b].reshape(3, 3)
            pos = feet + rot @ (d.geom_xpos[g] - feet) + lift
            orientation = rot @ d.geom_xmat[g].reshape(3, 3)
            if pos[2] - feet[2] > DROPPED_ABOVE_M:  # the rifle, held out: dropped flat beside it
                pos[2], orientation = feet[2] + DROPPED_AT_M, flat
            m.geom_pos[g] = body_rot.T @ (pos - d.xpos[b])
            mujoco.mju_mat2Quat(m.geom_quat[g], (body_rot.T @ orientation).ravel())
        # A geom in its body's own frame (the head) is placed without reading its pose.
        m.geom_sameframe[self._shown[i]] = 0
        self._lying[i] = True

    def _stand_up(self, i: int) -> None:
        if self._lying[i]:
            pos, quat, same = self._standing[i]
            m, g = self.world.model, self._shown[i]
            m.geom_pos[g], m.geom_quat[g], m.geom_sameframe[g] = pos, quat, same
            self._lying[i] = False

    def _revive(self, i: int) -> None:
        m, a = self.world.model, self.world.agents[i]
        self._stand_up(i)
        for g in a.collider_geoms:
            m.geom_contype[g], m.geom_conaffinity[g] = self._collider_bits[g]
        self.ballistics.zone_enabled[i] = True
        self._set_zoom(a, i, False)

    def _fire(self, sim, i: int, a, w: WeaponState, zoomed: bool) -> None:
        d, spec, b = sim.data, w.spec, self.ballistics
        w.fire(sim.tick)
        self.counters[i].shots_fired += 1
        muzzle = d.site_xpos[a.muzzle_site_id].copy()
        sight = d.site_xmat[a.muzzle_site_id].reshape(3, 3)[:, 0].copy()
        eye = d.cam_xpos[a.camera_id].copy()
        # The sights are zeroed on whatever the sight line meets: the round leaves the muzzle
        # towards that point, so it lands where the crosshair is.
        reach, _ = b.first_hit(d, eye, sight * AIM_REACH_M, i)
        aim_range = reach * AIM_REACH_M if reach >= 0 else ZERO_RANGE_M
        blocked, _ = b.first_hit(d, eye, muzzle - eye, i)
        if aim_range < MIN_AIM_RANGE_M or 0.0 <= blocked <= 1.0:
            origin, direction = eye, sight
        else:
            origin = muzzle
            direction = eye + sight * aim_range - muzzle
            direction /= np.linalg.norm(direction)
        q, v = a.qpos, a.dof
        sigma = spread_deg(
            spec,
            speed_mps=math.hypot(d.qvel[v["x"]], d.qvel[v["y"]]),
            airborne=not sim.locomotion.grounded[i],
            yaw_rate_radps=float(d.qvel[v["yaw"]]),
            crouch_fraction=-float(d.qpos[q["crouch"]]) / body.CROUCH_DROP_M,
            zoomed=zoomed,
        )
        direction = perturb_direction(direction, math.radians(sigma), self.rng)
        body_vel = np.array([d.qvel[v["x"]], d.qvel[v["y"]], d.qvel[v["z"]]])
        b.spawn(
            origin,
            direction * spec.muzzle_velocity_mps + body_vel,
            shooter=i,
            weapon=spec.index,
            mass_kg=spec.bullet_mass_kg,
            drag_per_m=spec.drag_per_m,
            max_range_m=spec.max_range_m,
        )
        sim.events.add(
            Event(
                sim.tick,
                "shot",
                vec3(muzzle),
                source=i,
                weapon=spec.name,
                amount=spec.muzzle_energy_j,
            )
        )

    def _event(self, sim, kind: str, i: int, a, w: WeaponState) -> None:
        pos = sim.data.site_xpos[a.muzzle_site_id]
        sim.events.add(Event(sim.tick, kind, vec3(pos), source=i, weapon=w.spec.name))

    def _impact_event(self, sim, imp: Impact) -> None:
        mats = self.world.materials.materials
        sim.events.add(
            Event(
                sim.tick,
                "impact",
                imp.pos,
                source=imp.shooter,
                weapon=self._by_index[imp.weapon].name,
                material=mats[imp.material].name if imp.material >= 0 else "",
                amount=imp.energy_j,
                normal=imp.normal,
                substep=imp.substep,
            )
        )

    def _apply_hit(self, sim, hit: BodyHit) -> None:
        victim, shooter = hit.agent, hit.shooter
        if not sim.alive[victim]:
            return
        cfg, spec = self.config, self._by_index[hit.weapon]
        friendly = shooter >= 0 and self.is_friendly(shooter, victim)
        raw = spec.damage(hit.zone, hit.energy_j) if (cfg.friendly_fire or not friendly) else 0.0
        absorbed = 0.0
        if raw > 0 and self.armour[victim] > 0 and hit.zone in cfg.armour_zones:
            absorbed = min(raw * cfg.armour_absorption, self.armour[victim] / cfg.armour_wear)
            self.armour[victim] = max(0.0, self.armour[victim] - absorbed * cfg.armour_wear)
        dealt = float(min(self.health[victim], raw - absorbed))
        self.health[victim] -= dealt
        if shooter >= 0:
            c = self.counters[shooter]
            if friendly:
                c.friendly_hits += 1
                c.friendly_damage += dealt
            else:
                c.hits += 1
                c.damage_dealt += dealt
        self.counters[victim].damage_taken += dealt
        name = spec.name
        sim.events.add(
            Event(
                sim.tick,
                "hit",
                hit.pos,
                source=shooter,
                target=victim,
                weapon=name,
                amount=dealt,
                substep=hit.substep,
                zone=hit.zone,
            )
        )
        if dealt > 0:
            sim.events.add(
                Event(
                    sim.tick,
                    "hurt",
                    self._agent_pos(sim, victim),
                    source=shooter,
                    target=victim,
                    weapon=name,
                    amount=dealt,
                    substep=hit.substep,
                    zone=hit.zone,
                )
            )
        if self.health[victim] <= 0.0:
            self._die(sim, victim, shooter, hit.substep, weapon=name)

    def _die(self, sim, victim: int, killer: int, substep: int, weapon: str = "") -> None:
        m, a = self.world.model, self.world.agents[victim]
        self.health[victim] = 0.0
        sim.alive[victim] = False
        self.death_tick[victim] = sim.tick
        self.ballistics.zone_enabled[victim] = False
        for g in a.collider_geoms:
            m.geom_contype[g] = 0
            m.geom_conaffinity[g] = 0
        for w in self.arsenal[victim]:
            w.interrupt()
        self._lay_down(sim, victim, killer)
        self._set_zoom(a, victim, False)
        self._clicked[victim] = False
        self.counters[victim].deaths += 1
        pos = self._agent_pos(sim, victim)
        if killer >= 0:
            if self.is_friendly(killer, victim):
                self.counters[killer].friendly_kills += 1
            elif killer != victim:
                self.counters[killer].kills += 1
            sim.events.add(
                Event(
                    sim.tick,
                    "kill",
                    pos,
                    source=killer,
                    target=victim,
                    weapon=weapon,
                    substep=substep,
                )
            )
        sim.events.add(
            Event(
                sim.tick, "death", pos, source=killer, target=victim, weapon=weapon, substep=substep
            )
        )
        for callback in self.on_death:
            callback(sim, victim, killer)

    def _agent_pos(self, sim, i: int) -> tuple[float, float, float]:
        q = self.world.agents[i].qpos
        d = sim.data
        return (float(d.qpos[q["x"]]), float(d.qpos[q["y"]]), float(d.qpos[q["z"]]))
