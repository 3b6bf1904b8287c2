"""Video benchmark: seconds of rendering per second of episode, and where those seconds go.

Building clearance with four agents (the FSM clearer followed, three FSM defenders), the pretty
render profile, 960x540 at 35 fps (and at the agent's rate), in this one process pinned to one
core. Each case films the same 10 s episode after a warm-up episode (GL contexts, Numba
kernels, the sound bank); the episode is also played once without a recorder, with the
followed slot's audio mixed, which is the simulation's share. The recorder's own clocks split
the rest: render (both cameras), compose (map, HUD, panels), encode (H.264 + AAC, muxing).
Seconds are CPU seconds of this process (its GL threads included), which on these shared
machines say what one free core takes; wall seconds are given beside them. Target: under 2 s
per episode second (issue 12). Prints JSON (and writes it with --out).
"""

from __future__ import annotations

import argparse
import os
import platform as stdlib_platform
import tempfile
import time
from pathlib import Path

from common import emit  # benchmarks/common.py, beside this script

from hpsp.platform.env.backend import make_backend
from hpsp.platform.video.recorder import Recorder, VideoSettings, render_episode
from hpsp.training.evaluation import prepare
from hpsp.training.videos import DEFAULT_SIZE, video_scenario
from hpsp.training.workers import pin_to_core

SLOTS = {"blue_0": "fsm-clearer", "red": "fsm-defender"}
FOLLOW = "blue_0"
SEED = 0


def simulate_s(scenario) -> dict[str, float]:
    """Wall and CPU seconds to play the episode without a recorder (the followed slot's audio
    mixed)."""
    match = make_backend(scenario, extra_observed=(FOLLOW,))
    match.reset(SEED)  # a warm-up episode first: Numba kernels and the sound bank
    while not match.done:
        match.step({})
    start, cpu = time.perf_counter(), time.process_time()
    match.reset(SEED)
    while not match.done:
        match.step({})
    seconds = {"wall_s": time.perf_counter() - start, "cpu_s": time.process_time() - cpu}
    match.close()
    return seconds


def film_s(scenario, settings: VideoSettings, folder: Path) -> dict:
    """Wall and CPU seconds to film the episode, and the recorder's split of the CPU seconds."""
    match = make_backend(scenario, extra_observed=(FOLLOW,))
    recorder = Recorder(match, FOLLOW, settings)
    render_episode(match, recorder, folder / "warm-up.mp4", SEED)
    recorder.timings = type(recorder.timings)()
    start, cpu = time.perf_counter(), time.process_time()
    out = render_episode(match, recorder, folder / "timed.mp4", SEED)
    seconds = time.perf_counter() - start
    t = recorder.timings
    result = {
        "wall_s": seconds,
        "cpu_s": time.process_time() - cpu,
        "frames": t.frames,
        "render_s": t.render_s,
        "compose_s": t.compose_s,
        "encode_s": t.encode_s,
        "file_mb": out.stat().st_size / 1e6,
    }
    recorder.close()
    match.close()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, help="also write the JSON here")
    parser.add_argument("--episode-s", type=float, default=10.0, help="episode length, seconds")
    parser.add_argument("--size", default=DEFAULT_SIZE, help="frame WIDTHxHEIGHT")
    parser.add_argument("--no-pin", action="store_true")
    args = parser.parse_args()
    if args.episode_s <= 0:
        parser.error("--episode-s must be positive")
    width, height = (int(v) for v in args.size.split("x"))
    if not args.no_pin:
        pin_to_core()
    scenario = video_scenario(prepare("building-clearance", SLOTS, args.episode_s))
    sim_s = simulate_s(scenario)
    result: dict = {
        "machine": {
            "cpu_count": os.cpu_count(),
            "python": stdlib_platform.python_version(),
            "pinned": not args.no_pin,
            "gl": os.environ.get("MUJOCO_GL", ""),
        },
        "case": {
            "scenario": "building-clearance",
            "agents": len(scenario.slot_names),
            "policies": SLOTS,
            "profile": "pretty",
            "size": f"{width}x{height}",
            "episode_s": args.episode_s,
        },
        "simulate_only": sim_s,
    }
    with tempfile.TemporaryDirectory() as tmp:
        for name, agent_rate in (("35fps", False), ("agent_rate", True)):
            settings = VideoSettings(width, height, agent_rate=agent_rate)
            r = film_s(scenario, settings, Path(tmp))
            episode_s = r["frames"] * (scenario.frame_skip if agent_rate else 1) / 35
            r["episode_s"] = episode_s
            # CPU seconds say what one free core takes; wall seconds count the machine's others.
            r["cpu_seconds_per_episode_second"] = r["cpu_s"] / episode_s
            r["wall_seconds_per_episode_second"] = r["wall_s"] / episode_s
            recorded = r["render_s"] + r["compose_s"] + r["encode_s"]
            r["simulate_and_rest_s"] = r["cpu_s"] - recorded
            r["cpu_share"] = {
                part: r[f"{part}_s"] / r["cpu_s"]
                for part in ("render", "compose", "encode", "simulate_and_rest")
            }
            r["ms_per_frame"] = {
                part: 1e3 * r[f"{part}_s"] / r["frames"] for part in ("render", "compose", "encode")
            }
            result[name] = r
    emit(result, args.out)


if __name__ == "__main__":
    main()
