"""The ViZDoom backend: a ViZDoom game behind hpsp's observation, action, reward and metrics
contract (DESIGN.md sections 4 and 6a), made by ``make_backend`` for world kind "vizdoom".

The first slot is the player (learned, or driven by an hpsp policy that reads observations);
every other slot is the engine's: a built-in bot in a deathmatch, a monster of the map otherwise.
What ViZDoom cannot say (which enemy sees whom, magazines, zoom) is documented in ``mapping`` and
filled the same way every step.
"""

from __future__ import annotations

import ctypes.util
import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from hpsp.platform.env import spaces
from hpsp.platform.env.backend import HOOK_EVENTS, StepResult
from hpsp.platform.env.features import FEATURE_INDEX, FEATURE_NAMES
from hpsp.platform.env.metrics import SlotRecord, slot_metrics
from hpsp.platform.env.policies import Policy, act_all, make_policy, policy_context
from hpsp.platform.env.rewards import AMMO_THRESHOLD, TERMS, Rewards
from hpsp.platform.env.scenario import Scenario
from hpsp.platform.timebase import TICK_HZ, audio_samples, step_s, ticks
from hpsp.platform.vizdoom import mapping
from hpsp.platform.vizdoom.params import BOT_POLICY, VizdoomParams
from hpsp.platform.world.params import from_kwargs

log = logging.getLogger(__name__)
_SILENCE_SAID = False  # the warning that ViZDoom is silent without OpenAL, said once a process

INSTALL_HINT = "pip install 'hpsp[vizdoom]'"
# The smallest 4:3 screen above 84 pixels, resized bilinearly: at these ratios (1.90 across,
# 1.43 down, both under 2) each observation pixel blends the source pixels around it and none is
# skipped, so it stays within 1.6 grey levels of INTER_AREA's box filter on average (nearest:
# 7.3; measured over deathmatch frames) at a sixth of its cost (42 against 265 us a frame).
SCREEN = "RES_160X120"
RESIZE = cv2.INTER_LINEAR
MAX_PLAYERS = 16  # ViZDoom's PLAYER1..16 variables
_STANCE, _CROUCH = spaces.ACTION_NAMES.index("stance"), 2
_K = FEATURE_INDEX
_V = mapping.VARIABLE_INDEX


def import_vizdoom(scenario: str = ""):
    """The vizdoom module, or ImportError saying what to install."""
    try:
        import vizdoom
    except ImportError as e:
        where = f"scenario '{scenario}' runs in ViZDoom" if scenario else "ViZDoom is needed"
        raise ImportError(f"{where}, which is not installed: {INSTALL_HINT}") from e
    return vizdoom


@dataclass
class Counters:
    """A slot's running counts, as ``metrics.slot_metrics`` reads them."""

    kills: int = 0
    deaths: int = 0
    shots_fired: int = 0
    hits: int = 0
    damage_dealt: float = 0.0
    damage_taken: float = 0.0


class VizdoomBackend:
    """Runs a ViZDoom scenario; implements ``hpsp.platform.env.backend.Backend``.

    Args:
        scenario: a loaded scenario of world kind "vizdoom".
        extra_observed: slots to observe besides the learned one; only the player can be.
        policies: a policy object for the player slot when it is not learned.
    """

    def __init__(
        self,
        scenario: Scenario,
        extra_observed: tuple[str, ...] = (),
        policies: Mapping[str, Policy] | None = None,
    ):
        vzd = import_vizdoom(scenario.name)
        self.scenario = s = scenario
        self.params: VizdoomParams = from_kwargs(VizdoomParams, None, **s.world_params)
        self.specs = s.slot_specs()
        self.slot_names = [n for n, _ in self.specs]
        self.index = {n: k for k, n in enumerate(self.slot_names)}
        self.teams = [spec.team for _, spec in self.specs]
        team_order = list(dict.fromkeys(self.teams))
        self.team_ids = [team_order.index(t) for t in self.teams]
        self.player, player_spec = self.specs[0]
        self._check_slots(player_spec)
        self.learned = [self.player] if player_spec.policy == "learned" else []
        obs = s.observation
        if obs.depth:
            raise ValueError(
                f"scenario '{s.name}': [observation] depth = true is not available in ViZDoom "
                "(its depth buffer is not in metres); set depth = false"
            )
        if obs.objective:
            raise ValueError(
                f"scenario '{s.name}': [observation] objective = true is not available in "
                "ViZDoom (its maps have no navigation graph); set objective = false"
            )
        for extra in extra_observed:
            if extra != self.player:
                raise ValueError(
                    f"ViZDoom renders and mixes audio only for the player slot "
                    f"'{self.player}', not '{extra}'"
                )
        self.observed = [self.player]
        self.step_s = step_s(s.frame_skip)
        self.audio_samples = audio_samples(obs.audio_rate, s.frame_skip)
        self.observation_space = spaces.observation_space(
            obs.width, obs.height, self.audio_samples, obs.depth
        )
        self.action_space = spaces.action_space()
        self.available = spaces.available_values(s.actions)  # the scenario's [actions]
        self.policy = None if self.learned else self._make_policy(player_spec, policies or {})
        self.policies = {} if self.policy is None else {self.player: self.policy}
        self.rewards = Rewards(s.rewards, self.teams, self.step_s, s.respawn)
        if set(self.rewards.weights) != set(TERMS):
            raise AssertionError("the ViZDoom backend computes every term of rewards.TERMS")
        self._hooks: dict[str, list[Callable[[VizdoomBackend], None]]] = {
            e: [] for e in HOOK_EVENTS
        }
        self.plan = None  # no hpsp plan: videos leave their map out
        self.bots = len(self.slot_names) - 1
        self.limit_tics = ticks(s.time_limit_s)
        self.respawn_tics = ticks(s.respawn_delay_s)
        self.episodes = 0
        self.seed: int | None = None
        self.done = True
        self.outcome = "running"
        self.steps = 0
        self.tics = 0
        self.last_action: np.ndarray | None = None  # the player's, for a video's HUD
        self._reset_counts()
        self.game = self._make_game(vzd)

    # --- making ---------------------------------------------------------------------------

    def _check_slots(self, player_spec) -> None:
        name = self.scenario.name
        if player_spec.count != 1 or player_spec.policy == BOT_POLICY:
            raise ValueError(
                f"scenario '{name}': the first slot is ViZDoom's player: one slot, learned or "
                f"an hpsp policy, not '{player_spec.policy}' x{player_spec.count}"
            )
        for slot, spec in self.specs[1:]:
            if spec.policy != BOT_POLICY:
                raise ValueError(
                    f"scenario '{name}': slot '{slot}' has policy '{spec.policy}', but only the "
                    f"first slot is ViZDoom's player; the others must be '{BOT_POLICY}'"
                )
        if len(self.specs) > MAX_PLAYERS:
            raise ValueError(
                f"scenario '{name}': {len(self.specs)} slots, ViZDoom has at most {MAX_PLAYERS}"
            )

    def _make_policy(self, spec, given: Mapping[str, Policy]) -> Policy:
        for slot in given:
            if slot != self.player:
                raise ValueError(
                    f"only the player slot '{self.player}' takes a policy object, not '{slot}'"
                )
        ctx = policy_context(self.scenario, self.player, observation_space=self.observation_space,
                             action_space=self.action_space)  # fmt: skip
        policy = given.get(self.player) or make_policy(spec.policy, ctx)
        if policy.reads != "observation" and spec.policy not in ("idle", "random"):
            raise ValueError(
                f"policy '{spec.policy}' reads hpsp's Perception (rays, navigation graph), "
                "which ViZDoom has not; give the player a policy that reads observations "
                "(ckpt:PATH, random, idle)"
            )
        return policy

    def _wad_path(self) -> str:
        import vizdoom

        wad = Path(self.params.wad)
        path = wad if wad.is_absolute() or wad.exists() else Path(vizdoom.scenarios_path) / wad
        if not path.is_file():
            raise ValueError(
                f"scenario '{self.scenario.name}': [world_params] wad '{self.params.wad}' is "
                f"neither a file nor one of vizdoom's scenarios in {vizdoom.scenarios_path}"
            )
        return str(path)

    def _make_game(self, vzd):
        p, obs = self.params, self.scenario.observation
        game = vzd.DoomGame()
        game.set_doom_scenario_path(self._wad_path())
        game.set_doom_map(p.map)
        game.set_doom_skill(p.skill)
        game.set_mode(vzd.Mode.PLAYER)
        game.set_window_visible(False)
        game.set_screen_resolution(getattr(vzd.ScreenResolution, SCREEN))
        game.set_screen_format(vzd.ScreenFormat.RGB24)
        game.set_render_hud(False)
        game.set_render_crosshair(False)
        game.set_episode_start_time(p.start_tics)
        game.set_episode_timeout(0)  # the backend counts tics: the last state stays readable
        game.set_available_buttons([getattr(vzd.Button, b) for b in mapping.BUTTONS])
        bot_frags = [f"PLAYER{k}_FRAGCOUNT" for k in range(2, 2 + self.bots)]
        variables = [*mapping.GAME_VARIABLES, *(bot_frags if p.deathmatch else [])]
        self._variables = [getattr(vzd.GameVariable, v) for v in variables]
        game.set_available_game_variables(self._variables)
        if obs.audio:
            global _SILENCE_SAID
            if ctypes.util.find_library("openal") is None and not _SILENCE_SAID:
                _SILENCE_SAID = True  # once a process
                log.warning(
                    "ViZDoom's audio needs OpenAL (libopenal.so.1, e.g. apt-get install "
                    "libopenal1): without it the audio observation is silent"
                )
            game.set_audio_buffer_enabled(True)
            game.set_audio_sampling_rate(getattr(vzd.SamplingRate, f"SR_{obs.audio_rate}"))
            game.set_audio_buffer_size(self.scenario.frame_skip)
        # OpenAL Soft 1.19's EFX filters assert on ZDoom's reverb: plain stereo only.
        args = ["+snd_efx 0", "+name hpsp", "+colorset 0"]
        if p.deathmatch:
            args += ["-host 1", "-deathmatch", "+sv_noexit 1", "+sv_noautoaim 1"]
        game.add_game_args(" ".join(args))
        game.init()
        return game

    def add_hook(self, event: str, fn: Callable[[Any], None]) -> None:
        """Calls ``fn(backend)`` at every ``event`` of ``HOOK_EVENTS``; "tick" hooks make the
        backend advance one tic at a time (the screen and variables of each tic readable)."""
        if event not in self._hooks:
            raise ValueError(f"unknown hook event '{event}'; events: {list(HOOK_EVENTS)}")
        self._hooks[event].append(fn)

    def _call_hooks(self, event: str) -> None:
        for fn in self._hooks[event]:
            fn(self)

    # --- episodes -------------------------------------------------------------------------

    def _reset_counts(self) -> None:
        n = len(self.slot_names)
        self.counters = [Counters() for _ in range(n)]
        self.records = [SlotRecord() for _ in range(n)]
        self.alive = True
        self._dead_tics = 0
        self._crouched = False
        self._vars = np.zeros(len(mapping.GAME_VARIABLES))
        self._bot_frags = np.zeros(self.bots)
        self.screen = np.zeros((120, 160, 3), np.uint8)
        self._audio = np.zeros((2, self.audio_samples), np.float32)

    def reset(self, seed: int | None = None, episode: int | None = None) -> dict[str, dict]:
        """Starts an episode (``episode`` only counts: ViZDoom's map is one layout)."""
        if episode is None:
            episode = self.episodes
        elif isinstance(episode, bool) or not isinstance(episode, int | np.integer) or episode < 0:
            raise ValueError(f"episode must be a non-negative integer, got {episode!r}")
        self.episodes = int(episode) + 1
        seed = int(np.random.SeedSequence().entropy % (2**31)) if seed is None else int(seed)
        self.seed = seed
        game = self.game
        game.set_seed(seed % 2**32)
        if self.params.deathmatch:  # last episode's bots gone before the player spawns
            game.send_game_command("removebots")
        game.new_episode()
        if self.params.deathmatch:
            for _ in range(self.bots):
                game.send_game_command("addbot")
        self._reset_counts()
        self.last_action = None
        self.tics = 0
        self.steps = 0
        self.outcome = "running"
        self.done = False
        self._read_state()
        if self.policy is not None:
            self.policy.reset(seed * 1000 + self.index[self.player])
        out = {self.player: self.observation(self.player)}
        self._call_hooks("episode_start")
        return out

    def _read_state(self) -> bool:
        """Reads the engine's state into the backend; False once the episode has finished (the
        map's own end: its last variables are still read, its last screen and sound kept)."""
        game = self.game
        state = None if game.is_episode_finished() else game.get_state()
        if state is None:
            values = np.array([game.get_game_variable(v) for v in self._variables])
        else:
            values = np.asarray(state.game_variables, dtype=np.float64)
        n = len(mapping.GAME_VARIABLES)
        self._vars, self._bot_frags = values[:n], values[n:]
        if state is None:
            return False
        self.screen = state.screen_buffer
        if state.audio_buffer is not None:
            self._audio = _audio(state.audio_buffer, self.audio_samples)
        return True

    def step(self, actions: Mapping[str, Any]) -> StepResult:
        """One agent step of ``frame_skip`` tics; ``actions`` holds one for the learned slot."""
        if self.seed is None:
            raise RuntimeError("step() before reset(): call reset() first")
        if self.done:
            raise RuntimeError("the episode is over: call reset() first")
        action = spaces.restricted(self._action(actions), self.available)  # [actions]
        self.last_action = action
        game, before = self.game, self._vars.copy()
        c = self.counters[0]
        kills0, deaths0, shots0, hits0 = c.kills, c.deaths, c.shots_fired, c.hits
        dealt0, taken0 = c.damage_dealt, c.damage_taken
        respawned = False
        if not self.alive and self.scenario.respawn and self._dead_tics >= self.respawn_tics:
            game.respawn_player()
            respawned, self.alive, self._dead_tics = True, True, 0
            self._read_state()
            before = self._vars.copy()
        # A dead player presses nothing (in Doom, a key press respawns).
        game.set_action(mapping.buttons_of(action) if self.alive else _NO_BUTTONS)
        self._crouched = self.alive and int(action[_STANCE]) == _CROUCH
        running = True
        frame_skip = self.scenario.frame_skip
        if self._hooks["tick"]:
            for _ in range(frame_skip):
                game.advance_action(1, True)
                self.tics += 1
                running = self._read_state()
                self._call_hooks("tick")
                if not running:
                    break
        else:
            game.advance_action(frame_skip, True)
            self.tics += frame_skip
            running = self._read_state()
        self.steps += 1
        died = self.alive and game.is_player_dead()
        if died:
            self.alive = False
        if not self.alive:
            self._dead_tics += frame_skip
        else:
            self.records[0].survived_s += self.step_s
        self._count(before, died, respawned)
        self._count_bots()
        outcome = self._outcome(running)
        terms = {
            "shots": float(c.shots_fired - shots0),
            "hits_taken": float(max(0.0, self._delta(before, "HITS_TAKEN"))),
            "advantage": 0.0,  # ViZDoom cannot say whether an enemy sees the player
            "ammo_low": float(self._ammo() < AMMO_THRESHOLD),
            "ammo_high": float(self._ammo() >= AMMO_THRESHOLD),
            "kill": float(c.kills - kills0),
            "death": float(c.deaths - deaths0),
            "damage_dealt": float(c.damage_dealt - dealt0),
            "damage_taken": float(c.damage_taken - taken0),
            "hit": float(c.hits - hits0),
            "room_cleared": 0.0,  # no rooms in a Doom map's plan
            "time": self.step_s,
            "success": float(outcome == "success"),
            "failure": float(outcome == "failure"),
            "timeout": float(outcome == "timeout"),
        }
        reward, info = self.rewards.weigh(terms)
        self.records[0].episode_return += reward
        info["events"] = []  # hpsp's events (shots, hits, sounds) have no ViZDoom source
        info["died"] = died
        info["respawned"] = respawned
        name = self.player
        terminated = outcome in ("success", "failure")
        truncated = outcome == "timeout"
        obs = self.observation(name)
        if outcome != "running":
            self.done = True
            self.outcome = outcome
            info["metrics"] = self.metrics(name)
        if self.policy is not None:
            self._notify(died, respawned)
        self._call_hooks("step")
        if self.done:
            self._call_hooks("episode_end")
        if not self.learned:
            return {}, {}, {}, {}, {}
        return {name: obs}, {name: reward}, {name: terminated}, {name: truncated}, {name: info}

    def _action(self, actions: Mapping[str, Any]) -> np.ndarray:
        for name in actions:
            if name not in self.learned:
                raise ValueError(f"'{name}' is not a learned slot; learned: {self.learned}")
        if self.learned:
            if self.player not in actions:
                raise ValueError(f"no action for learned slot '{self.player}'")
            return spaces.check_action(
                actions[self.player], self.action_space, f"action for slot '{self.player}'"
            )
        if not self.alive:
            return np.zeros(len(spaces.ACTION_SIZES), np.int64)
        (action,) = act_all([(self.policy, self.observation(self.player))])
        return spaces.check_action(
            action, self.action_space, f"action of policy for slot '{self.player}'"
        )

    def _notify(self, died: bool, respawned: bool) -> None:
        policy = self.policy
        if respawned and hasattr(policy, "on_respawn"):
            policy.on_respawn()
        if died and hasattr(policy, "on_death"):
            policy.on_death()
        if self.done and hasattr(policy, "on_episode_end"):
            policy.on_episode_end(self.metrics(self.player))

    def _delta(self, before: np.ndarray, variable: str) -> float:
        k = _V[variable]
        return float(self._vars[k] - before[k])

    def _ammo(self) -> float:
        return float(self._vars[_V["SELECTED_WEAPON_AMMO"]])

    def _count(self, before: np.ndarray, died: bool, respawned: bool) -> None:
        """The player's counters from the step's rises of ViZDoom's counters (a counter that
        restarts, at a respawn, counts from its new value)."""
        c = self.counters[0]

        def rise(variable: str) -> float:
            return max(0.0, self._delta(before, variable))

        c.kills += int(rise("KILLCOUNT") + rise("FRAGCOUNT"))
        c.hits += int(rise("HITCOUNT"))
        c.damage_dealt += rise("DAMAGECOUNT")
        c.damage_taken += rise("DAMAGE_TAKEN")
        c.deaths += int(died)
        same_weapon = self._delta(before, "SELECTED_WEAPON") == 0
        if same_weapon and not died and not respawned:
            c.shots_fired += int(max(0.0, -self._delta(before, "SELECTED_WEAPON_AMMO")))

    def _count_bots(self) -> None:
        if self.params.deathmatch:
            for k, frags in enumerate(self._bot_frags.tolist(), start=1):
                self.counters[k].kills = max(self.counters[k].kills, int(frags))
        else:  # the map's monsters, dead in slot order as the player kills them
            for k in range(1, len(self.slot_names)):
                self.counters[k].deaths = int(k <= self.counters[0].kills)

    def _outcome(self, running: bool) -> str:
        s = self.scenario
        kills = self.counters[0].kills
        if s.goal in ("clear", "targets") and self.bots and kills >= self.bots:
            return "success"
        if not self.alive and not s.respawn:
            return "failure"
        if self.tics >= self.limit_tics or not running:
            return "timeout"  # or the map ended itself: a truncation either way
        return "running"

    # --- what the player perceives ----------------------------------------------------------

    def time_left_s(self) -> float:
        return max(0.0, self.scenario.time_limit_s - self.tics / TICK_HZ)

    def features(self, i: int = 0) -> np.ndarray:
        """The player's features in ``features.FEATURES`` order and units (``mapping``)."""
        if i != 0:
            raise ValueError(f"ViZDoom reads features only for the player slot '{self.player}'")
        f = np.zeros(len(FEATURE_NAMES), np.float64)
        f[mapping.DIRECT_FEATURES] = self._vars[mapping.DIRECT_SOURCES] * mapping.DIRECT_FACTORS
        c = self.counters[0]
        f[_K["yaw"]] = mapping.wrap_angle(f[_K["yaw"]])
        f[_K["kills"]], f[_K["hits"]], f[_K["deaths"]] = c.kills, c.hits, c.deaths
        f[_K["magazine"]] = f[_K["ammo"]]
        f[_K["crouched"]] = float(self._crouched)
        f[_K["time_left_s"]] = self.time_left_s()
        return f.astype(np.float32)

    def observation(self, slot: str) -> dict[str, np.ndarray]:
        if slot != self.player:
            raise ValueError(f"ViZDoom observes only the player slot '{self.player}', not '{slot}'")
        o = self.scenario.observation
        if o.render:
            rgb = cv2.resize(self.screen, (o.width, o.height), interpolation=RESIZE)
        else:
            rgb = np.zeros((o.height, o.width, 3), np.uint8)
        audio = self._audio if o.audio else np.zeros((2, self.audio_samples), np.float32)
        return {"audio": audio.copy(), "features": self.features(0),
                "objective": spaces.NO_ROOM_LEFT.copy(), "rgb": rgb}  # fmt: skip

    def position(self, slot: str | int) -> tuple[float, float, float]:
        """The player's feet, metres (ViZDoom says where only the player is)."""
        if slot not in (0, self.player):
            raise ValueError(f"ViZDoom tracks only the player slot '{self.player}'")
        f = self.features(0)
        return float(f[_K["pos_x"]]), float(f[_K["pos_y"]]), float(f[_K["pos_z"]])

    def render_view(self, width: int = 320, height: int = 240, slot: str | None = None):
        """The player's own screen at ``width`` x ``height``: ViZDoom has no third-person view."""
        slot = slot or self.player
        if slot not in self.index:
            raise ValueError(f"unknown slot '{slot}'; slots: {self.slot_names}")
        if slot != self.player:
            raise ValueError(f"ViZDoom renders only the player slot '{self.player}'")
        return cv2.resize(self.screen, (width, height), interpolation=cv2.INTER_LINEAR)

    def metrics(self, slot: str) -> dict[str, Any]:
        """``metrics.slot_metrics`` of a slot. The engine's slots have only what ViZDoom says of
        them: a bot's frags as kills, a monster's death; the rest of theirs is 0."""
        k = self.index[slot]
        c = self.counters[k]
        alive = self.alive if k == 0 else (self.params.deathmatch or c.deaths == 0)
        if k == 0:
            left = self.bots if self.params.deathmatch else max(0, self.bots - c.kills)
        else:
            left = int(self.alive)
        time_s = self.tics / TICK_HZ
        return slot_metrics(self.outcome, c, self.records[k], alive, time_s, 0, 0, left)

    def close(self) -> None:
        self.game.close()


_NO_BUTTONS = [0.0] * len(mapping.BUTTONS)


def _audio(buffer: np.ndarray, samples: int) -> np.ndarray:
    """ViZDoom's (N, 2) int16 buffer as hpsp's (2, samples) float32 in [-1, 1]."""
    out = np.zeros((2, samples), np.float32)
    n = min(samples, buffer.shape[0])
    out[:, samples - n :] = buffer[-n:].T / 32768.0
    return out
