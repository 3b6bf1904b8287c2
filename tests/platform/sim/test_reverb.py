"""Room reverberation: Sabine decay from the room's size and materials, only indoors."""

import math

import numpy as np
import pytest

from hpsp.platform.sim.acoustics import Acoustics
from hpsp.platform.sim.events import Event
from hpsp.platform.sim.reverb import room_acoustics
from hpsp.platform.sim.simulation import Simulation
from hpsp.platform.world.body import AgentSpec
from hpsp.platform.world.compile import compile_plan
from hpsp.platform.world.materials import default_materials
from hpsp.platform.world.plan import Plan, Room, Surface

W, D, H, T = 6.0, 5.0, 2.8, 0.2  # room interior, wall thickness


def room_plan(wall: str, ceiling: bool = True) -> Plan:
    s = [
        Surface("floor", "floor", (W / 2, D / 2, -0.1), (W / 2 + T, D / 2 + T, 0.1), "concrete", 0)
    ]
    if ceiling:
        s.append(
            Surface(
                "ceiling",
                "roof",
                (W / 2, D / 2, H + 0.1),
                (W / 2 + T, D / 2 + T, 0.1),
                "concrete",
                0,
            )
        )
    s += [
        Surface("s", "wall", (W / 2, -T / 2, H / 2), (W / 2 + T, T / 2, H / 2), wall, 0),
        Surface("n", "wall", (W / 2, D + T / 2, H / 2), (W / 2 + T, T / 2, H / 2), wall, 0),
        Surface("w", "wall", (-T / 2, D / 2, H / 2), (T / 2, D / 2, H / 2), wall, 0),
        Surface("e", "wall", (W + T / 2, D / 2, H / 2), (T / 2, D / 2, H / 2), wall, 0),
    ]
    return Plan(
        "arena",
        0,
        {},
        3.0,
        1,
        (-T, -T, W + T, D + T),
        s,
        rooms=[Room("room", 0, "room", 0.0, 0.0, W, D, 0.0)],
    )


def test_rt60_follows_sabine_from_the_materials_table():
    m = default_materials()
    for wall in ("brick", "drywall"):
        (room,) = room_acoustics(compile_plan(room_plan(wall)))
        a = W * D * 2 * m["concrete"].absorption + 2 * (W + D) * H * m[wall].absorption
        assert room.absorption_m2 == pytest.approx(a, rel=1e-6)
        assert room.rt60_s == pytest.approx(min(0.161 * W * D * H / a, 3.0), rel=1e-6)
    brick, drywall = (room_acoustics(compile_plan(room_plan(w)))[0] for w in ("brick", "drywall"))
    assert drywall.rt60_s < brick.rt60_s, "absorbent walls die away sooner"
    assert room_acoustics(compile_plan(room_plan("brick", ceiling=False))) == []


def tail_energy(world, reverb=True):  # scenarios turn reverb on; Acoustics' default is off
    ac = Acoustics(world, reverb=reverb, record=True)
    sim = Simulation(world, [ac])
    sim.events.start_tick()
    # A door banging: loud enough to ring, quiet enough that the limiter stays out of it.
    sim.events.add(Event(0, "door", (4.5, 2.5, 1.6), source=-1, material="wood"))
    sim.tick = 1
    ac.after_tick(sim)
    for t in range(2, 36):  # a second of sound
        sim.events.start_tick()
        sim.tick = t
        ac.after_tick(sim)
    audio = ac.episode_audio(0).astype(np.float64)
    rate = ac.rate_hz
    window = [
        float((audio[:, int(a * rate) : int(b * rate)] ** 2).sum())
        for a, b in ((0.2, 0.4), (0.4, 0.6), (0.6, 0.8))
    ]
    return window


def test_a_shot_indoors_rings_and_dies_away_outdoors_it_does_not():
    indoors = compile_plan(room_plan("brick"), [AgentSpec("ear", (1.5, 2.5, 0.0), 0.0)])
    early, middle, late = tail_energy(indoors)
    assert early > middle > late > 0.0
    (room,) = room_acoustics(indoors)
    # Energy falls 60 dB per RT60: 0.2 s windows differ by 60 * 0.2 / RT60 dB, give or take.
    expected_db = 60.0 * 0.2 / room.rt60_s
    assert 10 * math.log10(early / middle) == pytest.approx(expected_db, abs=2.0)
    dry = tail_energy(indoors, reverb=False)  # the door's own sound, without the room
    assert all(wet > 10 * d for wet, d in zip((early, middle, late), dry, strict=True))
    no_roof = compile_plan(room_plan("brick", ceiling=False), [AgentSpec("ear", (1.5, 2.5, 0.0))])
    assert tail_energy(no_roof) == dry, "open to the sky: no tail"
