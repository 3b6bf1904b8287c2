"""Videos of episodes: ``hpsp render``'s job (``render(RenderSpec(...))``), the checks of a
video's settings and filming a list of episodes, which ``hpsp run --video``, ``hpsp compare
--video`` and the demo share.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

from hpsp.platform.video import FRAME_SIZE
from hpsp.platform.world.validation import Check, Where, validate_fields
from hpsp.training.specs import POSITIONAL, SCENARIO_HELP, Arg, SpecError, refuse

if TYPE_CHECKING:
    from collections.abc import Callable

    from hpsp.platform.env.scenario import Scenario

DEFAULT_SIZE = "{}x{}".format(*FRAME_SIZE)


@dataclass(frozen=True)
class RenderSpec:
    """One episode of a scenario filmed following one slot."""

    scenario: Annotated[str, POSITIONAL, SCENARIO_HELP]
    slots: Annotated[dict[str, str], Arg(metavar="SLOT=POLICY"),
                     "the slots' policies, as hpsp run takes them"] = field(
                         default_factory=dict)  # fmt: skip
    seed: Annotated[int, Check(0, 2**31 - 1), "seed of the episode"] = 0
    follow: Annotated[str, Arg(metavar="SLOT"), "the slot to film (none: the first)"] | None = None
    out: (
        Annotated[
            Path, Arg(metavar="FILE.mp4"), "the .mp4 to write (none: runs/render/SCENARIO_SEED.mp4)"
        ]
        | None
    ) = None
    time_limit_s: Annotated[float, Check(0.0, 36_000.0, low_open=True),
                            "the episode's time limit, seconds (none: the "
                            "scenario's)"] | None = None  # fmt: skip
    agent_rate: Annotated[bool, "one frame per agent step (35 / frame_skip fps) instead of one "
                          "per tick (35 fps)"] = False  # fmt: skip
    size: Annotated[str, Arg(metavar="WIDTHxHEIGHT"), "frame size, even"] = DEFAULT_SIZE

    def __post_init__(self):
        validate_fields(self, Where("RenderSpec"))


def render(
    spec: RenderSpec, progress: bool = True, say: Callable[[str], None] = lambda _: None
) -> dict[str, Any]:
    """Films episode 0 of ``spec.scenario`` with ``spec.seed``; every input is checked before
    the world is built, so a bad one costs nothing (SpecError naming the field), and then
    ``say`` is told what is filmed.

    Returns the video's path and the episode's outcome and time.
    """
    from hpsp.training.evaluation import prepare

    size = parse_size(spec.size, "size")
    s = prepare(spec.scenario, spec.slots, spec.time_limit_s)
    follow = check_follow(s, spec.follow)
    out = check_out(spec.out if spec.out is not None else Path("runs/render")
                    / f"{s.name}_{spec.seed}.mp4")  # fmt: skip
    say(f"{s.name}: rendering seed {spec.seed} following {follow} into {out}")
    (video,) = render_episodes(s, follow, [(0, spec.seed, out)], size, spec.agent_rate, progress)
    return video


def parse_size(text: str, field: str = "size") -> tuple[int, int]:
    """``"640x360"`` as (640, 360), checked as ``VideoSettings`` checks it."""
    from hpsp.platform.video.recorder import VideoSettings

    width, sep, height = text.lower().partition("x")
    if not sep or not width.strip().isdigit() or not height.strip().isdigit():
        raise SpecError(field, f"must be WIDTHxHEIGHT (e.g. {DEFAULT_SIZE}), got '{text}'")
    size = int(width), int(height)
    with refuse(field, ValueError):
        VideoSettings(*size)
    return size


def video_scenario(s: Scenario) -> Scenario:
    """The scenario with its audio mixed (``prepare`` turns it off when only FSM slots play): a
    video's sound is what the followed slot hears."""
    if s.observation.audio:
        return s
    return dataclasses.replace(s, observation=dataclasses.replace(s.observation, audio=True))


def check_follow(s: Scenario, follow: str | None, field: str = "follow") -> str:
    """The slot to film (the first slot by default), refused by name when unknown."""
    if follow is None:
        return s.slot_names[0]
    if follow not in s.slot_names:
        raise SpecError(field, f"unknown slot '{follow}' of scenario '{s.name}'; slots: "
                        f"{s.slot_names}")  # fmt: skip
    return follow


def check_out(path: Path, field: str = "out") -> Path:
    """An .mp4 path that can be written (its folder created), refused by name before any work."""
    from hpsp.platform.video.encode import check_output_path

    with refuse(field, ValueError):
        return check_output_path(Path(path))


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
