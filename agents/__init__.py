"""Agents: finite-state-machine agents and the learned MDSL-A agent."""
