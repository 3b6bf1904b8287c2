"""``hpsp render``: an episode of a scenario as an MP4 with sound, following one slot."""

from __future__ import annotations

import argparse

from hpsp.training.commands.options import add_options, as_options, make_spec


def register(sub: argparse._SubParsersAction) -> None:
    from hpsp.training.videos import RenderSpec

    p = sub.add_parser(
        "render",
        help="render an episode as an MP4 video with sound, following one slot",
        description="Plays one episode of a scenario (the same options as hpsp run) and writes "
        "an H.264 + AAC MP4 that plays in a browser: the followed slot's first-person view, a "
        "chase camera, a map of its floor with every agent, and a HUD, with the stereo sound "
        "that slot heard. The file appears only when the episode is over.",
    )
    add_options(p, RenderSpec)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run, prog=p.prog)


def run(args: argparse.Namespace) -> int:
    from hpsp.training.videos import RenderSpec, render

    spec = make_spec(RenderSpec, args)
    with as_options(RenderSpec):
        video = render(spec, not args.no_progress, say=print)
    print(f"{video['outcome']} after {video['time_s']:.1f} s\nvideo: {video['path']}")
    return 0
