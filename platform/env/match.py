"""The match: the MuJoCo backend's lockstep loop over every slot of a scenario.

Its parts each live in a module of their own: slots, spawns and respawns (``slots``), rooms
(``rooms``), rewards (``rewards``), the bodies' state read once per state (``snapshot``),
observations (``observations``, with the feature table in ``features``) and metrics
(``metrics``). The loop here builds a layout, asks the policies, steps the simulation, and hands
out what each learned slot gets.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from hpsp.platform.env import spaces
from hpsp.platform.env.backend import HOOK_EVENTS, StepResult
from hpsp.platform.env.commands import action_to_command
from hpsp.platform.env.metrics import SlotRecord, slot_metrics
from hpsp.platform.env.observations import Observer
from hpsp.platform.env.perception import Perception
from hpsp.platform.env.policies import Policy, act_all, make_policy, policy_context
from hpsp.platform.env.rewards import Rewards
from hpsp.platform.env.rooms import RoomTracker
from hpsp.platform.env.scenario import Scenario
from hpsp.platform.env.slots import Slots, fall_out_z, in_pool
from hpsp.platform.env.snapshot import Snapshots
from hpsp.platform.sim.acoustics import Acoustics
from hpsp.platform.sim.combat import Combat, CombatConfig
from hpsp.platform.sim.footsteps import Footsteps
from hpsp.platform.sim.hearing import Hearing
from hpsp.platform.sim.sight import Sight
from hpsp.platform.sim.simulation import Simulation
from hpsp.platform.sim.sounds import shared_bank
from hpsp.platform.timebase import audio_samples, step_s
from hpsp.platform.world import GENERATORS
from hpsp.platform.world.compile import World, compile_plan
from hpsp.platform.world.plan import Plan

log = logging.getLogger(__name__)

BLOWUP_WARNINGS = ("mjWARN_BADQACC", "mjWARN_BADQVEL", "mjWARN_BADQPOS")
LEFT_WORLD = "left the world (walked off its edge)"


class Match:
    """Runs a scenario: builds its world, places its slots, steps them all together.

    Learned slots are driven through ``step(actions)``; every other slot by its policy. Each
    agent step is ``scenario.frame_skip`` ticks of 1/35 s. Implements ``backend.Backend``.

    Args:
        scenario: the loaded scenario.
        extra_observed: slots to render and mix audio for besides the learned ones (a recorder
            following a scripted slot).
        policies: policy objects for some non-learned slots, instead of the ones their names in
            the scenario would make.
    """

    def __init__(
        self,
        scenario: Scenario,
        extra_observed: tuple[str, ...] = (),
        policies: Mapping[str, Policy] | None = None,
    ):
        self.scenario = s = scenario
        self.slots = slots = Slots(scenario)
        self.specs = slots.specs
        self.slot_names = slots.names
        self.index = slots.index
        self.teams = slots.teams
        self.team_ids = slots.team_ids
        self.learned = slots.learned
        obs = s.observation
        self.step_s = step_s(s.frame_skip)
        self.audio_samples = audio_samples(obs.audio_rate, s.frame_skip)
        self.observation_space = spaces.observation_space(
            obs.width, obs.height, self.audio_samples, obs.depth
        )
        self.action_space = spaces.action_space()
        self.available = spaces.available_values(s.actions)  # the scenario's [actions]
        self.policies = self._make_policies(dict(policies or {}))
        for extra in extra_observed:
            if extra not in self.index:
                raise ValueError(f"unknown slot '{extra}'; slots: {self.slot_names}")
        self.observed = [
            n
            for n in self.slot_names
            if n in self.learned
            or n in extra_observed
            or (n in self.policies and self.policies[n].reads == "observation")
        ]
        self._lifecycle = {
            event: [(self.index[n], p) for n, p in self.policies.items() if hasattr(p, event)]
            for event in ("on_death", "on_respawn", "on_episode_end")
        }
        self.rewards = Rewards(s.rewards, self.teams, self.step_s, s.respawn)
        self._hooks: dict[str, list[Callable[[Match], None]]] = {e: [] for e in HOOK_EVENTS}
        self.episodes = 0  # the index of the next episode when reset() is given none
        self.blowups = 0
        self.seed: int | None = None
        self.rng = np.random.default_rng(0)
        self.records = [SlotRecord() for _ in self.slot_names]
        self.outcome = "running"
        self.steps = 0
        self.done = True
        self._alive: list[bool] = []
        self.layout_seed: int | None = None
        self._bank = None  # synthesised sounds survive a new layout
        self._build(slots.layout_seed(0))

    def _make_policies(self, given: dict[str, Policy]) -> dict[str, Policy]:
        for name, policy in given.items():
            if name not in self.index:
                raise ValueError(f"unknown slot '{name}' for a policy; slots: {self.slot_names}")
            if name in self.learned:
                raise ValueError(f"slot '{name}' is learned: it is driven through step()")
            if not isinstance(policy, Policy):
                raise ValueError(f"the policy for slot '{name}' does not follow the protocol")
        out = {}
        for name, spec in self.specs:
            if spec.policy == "learned":
                continue
            ctx = policy_context(self.scenario, name, observation_space=self.observation_space,
                                 action_space=self.action_space)  # fmt: skip
            out[name] = given[name] if name in given else make_policy(spec.policy, ctx)
        return out

    def add_hook(self, event: str, fn: Callable[[Match], None]) -> None:
        """Calls ``fn(match)`` at every ``event``: "episode_start" (after reset), "tick" (after
        every tick, respawns done), "step" (after every agent step) or "episode_end". Hooks stay
        attached when a new layout is built."""
        if event not in self._hooks:
            raise ValueError(f"unknown hook event '{event}'; events: {list(HOOK_EVENTS)}")
        self._hooks[event].append(fn)

    # --- building -----------------------------------------------------------------------------

    def _build(self, layout_seed: int) -> None:
        """Builds the world of one layout and every system that runs in it."""
        s = self.scenario
        if self.layout_seed is not None:
            self.observer.close()
        plan = GENERATORS[s.world](layout_seed, **s.world_params)
        agents = self.slots.agent_specs(plan, np.random.default_rng(layout_seed))
        self.world: World = compile_plan(plan, agents)
        self.plan: Plan = plan
        world = self.world
        self.combat = Combat(
            world,
            CombatConfig(
                loadout=s.weapons, friendly_fire=s.friendly_fire, teams=tuple(self.team_ids)
            ),
        )
        self.footsteps = Footsteps(world)
        # Everybody hears (FSM perception); only observed slots get mixed audio.
        mixed = [self.index[n] for n in self.observed] if s.observation.audio else []
        self.acoustics = Acoustics(
            world,
            s.observation.audio_rate,
            s.frame_skip,
            seed=layout_seed,
            listeners=range(len(agents)),
            mixed=mixed,
            reverb=s.observation.reverb,
            bank=self._bank or shared_bank(s.observation.audio_rate, layout_seed),
        )
        self._bank = self.acoustics.bank
        self.hearing = Hearing(self.acoustics)
        # Steps hand their events on (rewards, info): no episode-long history to grow.
        self.sim = Simulation(
            world, [self.combat, self.footsteps, self.acoustics, self.hearing], keep_history=False
        )
        self.sight = Sight(
            world, s.observation.width / s.observation.height, self.acoustics.occluders
        )
        self.snapshots = Snapshots(
            world, self.sim, self.sight, self.hearing, self.combat, self.teams, s.time_limit_s
        )
        self.rooms = RoomTracker(plan, self.teams, self.slots.first_team)
        self.observer = Observer(
            world,
            self.sim,
            self.combat,
            self.acoustics,
            self.snapshots,
            s.observation,
            self.audio_samples,
            self.rooms,
        )
        self._respawn_pool = [p for p in plan.spawns if in_pool(p, "any")]
        self._z_adr = self.snapshots.xyz_adr[:, 2]
        self._fall_out_z = fall_out_z(plan)
        self.layout_seed = layout_seed

    # --- episodes -----------------------------------------------------------------------------

    def reset(self, seed: int | None = None, episode: int | None = None) -> dict[str, dict]:
        """Starts an episode; returns the observations of the observed slots.

        Args:
            seed: the episode's seed (spawns, policies, spread); None draws one.
            episode: the episode's index in a series, which alone picks the layout
                (``regenerate_every``); None continues this match's own count.
        """
        if episode is None:
            episode = self.episodes
        elif isinstance(episode, bool) or not isinstance(episode, int | np.integer) or episode < 0:
            raise ValueError(f"episode must be a non-negative integer, got {episode!r}")
        layout = self.slots.layout_seed(int(episode))
        if layout != self.layout_seed:
            self._build(layout)
        self.episodes = int(episode) + 1
        seed = int(np.random.SeedSequence().entropy % (2**31)) if seed is None else int(seed)
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.combat.set_seed(seed)
        self.hearing.seed = seed + 1
        self.sim.reset()
        for i, (pos, yaw) in enumerate(self.slots.placements(self.plan, self.rng)):
            self.slots.spawn(self.combat, self.sim, i, pos, yaw)
        for k, (name, policy) in enumerate(self.policies.items()):
            policy.reset(seed * 1000 + k + self.index[name])
        self.records = [SlotRecord() for _ in self.slot_names]
        self.rooms.reset()
        if self.observer.objective is not None:
            self.observer.objective.reset()
        self.outcome = "running"
        self.snapshots.invalidate()
        self.steps = 0
        self.done = False
        self._alive = self.sim.alive.tolist()
        self.rooms.update(self.snapshots.feet(), self._alive)
        out = {n: self.observation(n) for n in self.observed}
        self._call_hooks("episode_start")
        return out

    def step(self, actions: Mapping[str, Any]) -> StepResult:
        """One agent step for every slot. ``actions`` holds one action per learned slot.

        Returns dicts keyed by learned slot: observations, rewards, terminated, truncated,
        infos. Raises ValueError before anything moves when an action is missing or invalid.
        """
        if self.seed is None:
            raise RuntimeError("step() before reset(): call reset() first")
        if self.done:
            raise RuntimeError("the episode is over: call reset() first")
        commands = self._commands(self._checked(actions))
        scored = [self.index[n] for n in self.observed]  # learned slots and observing policies
        self.rewards.before_step(self.combat, scored)
        events, respawned = [], []
        sim = self.sim
        for _ in range(self.scenario.frame_skip):
            sim.step(commands)
            events += sim.events.tick_events
            respawned += self.slots.respawn_due(self.combat, sim, self._respawn_pool, self.rng)
            self._call_hooks("tick")
        left = self._remove_fallen(events)
        self.steps += 1
        alive = sim.alive.tolist()
        for i, living in enumerate(alive):
            if living:
                self.records[i].survived_s += self.step_s
        # Deaths of the step's ticks, and any since the last step (a scenario's own kill).
        died = sorted(
            {e.target for e in events if e.kind == "death"}
            | {i for i, (was, now) in enumerate(zip(self._alive, alive, strict=True)) if was > now}
        )
        self._alive = alive
        self._notify("on_death", died)
        self._notify("on_respawn", respawned)
        newly_cleared = self.rooms.update(self.snapshots.feet(), alive)
        blowup = self._blowup()
        outcome = self._outcome(blowup)
        obs, rewards, terminated, truncated, infos = {}, {}, {}, {}, {}

        def weighed(i: int) -> tuple[float, dict]:
            """Slot ``i``'s reward this step, kept in its episode's return, and the terms."""
            cleared = newly_cleared if self.teams[i] == self.rooms.clearing_team else 0
            terms = self.rewards.terms(
                i, events, self.combat, alive[i], self.positive_advantage(i), cleared, outcome
            )
            reward, info = self.rewards.weigh(terms)
            self.records[i].episode_return += reward
            return reward, info

        for name in self.observed:  # a policy that reads observations: its return is kept too
            if name not in self.learned:
                weighed(self.index[name])
        for name in self.learned:
            i = self.index[name]
            rewards[name], info = weighed(i)
            info["events"] = [e for e in events if i in (e.source, e.target)]
            info["died"] = i in died
            info["respawned"] = i in respawned
            if i in left:
                info["death_cause"] = LEFT_WORLD
            dead_for_good = not alive[i] and not self.scenario.respawn
            terminated[name] = outcome in ("success", "failure") or dead_for_good
            truncated[name] = outcome in ("timeout", "blowup") and not terminated[name]
            if blowup:
                info["blowup"] = blowup
            obs[name] = self.observation(name)
            infos[name] = info
        if outcome != "running":
            self.done = True
            self.outcome = outcome
            for name in self.learned:
                infos[name]["metrics"] = self.metrics(name)
            for i, policy in self._lifecycle["on_episode_end"]:
                policy.on_episode_end(self.metrics(self.slot_names[i]))
        self._call_hooks("step")
        if self.done:
            self._call_hooks("episode_end")
        return obs, rewards, terminated, truncated, infos

    def _checked(self, actions: Mapping[str, Any]) -> dict[str, np.ndarray]:
        checked = {}
        for name in self.learned:
            if name not in actions:
                raise ValueError(f"no action for learned slot '{name}'")
            checked[name] = spaces.check_action(
                actions[name], self.action_space, f"action for slot '{name}'"
            )
        for name in actions:
            if name not in self.learned:
                raise ValueError(f"'{name}' is not a learned slot; learned: {self.learned}")
        return checked

    def _commands(self, checked: dict[str, np.ndarray]) -> tuple:
        """One command per body: learned slots' actions, then the policies', asked together."""
        alive = self.sim.alive.tolist()
        actions: list[Any] = [None] * len(self.slot_names)
        requests, asked = [], []
        for i, name in enumerate(self.slot_names):
            if not alive[i]:
                continue
            if name in checked:
                actions[i] = checked[name]
                continue
            policy = self.policies[name]
            seen = self.perception(name) if policy.reads == "perception" else self.observation(name)
            requests.append((policy, seen))
            asked.append(i)
        for i, action in zip(asked, act_all(requests), strict=True):
            actions[i] = spaces.check_action(
                action, self.action_space, f"action of policy for slot '{self.slot_names[i]}'"
            )
        return tuple(
            None if a is None else action_to_command(spaces.restricted(a, self.available))
            for a in actions
        )

    def _remove_fallen(self, events: list) -> list[int]:
        """Kills the bodies that have walked off the world's edge (they would fall for ever),
        adding their deaths to the step's ``events``; checked once a step, as a fall to the
        removal depth takes a second."""
        sim = self.sim
        z = sim.data.qpos[self._z_adr].tolist()
        if min(z) >= self._fall_out_z:
            return []
        alive = sim.alive.tolist()
        fallen = [i for i, zi in enumerate(z) if zi < self._fall_out_z and alive[i]]
        before = len(sim.events.tick_events)
        for i in fallen:
            self.records[i].left_world += 1
            self.combat.kill(sim, i)
            log.info("%s %s at tick %d", self.slot_names[i], LEFT_WORLD, sim.tick)
        events += sim.events.tick_events[before:]
        return fallen

    def _notify(self, event: str, agents: list[int]) -> None:
        if agents:
            for i, policy in self._lifecycle[event]:
                if i in agents:
                    getattr(policy, event)()

    def _call_hooks(self, event: str) -> None:
        for fn in self._hooks[event]:
            fn(self)

    def _blowup(self) -> str:
        warnings = self.sim.new_warnings()
        bad = [w for w in BLOWUP_WARNINGS if w in warnings]
        if not np.isfinite(self.sim.data.qpos).all():
            bad.append("non-finite state")
        if bad:
            self.blowups += 1
            log.warning(
                "physics blow-up in %s at tick %d (%s); %d so far",
                self.scenario.name,
                self.sim.tick,
                ", ".join(bad),
                self.blowups,
            )
            return ", ".join(bad)
        return ""

    def _outcome(self, blowup: str) -> str:
        if blowup:
            return "blowup"
        s = self.scenario
        first = self.index[self.learned[0]] if self.learned else 0
        if s.goal in ("clear", "targets"):
            enemies = self.slots.enemies(first)
            if enemies and not self.sim.alive[enemies].any():
                return "success"
            if not s.respawn and not self.sim.alive[self.slots.team_of(first)].any():
                return "failure"
        if self.sim.time_s >= s.time_limit_s - 1e-9:
            return "timeout"
        return "running"

    # --- what slots perceive ------------------------------------------------------------------

    def time_left_s(self) -> float:
        return self.snapshots.time_left_s()

    def positive_advantage(self, i: int) -> bool:
        """Agent ``i`` sees an enemy that does not see it."""
        return self.snapshots.positive_advantage(i, self.slots.enemies(i))

    def visibility(self) -> np.ndarray:
        """Who sees whom now ((n, n) aim index or -1)."""
        return self.snapshots.visibility()

    def position(self, slot: str | int) -> tuple[float, float, float]:
        """Feet of a slot (a name or an index), metres."""
        i = self.index[slot] if isinstance(slot, str) else slot
        return self.snapshots.frame().pos[i]

    def features(self, i: int) -> np.ndarray:
        return self.observer.features(i)

    def observation(self, slot: str) -> dict[str, np.ndarray]:
        return self.observer.observation(self.index[slot])

    def perception(self, slot: str) -> Perception:
        return self.snapshots.perception(
            slot, self.index[slot], self.plan, self.scenario.frame_skip
        )

    def render_view(self, width: int = 320, height: int = 240, slot: str | None = None):
        """A third-person view behind ``slot`` (default: the first learned slot)."""
        slot = slot or (self.learned[0] if self.learned else self.slot_names[0])
        if slot not in self.index:
            raise ValueError(f"unknown slot '{slot}'; slots: {self.slot_names}")
        return self.observer.render_view(self.index[slot], width, height)

    def metrics(self, slot: str) -> dict[str, Any]:
        i = self.index[slot]
        return slot_metrics(
            self.outcome,
            self.combat.counters[i],
            self.records[i],
            bool(self.sim.alive[i]),
            self.sim.time_s,
            self.rooms.cleared_by(self.teams[i]),
            self.rooms.total,
            int(sum(self.sim.alive[j] for j in self.slots.enemies(i))),
        )

    def close(self) -> None:
        self.observer.close()
