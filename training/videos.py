"""Videos of evaluation episodes: the checks of their options and filming a list of episodes.

Shared by ``hpsp render``, ``hpsp run --video`` and the demo (and ``hpsp compare`` later).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hpsp.platform.video import FRAME_SIZE
from hpsp.training.commands import UsageError, refused_as

if TYPE_CHECKING:
    from hpsp.platform.env.scenario import Scenario

DEFAULT_SIZE = "{}x{}".format(*FRAME_SIZE)


def parse_size(text: str, option: str = "--size") -> tuple[int, int]:
    """``"640x360"`` as (640, 360), checked as ``VideoSettings`` checks it."""
    from hpsp.platform.video.recorder import VideoSettings

    width, sep, height = text.lower().partition("x")
    if not sep or not width.strip().isdigit() or not height.strip().isdigit():
        raise UsageError(f"{option} must be WIDTHxHEIGHT (e.g. {DEFAULT_SIZE}), got '{text}'")
    size = int(width), int(height)
    with refused_as(option, ValueError):
        VideoSettings(*size)
    return size


def video_scenario(s: Scenario) -> Scenario:
    """The scenario with its audio mixed (``prepare`` turns it off when only FSM slots play): a
    video's sound is what the followed slot hears."""
    if s.observation.audio:
        return s
    return dataclasses.replace(s, observation=dataclasses.replace(s.observation, audio=True))


def check_follow(s: Scenario, follow: str | None, option: str = "--follow") -> str:
    """The slot to film (the first slot by default), refused by name when unknown."""
    if follow is None:
        return s.slot_names[0]
    if follow not in s.slot_names:
        raise UsageError(
            f"{option}: unknown slot '{follow}' of scenario '{s.name}'; slots: {s.slot_names}"
        )
    return follow


def check_out(path: Path, option: str = "--out") -> Path:
    """An .mp4 path that can be written (its folder created), refused by name before any work."""
    from hpsp.platform.video.encode import check_output_path

    with refused_as(None, ValueError):
        return check_output_path(Path(path), option)


def render_episodes(
    s: Scenario,
    follow: str,
    jobs: list[tuple[int, int, Path]],
    size: tuple[int, int] = FRAME_SIZE,
    agent_rate: bool = False,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Plays and films each ``(episode, seed, path)`` of a checked scenario in one match.

    Returns, per video, its path and the episode's outcome and time.
    """
    from hpsp.platform.env.backend import make_backend
    from hpsp.platform.video.recorder import Recorder, VideoSettings, render_episode
    from hpsp.training.progress import progress_bar

    s = video_scenario(s)
    settings = VideoSettings(*size, agent_rate=agent_rate)
    match = make_backend(s, extra_observed=(follow,))
    recorder = Recorder(match, follow, settings)
    steps = math.ceil(s.time_limit_s / match.step_s - 1e-9)
    per_video = steps if agent_rate else steps * s.frame_skip
    bar = progress_bar(total=per_video * len(jobs), unit="frame", progress=progress, leave=False)
    recorder.on_frame = lambda: bar.update(1)
    done = []
    try:
        for episode, seed, path in jobs:
            render_episode(match, recorder, path, seed, episode)
            m = match.metrics(follow)
            done.append({"path": Path(path), "outcome": m["outcome"], "time_s": m["task_time_s"]})
    finally:
        bar.close()
        recorder.close()
        match.close()
    return done
