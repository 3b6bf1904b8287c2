"""Finite-state-machine agents: the state-machine core, defenders, the clearer, profiles."""

from hpsp.agents.fsm.clearer import Clearer
from hpsp.agents.fsm.core import ANY, State, StateMachine, Transition
from hpsp.agents.fsm.defender import Defender
from hpsp.agents.fsm.policy import FsmPolicy, make_clearer, make_defender, make_policy
from hpsp.agents.fsm.profiles import Profile, load_profile, profile_names

__all__ = [
    "ANY",
    "Clearer",
    "Defender",
    "FsmPolicy",
    "Profile",
    "State",
    "StateMachine",
    "Transition",
    "load_profile",
    "make_clearer",
    "make_defender",
    "make_policy",
    "profile_names",
]
