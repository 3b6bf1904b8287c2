"""The ``doom-bot`` policy name: a slot that ViZDoom's engine drives (a built-in bot, a monster).

It exists so that scenario files, ``hpsp run`` and ``hpsp compare`` can name such slots like any
other; only the ViZDoom backend gives them a body, and no other backend can drive them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hpsp.platform.vizdoom.params import BOT_POLICY


class DoomBot:
    """Marks a slot as driven by the Doom engine; it never chooses an action itself."""

    reads = "observation"

    def reset(self, seed: int | None = None) -> None:
        pass

    def act(self, observation: Any) -> np.ndarray:
        raise ValueError(
            f"policy '{BOT_POLICY}' is the Doom engine's own bot: only a ViZDoom scenario "
            '(world = "vizdoom") can drive it'
        )


def make_bot_policy(arg: str | None, context: Any) -> DoomBot:
    """The ``hpsp.policies`` entry point of ``doom-bot`` (it takes no argument)."""
    if arg:
        raise ValueError(f"policy '{BOT_POLICY}' takes no argument, got '{BOT_POLICY}:{arg}'")
    return DoomBot()
