"""``hpsp demo``: a building-clearance run, FSM clearer against FSM defenders, and the worlds."""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np

from hpsp.platform.fileio import atomic_write_bytes
from hpsp.training.commands import run as run_cmd
from hpsp.training.commands import world as world_cmd


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="run the demo on built-in defaults and say where its files are",
        description="Runs a few episodes of building clearance, the FSM clearer against three "
        "FSM defenders, prints each episode's table and the summary and writes them as JSON and "
        "CSV; then builds the building and the arena (seed 0) and writes their MJCF, plans, "
        "floor plans, GLB and first-person views.",
    )
    p.add_argument("--episodes", type=int, default=3, help="building-clearance episodes")
    p.add_argument("--out", type=Path, default=Path("runs/demo"), help="output folder")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hpsp.platform.sim.rendering import Camera

    run_parser = argparse.ArgumentParser()
    run_cmd.register(run_parser.add_subparsers())
    run_args = run_parser.parse_args(
        [
            "run",
            "building-clearance",
            "--episodes",
            str(args.episodes),
            "--seed",
            str(args.seed),
            "--slot",
            "blue_0=fsm-clearer",
            "--slot",
            "red=fsm-defender",
            "--out",
            str(args.out / "building-clearance"),
        ]
    )
    run_cmd.run(run_args)
    print()

    parser = argparse.ArgumentParser()
    world_cmd.register(parser.add_subparsers())
    for kind in ("building", "arena"):
        wargs = parser.parse_args(
            [
                "world",
                "build",
                "--kind",
                kind,
                "--seed",
                str(args.seed),
                "--out",
                str(args.out / kind),
                "--agents",
                "3",
            ]
        )
        result = world_cmd.build(wargs)
        world = result["world"]
        cam = Camera(world, 320, 240)
        data = world.make_data()
        views = np.concatenate([cam.first_person(data, i) for i in range(len(world.agents))], 1)
        cam.close()
        _, png = cv2.imencode(".png", views[:, :, ::-1])
        path = atomic_write_bytes(args.out / kind / f"{kind}_first_person.png", png.tobytes())
        result["files"]["first-person views"] = [path]
        world_cmd.print_summary(result)
        print()
    print(f"demo outputs are in {args.out.resolve()}")
    return 0
