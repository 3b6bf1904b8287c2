"""``hpsp render``: an episode of a scenario as an MP4 with sound, following one slot."""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hpsp.training.commands import UsageError, check_number, refused_as
from hpsp.training.commands.run import SLOT_HELP, parse_slots, prepare

if TYPE_CHECKING:
    from hpsp.platform.env.scenario import Scenario

DEFAULT_SIZE = "960x540"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "render",
        help="render an episode as an MP4 video with sound, following one slot",
        description="Plays one episode of a scenario (the same options as hpsp run) and writes "
        "an H.264 + AAC MP4 that plays in a browser: the followed slot's first-person view, a "
        "chase camera, a map of its floor with every agent, and a HUD, with the stereo sound "
        "that slot heard. The file appears only when the episode is over.",
    )
    p.add_argument("scenario", help="a shipped scenario name or the path of a .toml file")
    p.add_argument("--slot", action="append", default=[], metavar="SLOT=POLICY", help=SLOT_HELP)
    p.add_argument("--seed", type=int, default=0, help="seed of the episode, >= 0 (default 0)")
    p.add_argument("--follow", default=None, help="the slot to film (default: the first slot)")
    p.add_argument(
        "--out", type=Path, default=None, help="the .mp4 to write (runs/render/SCENARIO_SEED.mp4)"
    )
    p.add_argument("--time-limit", type=float, default=None, help="override time_limit_s")
    p.add_argument(
        "--agent-rate",
        action="store_true",
        help="one frame per agent step (35 / frame_skip fps) instead of one per tick (35 fps)",
    )
    p.add_argument(
        "--size", default=DEFAULT_SIZE, help=f"frame WIDTHxHEIGHT, even (default {DEFAULT_SIZE})"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run, prog=p.prog)


def parse_size(text: str, option: str = "--size") -> tuple[int, int]:
    """``"960x540"`` as (960, 540), checked as ``VideoSettings`` checks it."""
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
    size: tuple[int, int] = (960, 540),
    agent_rate: bool = False,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Plays and films each ``(episode, seed, path)`` of a checked scenario in one match.

    Returns, per video, its path and the episode's outcome and time.
    """
    from tqdm import tqdm

    from hpsp.platform.env.backend import make_backend
    from hpsp.platform.video.recorder import Recorder, VideoSettings, render_episode

    s = video_scenario(s)
    settings = VideoSettings(*size, agent_rate=agent_rate)
    match = make_backend(s, extra_observed=(follow,))
    recorder = Recorder(match, follow, settings)
    steps = math.ceil(s.time_limit_s / match.step_s - 1e-9)
    per_video = steps if agent_rate else steps * s.frame_skip
    bar = tqdm(total=per_video * len(jobs), unit="frame", disable=not progress, leave=False)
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


def render_video(
    scenario: str,
    slots: dict[str, str],
    out: Path | None = None,
    seed: int = 0,
    follow: str | None = None,
    time_limit_s: float | None = None,
    agent_rate: bool = False,
    size: tuple[int, int] = (960, 540),
    progress: bool = True,
) -> dict[str, Any]:
    """Renders episode 0 of ``scenario`` with ``seed`` into ``out``, following ``follow``.

    Every input is checked before the world is built, so a bad one costs nothing.

    Raises:
        UsageError: a bad input, named as its command-line option; nothing is written.
    """
    check_number("--seed", seed, 0)
    s = prepare(scenario, slots, time_limit_s)
    follow = check_follow(s, follow)
    out = check_out(out if out is not None else Path("runs/render") / f"{s.name}_{seed}.mp4")
    print(f"{s.name}: rendering seed {seed} following {follow} into {out}")
    (video,) = render_episodes(s, follow, [(0, seed, out)], size, agent_rate, progress)
    print(f"{video['outcome']} after {video['time_s']:.1f} s\nvideo: {video['path']}")
    return video


def run(args: argparse.Namespace) -> int:
    render_video(
        args.scenario,
        parse_slots(args.slot),
        args.out,
        args.seed,
        args.follow,
        args.time_limit,
        args.agent_rate,
        parse_size(args.size),
        progress=not args.no_progress,
    )
    return 0
