"""Every generated world steps 10 s with bodies in it: no warnings, no unwanted contacts."""

import numpy as np
import pytest

from hpsp.platform.sim import AgentCommand, Simulation
from hpsp.platform.world import generate_arena, generate_building
from hpsp.platform.world.compile import agents_at_spawns, compile_plan


def worlds():
    for seed in (0, 1, 2):
        yield pytest.param("building", seed, id=f"building-{seed}")
        yield pytest.param("arena", seed, id=f"arena-{seed}")


@pytest.mark.slow
@pytest.mark.parametrize(("kind", "seed"), list(worlds()))
def test_ten_seconds_without_warnings_or_unwanted_contacts(kind, seed):
    plan = generate_building(seed) if kind == "building" else generate_arena(seed)
    names = [s.name for s in plan.spawns]
    chosen = names[:1] + names[4:11] if kind == "building" else names[:8]
    world = compile_plan(plan, agents_at_spawns(plan, chosen))
    sim = Simulation(world)
    rng = np.random.default_rng(seed)
    idle = range(4)  # the first four stand still: they must touch nothing at all
    agent_of = {g: a.index for a in world.agents for g in a.collider_geoms}
    for tick in range(35 * 10):
        commands = [None] * 4 + [
            AgentCommand(
                forward=float(rng.integers(-1, 2)),
                strafe=float(rng.integers(-1, 2)),
                turn=float(rng.integers(-1, 2)),
                jump=bool(rng.random() < 0.02),
            )
            for _ in range(4)
        ]
        sim.step(commands)
        d = sim.data
        for c in d.contact[: d.ncon]:
            agents = {agent_of.get(c.geom1), agent_of.get(c.geom2)} - {None}
            assert agents, "only bodies touch anything: static, doors and panes rest apart"
            assert not agents & set(idle), f"idle body touched something at tick {tick}"
        assert np.isfinite(d.qpos).all()
    assert sim.new_warnings() == {}
    for a in world.agents[:4]:  # idle bodies stand on their spawn
        pos = np.array([sim.data.qpos[a.qpos[k]] for k in "xyz"])
        np.testing.assert_allclose(pos, a.spawn.pos, atol=0.05)
