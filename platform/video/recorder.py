"""The recorder: films a followed slot of a Match from its hooks into an MP4 with its sound."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import TYPE_CHECKING

from hpsp.platform.env.commands import action_to_command
from hpsp.platform.env.features import FEATURE_INDEX
from hpsp.platform.sim.rendering import PRETTY, Camera, RenderProfile, overview_camera
from hpsp.platform.timebase import TICK_HZ
from hpsp.platform.video import FRAME_SIZE
from hpsp.platform.video.compose import HudState, compose, describe_command, hud_panel, layout
from hpsp.platform.video.encode import Mp4Writer
from hpsp.platform.video.topdown import MapView, floor_of

if TYPE_CHECKING:
    from hpsp.platform.env.match import Match

# Behind and above the followed body: nearer than Match.render_view's 4 m, so that in a 2 m
# corridor the camera stays under the ceiling and less often behind a wall.
CHASE_DISTANCE_M = 2.5
CHASE_ELEVATION_DEG = -25.0
CHASE_LOOK_HEIGHT_M = 1.2  # above the feet: about the chest


@dataclass(frozen=True)
class VideoSettings:
    """How a video is made.

    Attributes:
        width, height: frame size, even, at least 240 x 136 (panels of at least 8 pixels).
        agent_rate: one frame per agent step (35 / frame_skip fps) instead of one per tick.
        profile: the render profile of both cameras.
    """

    width: int = FRAME_SIZE[0]
    height: int = FRAME_SIZE[1]
    agent_rate: bool = False
    profile: RenderProfile = PRETTY

    def __post_init__(self):
        for name, value, low in (("width", self.width, 240), ("height", self.height, 136)):
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"{name} must be an even integer in [{low}, 3840], got {value!r}")
            if not low <= value <= 3840 or value % 2:
                raise ValueError(f"{name} must be an even integer in [{low}, 3840], got {value!r}")


@dataclass
class Timings:
    """CPU seconds of this process (its GL threads included) in each part of recording, summed
    over the recorded frames: CPU time, as wall time on a shared machine counts the others."""

    render_s: float = 0.0
    compose_s: float = 0.0
    encode_s: float = 0.0
    frames: int = 0


class Recorder:
    """Films slot ``follow`` of a match: first person, chase camera, map and HUD each frame, and
    exactly the audio that slot hears, into an MP4 per armed episode.

    Attached to the match's hooks once (they survive new layouts); it records only the episodes
    it is armed for (``arm(path)`` before ``reset``). The followed slot's audio must be mixed:
    make the match with ``extra_observed=(follow,)`` and the scenario's audio on.

    A backend without a plan (ViZDoom) is filmed through the backend contract alone: its own
    view (``render_view``), the observation's audio and features, its metrics; the map and the
    chase camera, which need hpsp's world, are left out.

    Args:
        match: the running match.
        follow: the slot to follow.
        settings: frame size, frame rate and render profile.
    """

    def __init__(self, match: Match, follow: str, settings: VideoSettings | None = None):
        if follow not in match.index:
            raise ValueError(f"unknown slot '{follow}' to follow; slots: {match.slot_names}")
        if not match.scenario.observation.audio or follow not in match.observed:
            raise ValueError(
                f"the audio of slot '{follow}' is not mixed: make the Match with "
                f"extra_observed=('{follow}',) and the scenario's [observation] audio on"
            )
        self.match = match
        self.follow = follow
        self.own_view = getattr(match, "plan", None) is None  # no hpsp world to film
        self.agent = match.index[follow]
        self.settings = settings or VideoSettings()
        self.layout = layout(self.settings.width, self.settings.height)
        skip = match.scenario.frame_skip
        self.fps = Fraction(TICK_HZ, skip) if self.settings.agent_rate else Fraction(TICK_HZ)
        self.timings = Timings()
        self.on_frame: Callable[[], None] | None = None  # called after each frame (progress)
        self._armed: Path | None = None
        self._writer: Mp4Writer | None = None
        self._world = None
        self._cams: tuple[Camera, Camera] | None = None
        self._map: MapView | None = None
        for event, fn in (
            ("episode_start", self._episode_start),
            ("tick", self._tick),
            ("step", self._step),
            ("episode_end", self._episode_end),
        ):
            match.add_hook(event, fn)

    def arm(self, path: Path) -> None:
        """Records the next episode (from the next ``reset``) into ``path``."""
        self._armed = Path(path)

    @property
    def recording(self) -> bool:
        return self._writer is not None

    def abort(self) -> None:
        """Drops the episode being recorded: nothing appears at its path."""
        if self._writer is not None:
            self._writer.abort()
            self._writer = None

    def close(self) -> None:
        self.abort()
        if self._cams is not None:
            for cam in self._cams:
                cam.close()
            self._cams = None

    # --- hooks --------------------------------------------------------------------------------

    def _episode_start(self, match) -> None:
        self.abort()  # an episode cut short by a reset is not a video
        if self._armed is None:
            return
        if not self.own_view and match.world is not self._world:
            self._new_world(match)
        if self._map is not None:
            self._map.reset()
        self._writer = Mp4Writer(
            self._armed,
            self.settings.width,
            self.settings.height,
            self.fps,
            match.scenario.observation.audio_rate,
        )
        self._armed = None

    def _new_world(self, match) -> None:
        if self._cams is not None:
            for cam in self._cams:
                cam.close()
        lay, profile = self.layout, self.settings.profile
        fp, chase = lay.first_person, lay.chase
        self._cams = (
            Camera(match.world, fp.w, fp.h, profile),
            Camera(match.world, chase.w, chase.h, profile),
        )
        self._map = MapView(match.world, lay.map.w, lay.map.h, match.team_ids)
        self._world = match.world

    def _tick(self, match) -> None:
        if self._writer is None:
            return
        if self._map is not None:
            sim = match.sim
            self._map.observe(sim.tick, match.snapshots.feet(), sim.alive, sim.events.tick_events)
        if not self.settings.agent_rate:
            self._frame(match)

    def _step(self, match) -> None:
        if self._writer is None:
            return
        if self.settings.agent_rate:
            self._frame(match)
        if self.own_view:
            self._writer.add_audio(match.observation(self.follow)["audio"])
        else:
            self._writer.add_audio(match.acoustics.audio(self.agent))

    def _episode_end(self, match) -> None:
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close()

    # --- one frame ----------------------------------------------------------------------------

    def _frame(self, match) -> None:
        if self.own_view:
            self._own_frame(match)
            return
        t0 = time.process_time()
        sim, i = match.sim, self.agent
        data = sim.data
        fp_cam, chase_cam = self._cams
        first_person = fp_cam.first_person(data, i)
        x, y, z = (float(v) for v in match.snapshots.feet()[i])
        yaw_adr = [a.qpos["yaw"] for a in match.world.agents]
        yaws = data.qpos[yaw_adr]
        cam = overview_camera(
            match.world,
            lookat=(x, y, z + CHASE_LOOK_HEIGHT_M),
            distance=CHASE_DISTANCE_M,
            azimuth=math.degrees(float(yaws[i])) + 180.0,
            elevation=CHASE_ELEVATION_DEG,
        )
        chase = chase_cam.view(data, cam)
        t1 = time.process_time()
        feet = match.snapshots.feet()
        map_panel = self._map.draw(
            floor_of(match.plan, z), data.qpos, feet, yaws, sim.alive, followed=i
        )
        hud = hud_panel(self._hud_state(match), self.layout.hud.w, self.layout.hud.h)
        title = f"{match.scenario.name}  seed {match.seed}  following {self.follow}"
        frame = compose(self.layout, first_person, chase, map_panel, hud, title)
        self._add(frame, t0, t1)

    def _own_frame(self, match) -> None:
        """A frame of a backend without a plan: its own view and the HUD."""
        t0 = time.process_time()
        fp = self.layout.first_person
        first_person = match.render_view(fp.w, fp.h, self.follow)
        t1 = time.process_time()
        hud = hud_panel(self._own_hud_state(match), self.layout.hud.w, self.layout.hud.h)
        title = f"{match.scenario.name}  seed {match.seed}  following {self.follow}"
        self._add(compose(self.layout, first_person, None, None, hud, title), t0, t1)

    def _add(self, frame, t0: float, t1: float) -> None:
        t2 = time.process_time()
        self._writer.add_frame(frame)
        t3 = time.process_time()
        tm = self.timings
        tm.render_s += t1 - t0
        tm.compose_s += t2 - t1
        tm.encode_s += t3 - t2
        tm.frames += 1
        if self.on_frame is not None:
            self.on_frame()

    def _own_hud_state(self, match) -> HudState:
        """The HUD from the observation contract: features and metrics."""
        name = self.follow
        f = match.observation(name)["features"]
        m = match.metrics(name)
        spec = dict(match.specs)[name]
        action = getattr(match, "last_action", None)
        command = None if action is None else action_to_command(action)
        magazine = int(f[FEATURE_INDEX["magazine"]])
        return HudState(
            slot=name,
            team=spec.team,
            policy=spec.policy,
            health=float(f[FEATURE_INDEX["health"]]),
            armour=float(f[FEATURE_INDEX["armor"]]),
            magazine=magazine,
            reserve=int(f[FEATURE_INDEX["ammo"]]) - magazine,
            kills=int(m["kills"]),
            deaths=int(m["deaths"]),
            time_s=float(m["task_time_s"]),
            time_limit_s=match.scenario.time_limit_s,
            alive=bool(m["survived"]),
            doing=f"action: {describe_command(command)}",
            outcome=match.outcome,
        )

    def _hud_state(self, match) -> HudState:
        i, name = self.agent, self.follow
        combat, sim = match.combat, match.sim
        weapon, counters = combat.weapon(i), combat.counters[i]
        policy = match.policies.get(name)
        state = getattr(policy, "state", None)
        if isinstance(state, str):
            doing = f"state: {state}"
        else:
            doing = f"action: {describe_command(sim.commands[i])}"
        spec = dict(match.specs)[name]
        return HudState(
            slot=name,
            team=spec.team,
            policy=spec.policy,
            health=float(combat.health[i]),
            armour=float(combat.armour[i]),
            magazine=int(weapon.magazine),
            reserve=int(weapon.reserve),
            kills=int(counters.kills),
            deaths=int(counters.deaths),
            time_s=sim.time_s,
            time_limit_s=match.scenario.time_limit_s,
            alive=bool(sim.alive[i]),
            doing=doing,
            outcome=match.outcome,
        )


def render_episode(
    match: Match, recorder: Recorder, out: Path, seed: int, episode: int = 0
) -> Path:
    """Plays one episode of ``match`` (no learned slots) while ``recorder`` films it into
    ``out``; returns ``out``.

    The file appears at ``out`` only when the episode is over: an error or an interruption
    leaves nothing there.
    """
    if match.learned:
        raise ValueError(f"slots {match.learned} are learned: give each a policy to render")
    if recorder.match is not match:
        raise ValueError("the recorder films another match")
    try:
        recorder.arm(out)
        match.reset(seed, episode=episode)
        while not match.done:
            match.step({})
        if recorder.recording:  # an episode_end hook that did not run: never a partial file
            raise RuntimeError(f"the episode filmed into {out} ended without its end hook")
    except BaseException:
        recorder.abort()
        raise
    return Path(out)
