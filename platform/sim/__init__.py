"""The simulation core: the stepper and its systems (locomotion, rendering, later combat, sound)."""

from hpsp.platform import glsetup  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
from hpsp.platform.sim.commands import AgentCommand
from hpsp.platform.sim.events import Event, EventLog
from hpsp.platform.sim.locomotion import Locomotion
from hpsp.platform.sim.simulation import Simulation, System

__all__ = ["AgentCommand", "Event", "EventLog", "Locomotion", "Simulation", "System"]
