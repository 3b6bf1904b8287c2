"""Environment benchmark: agent steps per second for each registered id, against ViZDoom.

Every case runs in this one process pinned to one core (DESIGN.md section 7): frame skip 4,
84x84, with rendering and audio on and off. When vizdoom is installed
(``pip install 'hpsp[bench]'``) its deathmatch.cfg at 160x120, frame skip 4 with the audio
buffer on runs in the same process for the ratio. A cProfile of the arena with everything on
says where the time goes. Prints JSON (and writes it with --out).
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import platform as stdlib_platform
import pstats
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import hpsp.platform.env as hpsp_env
from hpsp.platform.fileio import atomic_write_text

WARM_UP_S = 1.5
CASES = {
    "render+audio": {},
    "render only": {"audio": False},
    "audio only": {"render": False},
    "no render, no audio": {"render": False, "audio": False},
}


def steps_per_second(env_id: str, overrides: dict, seconds: float, seed: int = 0) -> float:
    env = gym.make(env_id, **overrides)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    warm = time.perf_counter()
    while time.perf_counter() - warm < WARM_UP_S:  # GL contexts, sound caches: steady state
        _, _, term, trunc, _ = env.step(rng.integers(0, env.action_space.nvec))
        if term or trunc:
            env.reset()
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        _, _, term, trunc, _ = env.step(rng.integers(0, env.action_space.nvec))
        steps += 1
        if term or trunc:
            env.reset()
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def vizdoom_steps_per_second(seconds: float, seed: int = 0) -> float | None:
    try:
        import vizdoom as vzd
    except ImportError:
        return None
    game = vzd.DoomGame()
    game.load_config(os.path.join(vzd.scenarios_path, "deathmatch.cfg"))
    game.set_window_visible(False)
    game.set_screen_resolution(vzd.ScreenResolution.RES_160X120)
    game.set_audio_buffer_enabled(True)
    game.set_audio_sampling_rate(vzd.SamplingRate.SR_22050)
    game.set_audio_buffer_size(4)
    game.set_seed(seed)
    game.init()
    n = game.get_available_buttons_size()
    rng = np.random.default_rng(seed)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        if game.is_episode_finished():
            game.new_episode()
        game.make_action(rng.integers(0, 2, n).tolist(), 4)
        game.get_state()
        steps += 1
    rate = steps / (time.perf_counter() - start)
    game.close()
    return rate


def profile(env_id: str, steps: int, top: int = 12) -> list[dict]:
    env = gym.make(env_id)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(rng.integers(0, env.action_space.nvec))
        if term or trunc:
            env.reset()
    prof.disable()
    env.close()
    stats = pstats.Stats(prof)
    total = sum(v[2] for v in stats.stats.values())  # tottime over all functions
    by_func = sorted(stats.stats.items(), key=lambda kv: -kv[1][2])[:top]
    return [
        {
            "function": f"{Path(k[0]).name}:{k[2]}",
            "self_share": round(v[2] / total, 3),
            "self_ms_per_step": round(v[2] / steps * 1e3, 4),
        }
        for k, v in by_func
    ]


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, help="also write the JSON here")
    parser.add_argument("--seconds", type=float, default=4.0, help="timed seconds per case")
    parser.add_argument("--profile-steps", type=int, default=300)
    parser.add_argument("--no-pin", action="store_true")
    args = parser.parse_args()
    if not args.no_pin and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    result: dict = {
        "machine": {
            "cpu_count": os.cpu_count(),
            "python": stdlib_platform.python_version(),
            "pinned": not args.no_pin,
            "frame_skip": 4,
            "size": "84x84",
        }
    }
    jobs = [(env_id, case) for env_id in hpsp_env.ENV_IDS for case in CASES]
    for env_id, case in tqdm(jobs, desc="hpsp", leave=False):
        result.setdefault(env_id, {})[case] = round(
            steps_per_second(env_id, CASES[case], args.seconds), 1
        )
    vz = vizdoom_steps_per_second(args.seconds)
    result["vizdoom_deathmatch_160x120_audio"] = vz and round(vz, 1)
    if vz:
        result["ratio_to_vizdoom"] = {
            env_id: {case: round(rate / vz, 3) for case, rate in cases.items()}
            for env_id, cases in result.items()
            if env_id in hpsp_env.ENV_IDS
        }
    result["profile_arena_render_audio"] = profile("hpsp/ArenaDeathmatch-v0", args.profile_steps)
    text = json.dumps(result, indent=2)
    print(text)
    if args.out:
        atomic_write_text(args.out, text + "\n")


if __name__ == "__main__":
    main()
