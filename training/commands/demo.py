"""``hpsp demo``: a building-clearance run, FSM clearer against FSM defenders, and the worlds."""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from hpsp.platform.fileio import atomic_write_bytes
from hpsp.training.commands import check_number, output_dir
from hpsp.training.commands.options import as_options
from hpsp.training.commands.run import print_played
from hpsp.training.commands.world import print_summary

CLEARANCE_POLICIES = {"blue_0": "fsm-clearer", "red": "fsm-defender"}
# The demo's video: the clearer's first seconds, from the entrance into the ground floor
# (about 20 s of rendering on one core, pretty profile, 960x540 at 35 fps).
VIDEO_S = 10.0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="run the demo on built-in defaults and say where its files are",
        description="Runs a few episodes of building clearance, the FSM clearer against three "
        "FSM defenders, prints each episode's table and the summary and writes them as JSON and "
        "CSV and a summary figure, films 10 s of one clearance as an MP4 with sound (and a "
        "frame of it as PNG); then builds the building and the arena (seed 0) and writes their "
        "MJCF, plans, floor plans, GLB and first-person views.",
    )
    p.add_argument("--episodes", type=int, default=3, help="building-clearance episodes, >= 1")
    p.add_argument("--out", type=Path, default=Path("runs/demo"), help="output folder")
    p.add_argument("--seed", type=int, default=0, help="seed of the run and the worlds, >= 0")
    p.set_defaults(func=run, prog=p.prog)


def run_demo(out: Path, episodes: int = 3, seed: int = 0) -> Path:
    """Runs the demo into ``out`` (its run and both worlds); returns the folder.

    Raises:
        UsageError: a bad input, named as its command-line option; nothing is written.
    """
    from hpsp.platform.sim.rendering import Camera
    from hpsp.training.evaluation import episode_table
    from hpsp.training.play import PlaySpec, play
    from hpsp.training.videos import RenderSpec, render
    from hpsp.training.worlds import WorldSpec, build_world

    check_number("--episodes", episodes, 1)
    check_number("--seed", seed, 0)
    out = output_dir(out)
    clearance = out / "building-clearance"
    with as_options(PlaySpec, RenderSpec):
        print_played(play(PlaySpec("building-clearance", CLEARANCE_POLICIES, episodes, seed,
                                   out=clearance),
                          on_episode=lambda e: print(episode_table(e) + "\n")))  # fmt: skip
        print()
        video = render(RenderSpec("building-clearance", CLEARANCE_POLICIES, seed,
                                  out=clearance / f"clearance_seed{seed}.mp4",
                                  time_limit_s=VIDEO_S))["path"]  # fmt: skip
    print(f"video: {video}")
    still = atomic_write_bytes(video.with_suffix(".png"), _png(_middle_frame(video)))
    print(f"a frame of it: {still}\n")
    for kind in ("building", "arena"):
        result = build_world(WorldSpec(out / kind, kind, seed, agents=3))
        world = result["world"]
        cam = Camera(world, 320, 240)
        data = world.make_data()
        views = np.concatenate([cam.first_person(data, i) for i in range(len(world.agents))], 1)
        cam.close()
        path = atomic_write_bytes(out / kind / f"{kind}_first_person.png", _png(views))
        result["files"]["first-person views"] = [path]
        print_summary(result)
        print()
    print(f"demo outputs are in {out.resolve()}")
    return out


def _png(rgb: np.ndarray) -> bytes:
    ok, png = cv2.imencode(".png", rgb[:, :, ::-1])
    if not ok:
        raise RuntimeError("could not encode a PNG")
    return png.tobytes()


def _middle_frame(video: Path) -> np.ndarray:
    """The RGB frame halfway through an MP4, read back with PyAV."""
    import av

    with av.open(str(video)) as c:
        frames = c.streams.video[0].frames
        for k, frame in enumerate(c.decode(video=0)):
            if k >= frames // 2:
                return frame.to_ndarray(format="rgb24")
    raise RuntimeError(f"{video} holds no frames")


def run(args: argparse.Namespace) -> int:
    run_demo(args.out, args.episodes, args.seed)
    return 0
