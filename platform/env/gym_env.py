"""The single-agent Gymnasium environment: one learned slot, every other slot on its policy."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from hpsp.platform.env.backend import make_backend
from hpsp.platform.env.scenario import load_scenario
from hpsp.platform.env.spaces import ACTION_NAMES, FEATURE_NAMES
from hpsp.platform.timebase import DEFAULT_FRAME_SKIP, TICK_HZ

RENDER_MODES = ["rgb_array"]


def check_render_mode(render_mode: str | None) -> None:
    """Refuses every render mode but None and "rgb_array", saying what works instead."""
    if render_mode == "human":
        raise ValueError(
            "render_mode='human' is not supported: hpsp renders offscreen, without a window; "
            "use render_mode='rgb_array' (env.render() returns the frame)"
        )
    if render_mode not in (None, "rgb_array"):
        raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")


class HpspEnv(gym.Env):
    """A scenario as a Gymnasium env (``gymnasium.make("hpsp/ArenaDeathmatch-v0")``).

    Args:
        scenario: a shipped scenario name or the path of a scenario TOML file.
        render_mode: None or "rgb_array" (a third-person view behind the learner).
        **overrides: scenario overrides (see ``load_scenario``), e.g. ``time_limit_s=30``,
            ``width=64``, ``audio=False``, ``policies={"red": "random"}``.
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": TICK_HZ / DEFAULT_FRAME_SKIP}  # noqa: RUF012

    def __init__(
        self,
        scenario: str | Path = "arena-deathmatch",
        render_mode: str | None = None,
        **overrides: Any,
    ):
        check_render_mode(render_mode)
        self.scenario = load_scenario(scenario, **overrides)
        if len(self.scenario.learned_slots) != 1:
            raise ValueError(
                f"scenario '{self.scenario.name}' has {len(self.scenario.learned_slots)} learned "
                "slots; the Gymnasium env drives exactly one (use parallel_env for several)"
            )
        self.slot = self.scenario.learned_slots[0]
        self.match = make_backend(self.scenario)
        self.render_mode = render_mode
        self.observation_space = self.match.observation_space
        self.action_space = self.match.action_space
        self.feature_names = FEATURE_NAMES
        self.action_names = ACTION_NAMES
        self.metadata = dict(self.metadata, render_fps=TICK_HZ / self.scenario.frame_skip)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        episode = (options or {}).get("episode")
        obs = self.match.reset(int(self.np_random.integers(2**31)), episode=episode)
        return obs[self.slot], {"slot": self.slot, "seed": self.match.seed}

    def step(self, action):
        obs, rew, term, trunc, info = self.match.step({self.slot: action})
        s = self.slot
        return obs[s], rew[s], bool(term[s]), bool(trunc[s]), info[s]

    def render(self) -> np.ndarray | None:
        if self.render_mode == "rgb_array":
            return self.match.render_view(slot=self.slot)
        return None

    def perception(self):
        """What the learned slot perceives now: the ``Perception`` an FSM policy reads (a
        teacher asked beside the learner), where the backend gives one (the MuJoCo match)."""
        return self.match.perception(self.slot)

    def close(self) -> None:
        self.match.close()


def make_env(**kwargs: Any) -> HpspEnv:
    """The registered ids' entry point: a plain function, so ``gymnasium.make`` hands any
    ``render_mode`` to the env, which refuses "human" clearly (given a class that lists only
    "rgb_array", gymnasium would wrap it in a window that cannot open here)."""
    return HpspEnv(**kwargs)
