"""Environment benchmark: agent steps per second for each registered id, against ViZDoom.

Everything runs in this one process pinned to one core (DESIGN.md section 7): frame skip 4,
84x84, with rendering and audio on and off. When vizdoom is installed
(``pip install 'hpsp[vizdoom]'``) its deathmatch.cfg at 160x120, frame skip 4 with the audio
buffer on is measured in the same process, interleaved with the MuJoCo ids' cases: one id at a
time (its four cases made and warmed up), every round times ViZDoom, then each case with
ViZDoom again after it, and a case's ratio for the round is its rate over the mean of the two
ViZDoom rates around it. These machines are shared and their speed drifts
within seconds, so the medians over rounds are reported (with the spread).

The wrapper's overhead: ``hpsp/VizdoomDeathmatch-v0`` (made with ``gymnasium.make``, render and
audio on) against its own engine stepped raw (the same game object, map, bots, screen, audio
and buttons, through ``make_action`` and ``get_state`` alone), interleaved the same way.

A cProfile of the arena with everything on says where the time goes. Prints JSON (and writes
it with --out).
"""

from __future__ import annotations

import argparse
import cProfile
import os
import platform as stdlib_platform
import pstats
import statistics
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from common import emit  # benchmarks/common.py, beside this script
from tqdm import tqdm

import hpsp.platform.env as hpsp_env
from hpsp.platform.env.scenario import load_scenario
from hpsp.platform.vizdoom.params import WORLD_KIND as VIZDOOM
from hpsp.training.workers import pin_to_core

WARM_UP_S = 1.5
CASES = {
    "render+audio": {},
    "render only": {"audio": False},
    "audio only": {"render": False},
    "no render, no audio": {"render": False, "audio": False},
}


class HpspCase:
    """One id with one set of overrides, made once and warmed up (GL contexts, sound caches)."""

    def __init__(self, env_id: str, overrides: dict, seed: int = 0):
        self.env = gym.make(env_id, **overrides)
        self.rng = np.random.default_rng(seed)
        self.env.reset(seed=seed)
        self.rate(WARM_UP_S)

    def rate(self, seconds: float) -> float:
        env, rng, steps = self.env, self.rng, 0
        start = time.perf_counter()
        while time.perf_counter() - start < seconds:
            _, _, term, trunc, _ = env.step(rng.integers(0, env.action_space.nvec))
            steps += 1
            if term or trunc:
                env.reset()
        return steps / (time.perf_counter() - start)

    def close(self) -> None:
        self.env.close()


class VizdoomCase:
    """ViZDoom's deathmatch at 160x120, frame skip 4, audio buffer on; None if not installed."""

    def __init__(self, seed: int = 0):
        import vizdoom as vzd

        game = vzd.DoomGame()
        game.load_config(os.path.join(vzd.scenarios_path, "deathmatch.cfg"))
        game.set_window_visible(False)
        game.set_screen_resolution(vzd.ScreenResolution.RES_160X120)
        game.set_audio_buffer_enabled(True)
        game.set_audio_sampling_rate(vzd.SamplingRate.SR_22050)
        game.set_audio_buffer_size(4)
        game.set_seed(seed)
        game.init()
        self.game, self.buttons = game, game.get_available_buttons_size()
        self.rng = np.random.default_rng(seed)
        self.rate(WARM_UP_S)

    def rate(self, seconds: float) -> float:
        game, steps = self.game, 0
        start = time.perf_counter()
        while time.perf_counter() - start < seconds:
            if game.is_episode_finished():
                game.new_episode()
            game.make_action(self.rng.integers(0, 2, self.buttons).tolist(), 4)
            game.get_state()
            steps += 1
        return steps / (time.perf_counter() - start)

    def close(self) -> None:
        self.game.close()


class RawWrapperGame:
    """The engine behind hpsp/VizdoomDeathmatch-v0 stepped raw: the wrapper's own game (its map,
    bots, 160x120 screen, audio buffer and buttons), random button rows, frame skip 4."""

    def __init__(self, seed: int = 0):
        from hpsp.platform.env.backend import make_backend
        from hpsp.platform.env.scenario import load_scenario
        from hpsp.platform.env.spaces import ACTION_SIZES
        from hpsp.platform.vizdoom.mapping import buttons_of

        self.backend = make_backend(load_scenario("vizdoom-deathmatch"))
        self.backend.reset(seed)
        self.game = self.backend.game
        rng = np.random.default_rng(seed)
        self.rows = [buttons_of(rng.integers(0, ACTION_SIZES)) for _ in range(1024)]
        self.rate(WARM_UP_S)

    def rate(self, seconds: float) -> float:
        game, rows, steps = self.game, self.rows, 0
        start = time.perf_counter()
        while time.perf_counter() - start < seconds:
            if game.is_player_dead():
                game.respawn_player()
            game.make_action(rows[steps % len(rows)], 4)
            game.get_state()
            steps += 1
        return steps / (time.perf_counter() - start)

    def close(self) -> None:
        self.backend.close()


def wrapper_overhead(seconds: float, rounds: int) -> dict:
    """Rates of hpsp/VizdoomDeathmatch-v0 and of its engine raw, each round raw, wrapper, raw."""
    raw, wrapper = RawWrapperGame(), HpspCase("hpsp/VizdoomDeathmatch-v0", {})
    raws, rates, ratios, overheads = [], [], [], []
    before = raw.rate(seconds)
    for _ in range(rounds):
        rate = wrapper.rate(seconds)
        after = raw.rate(seconds)
        mean_raw = (before + after) / 2
        raws.append(after)
        rates.append(rate)
        ratios.append(rate / mean_raw)
        overheads.append((1.0 / rate - 1.0 / mean_raw) * 1e6)
        before = after
    wrapper.close()
    raw.close()
    return {
        "raw_engine_steps_per_s": spread(raws, 1),
        "hpsp_steps_per_s": spread(rates, 1),
        "ratio_to_raw": spread(ratios, 3),
        "overhead_us_per_step": spread(overheads, 1),
    }


def profile(env_id: str, steps: int, top: int = 15) -> list[dict]:
    env = gym.make(env_id)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    for _ in range(200):  # past first-use work (kernels loaded, sounds synthesised)
        env.step(rng.integers(0, env.action_space.nvec))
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


def spread(values: list[float], digits: int) -> dict:
    return {
        "median": round(statistics.median(values), digits),
        "min": round(min(values), digits),
        "max": round(max(values), digits),
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, help="also write the JSON here")
    parser.add_argument("--seconds", type=float, default=1.0, help="timed seconds per case")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds")
    parser.add_argument("--profile-steps", type=int, default=1500)
    parser.add_argument("--no-pin", action="store_true")
    args = parser.parse_args()
    for name in ("seconds", "rounds", "profile_steps"):
        if getattr(args, name) <= 0:
            parser.error(f"--{name.replace('_', '-')} must be positive")
    if not args.no_pin:
        pin_to_core()
    result: dict = {
        "machine": {
            "cpu_count": os.cpu_count(),
            "python": stdlib_platform.python_version(),
            "pinned": not args.no_pin,
            "frame_skip": 4,
            "size": "84x84",
            "seconds_per_case": args.seconds,
            "rounds": args.rounds,
            # the others' load on this shared machine, which the interleaved ratios outlast
            "load_average_1min_at_start": round(os.getloadavg()[0], 2),
        }
    }
    try:
        vizdoom: VizdoomCase | None = VizdoomCase()
    except ImportError:
        vizdoom = None
    rates: dict = {}
    ratios: dict = {}
    vz_rates: list[float] = []
    mujoco_ids = [
        env_id
        for env_id, scenario in hpsp_env.ENV_IDS.items()
        if load_scenario(scenario).world != VIZDOOM
    ]
    # One id at a time (its four cases alive together, as in a worker), rounds interleaved.
    for env_id in tqdm(mujoco_ids, desc="ids"):
        cases = {(env_id, name): HpspCase(env_id, CASES[name]) for name in CASES}
        for job in cases:
            rates[job], ratios[job] = [], []
        for _ in range(args.rounds):
            before = vizdoom.rate(args.seconds) if vizdoom else None
            for job, case in cases.items():
                rates[job].append(case.rate(args.seconds))
                if vizdoom:
                    after = vizdoom.rate(args.seconds)
                    vz_rates.append(after)
                    ratios[job].append(rates[job][-1] / ((before + after) / 2))
                    before = after
        for (env_id_, name), case in cases.items():
            case.close()
            result.setdefault(env_id_, {})[name] = spread(rates[(env_id_, name)], 1)
    if vizdoom:
        vizdoom.close()
        result["vizdoom_deathmatch_160x120_audio"] = spread(vz_rates, 1)
        result["ratio_to_vizdoom"] = {}
        for (env_id, name), values in ratios.items():
            result["ratio_to_vizdoom"].setdefault(env_id, {})[name] = spread(values, 3)
        result["vizdoom_wrapper_overhead"] = wrapper_overhead(args.seconds, args.rounds)
    else:
        result["vizdoom_deathmatch_160x120_audio"] = None
        result["vizdoom_wrapper_overhead"] = None
    result["profile_arena_render_audio"] = profile("hpsp/ArenaDeathmatch-v0", args.profile_steps)
    result["machine"]["load_average_1min_at_end"] = round(os.getloadavg()[0], 2)
    emit(result, args.out)


if __name__ == "__main__":
    main()
