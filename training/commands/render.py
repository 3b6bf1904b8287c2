"""``hpsp render``: an episode of a scenario as an MP4 with sound, following one slot."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from hpsp.platform.video import FRAME_SIZE
from hpsp.training.commands import check_number
from hpsp.training.commands.run import SLOT_HELP, parse_slots, prepare
from hpsp.training.videos import (
    DEFAULT_SIZE,
    check_follow,
    check_out,
    parse_size,
    render_episodes,
)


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


def render_video(
    scenario: str,
    slots: dict[str, str],
    out: Path | None = None,
    seed: int = 0,
    follow: str | None = None,
    time_limit_s: float | None = None,
    agent_rate: bool = False,
    size: tuple[int, int] = FRAME_SIZE,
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
