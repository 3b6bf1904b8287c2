"""The one module that steps physics; systems hook in at fixed points of every tick."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import mujoco
import numpy as np

from hpsp.platform.sim.events import EventLog
from hpsp.platform.world.compile import World

WARNING_NAMES = tuple(
    name
    for name, _ in sorted(mujoco.mjtWarning.__members__.items(), key=lambda kv: int(kv[1]))
    if name != "mjNWARNING"
)


class System(Protocol):
    """A part of the simulation called by the stepper. Every hook is optional.

    Order within a tick: ``before_tick`` for every system (in registration order), then for each
    physics substep ``mj_step`` followed by ``after_substep``, then ``after_tick``. A system with
    ``after_substep`` may also have ``substeps_busy()``: when every such system says False after
    ``before_tick``, the tick's substeps run in one ``mj_step`` call without the hooks.
    """

    def init_episode(self, sim: Simulation) -> None: ...
    def before_tick(self, sim: Simulation) -> None: ...
    def after_substep(self, sim: Simulation) -> None: ...
    def after_tick(self, sim: Simulation) -> None: ...


class Simulation:
    """Steps a World in control ticks of 1/35 s, each ``world.substeps`` physics steps.

    ``keep_history``: keep every event of the episode in ``events.history`` (each tick's are
    in ``events.tick_events`` either way).
    """

    def __init__(self, world: World, systems: Sequence[System] = (), keep_history: bool = True):
        from hpsp.platform.sim.locomotion import Locomotion

        self.world = world
        self.model = world.model
        self.data = world.make_data()
        self.locomotion = Locomotion(world)
        self.systems: list[System] = [self.locomotion, *systems]
        self._hooks: dict[str, list] = {}
        self.commands: tuple = (None,) * len(world.agents)
        self.alive = np.ones(len(world.agents), dtype=bool)  # combat clears it on death
        self.events = EventLog(keep_history)  # history: every event of the episode
        self.substep = 0  # index of the physics substep being run within the tick
        self.tick = 0
        self._warning_counts = [0] * len(WARNING_NAMES)
        self.reset()

    @property
    def time_s(self) -> float:
        return self.tick * self.world.tick_s

    def add_system(self, system: System) -> None:
        self.systems.append(system)
        self._hooks.clear()

    def _hooks_of(self, hook: str) -> list:
        """The systems' bound ``hook`` methods in order (looked up once); for
        ``after_substep``, (method, the system's ``substeps_busy`` or None) pairs."""
        found = self._hooks.get(hook)
        if found is None:
            with_hook = [s for s in self.systems if hasattr(s, hook)]
            if hook == "after_substep":
                found = [(s.after_substep, getattr(s, "substeps_busy", None)) for s in with_hook]
            else:
                found = [getattr(s, hook) for s in with_hook]
            self._hooks[hook] = found
        return found

    def reset(self) -> None:
        self.world.reset(self.data)
        self.tick = 0
        self.commands = (None,) * len(self.world.agents)
        self.alive[:] = True
        self.events.clear()
        self._warning_counts = [0] * len(WARNING_NAMES)
        self._call("init_episode")

    def step(self, commands: Sequence | None = None) -> None:
        """One control tick: commands (one AgentCommand per agent, None to stand still).

        Events recorded during the tick are in ``self.events.tick_events`` until the next step.
        """
        if commands is None:
            commands = (None,) * len(self.world.agents)
        elif len(commands) != len(self.world.agents):
            raise ValueError(
                f"commands must have one entry per agent ({len(self.world.agents)}), "
                f"got {len(commands)}"
            )
        # A tuple (of frozen commands) is kept as it is: the same one passed tick after tick
        # lets the systems reuse what they made of it.
        self.commands = commands if type(commands) is tuple else tuple(commands)
        self.events.start_tick()
        for hook in self._hooks_of("before_tick"):
            hook(self)
        substep_hooks = [h for h, busy in self._hooks_of("after_substep") if busy is None or busy()]
        model, data = self.model, self.data
        if substep_hooks:
            for i in range(self.world.substeps):
                self.substep = i
                mujoco.mj_step(model, data)
                for hook in substep_hooks:
                    hook(self)
        else:  # nothing to do between substeps this tick (no round in flight)
            self.substep = self.world.substeps - 1
            mujoco.mj_step(model, data, self.world.substeps)
        self.tick += 1
        for hook in self._hooks_of("after_tick"):
            hook(self)

    def new_warnings(self) -> dict[str, int]:
        """MuJoCo warnings raised since the last call (name -> count); empty when all is well."""
        counts = self.data.warning.number.tolist()
        if counts == self._warning_counts:
            return {}
        out = {
            name: n - seen
            for name, n, seen in zip(WARNING_NAMES, counts, self._warning_counts, strict=True)
            if n > seen
        }
        self._warning_counts = counts
        return out

    def _call(self, hook: str) -> None:
        for fn in self._hooks_of(hook):
            fn(self)
