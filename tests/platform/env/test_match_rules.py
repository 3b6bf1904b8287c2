"""The match's rules and its interface: layouts, respawns, rooms, leaving the world, hooks,
policies' notices and batches, the backend factory."""

import math

import gymnasium as gym
import numpy as np
import pytest

from hpsp.platform.env import backend as backend_module
from hpsp.platform.env.backend import Backend, make_backend
from hpsp.platform.env.dm import HpspDmEnv
from hpsp.platform.env.match import LEFT_WORLD, Match
from hpsp.platform.env.parallel import parallel_env
from hpsp.platform.env.scenario import load_scenario
from hpsp.platform.env.spaces import action_from_names

IDLE = action_from_names()
QUIET = {"audio": False, "render": False}


def test_the_layout_follows_from_the_episode_index_alone():
    # Two workers playing every other episode of regenerate_every = 3 must see the layouts one
    # process playing them all in order sees: episode k plays on layout k // 3.
    s = load_scenario("arena-deathmatch", regenerate_every=3, time_limit_s=1.0, **QUIET)
    in_order = Match(s)
    layouts = []
    for k in range(8):
        in_order.reset(seed=k)
        layouts.append(in_order.plan.seed)
    assert layouts == [0, 0, 0, 1, 1, 1, 2, 2]
    odd = Match(s)
    for k in (1, 3, 5, 7):
        odd.reset(seed=k, episode=k)
        assert odd.plan.seed == layouts[k], f"episode {k}"
    env = gym.make("hpsp.platform.env:hpsp/ArenaDeathmatch-v0", regenerate_every=3, **QUIET)
    env.reset(seed=0, options={"episode": 7})
    assert env.unwrapped.match.plan.seed == 2
    with pytest.raises(ValueError, match="episode must be a non-negative integer"):
        odd.reset(seed=0, episode=-1)


def test_a_respawn_gives_the_slot_its_own_health_and_armour_after_the_delay_rounded_up():
    s = load_scenario(
        "arena-deathmatch",
        frame_skip=1,
        respawn_delay_s=0.3,  # 10.5 ticks: back on the 11th, never early
        policies={"red": "idle"},
        **QUIET,
    )
    slots = [
        type(sp)(**{**sp.__dict__, "health": 60.0, "armour": 25.0}) if sp.name == "red" else sp
        for sp in s.slots
    ]
    m = Match(type(s)(**{**s.__dict__, "slots": tuple(slots)}))
    m.reset(seed=0)
    red = m.index["red_0"]
    assert (m.combat.health[red], m.combat.armour[red]) == (60.0, 25.0)
    m.combat.kill(m.sim, red)
    died = m.sim.tick
    while not m.sim.alive[red]:
        m.step({"blue_0": IDLE})
        assert m.sim.tick - died <= 11
    assert m.sim.tick - died == 11
    assert (m.combat.health[red], m.combat.armour[red]) == (60.0, 25.0)


def test_only_the_clearing_team_clears_rooms():
    m = Match(load_scenario("building-clearance", policies={"red": "idle"}, **QUIET))
    m.reset(seed=0)
    m.step({"blue_0": IDLE})
    # Every defender stands alone in a room, and none of those counts as cleared for them.
    assert all(m.metrics(n)["rooms_cleared"] == 0 for n in m.slot_names if n != "blue_0")
    room = next(r for r in m.rooms.rooms if all(not r.holds(m.position(j)) for j in (1, 2, 3)))
    m.combat.respawn(m.sim, 0, room.center, 0.0)
    m.step({"blue_0": IDLE})
    assert m.metrics("blue_0")["rooms_cleared"] == 1
    assert all(m.metrics(n)["rooms_cleared"] == 0 for n in m.slot_names if n != "blue_0")


def test_a_ground_rooms_slot_starts_in_a_room_of_the_ground_floor():
    m = Match(load_scenario("building-ground-floor", **QUIET))
    floors = set()
    for seed in range(6):
        m.reset(seed=seed)
        spawn = min(m.plan.spawns, key=lambda s: np.linalg.norm(np.subtract(s.pos, m.position(1))))
        assert spawn.floor == 0 and spawn.room.startswith("f0_") and "corridor" not in spawn.room
        floors.update(s.floor for s in m.plan.spawns)
    assert floors == {0, 1, 2, 3}, "the other floors have room spawns it was kept from"


@pytest.mark.slow
def test_the_one_defender_stage_posts_its_defender_on_any_floor_of_a_new_layout():
    m = Match(load_scenario("building-one-defender", **QUIET))
    floors, layouts = set(), set()
    for seed in range(12):
        m.reset(seed=seed)
        spawn = min(m.plan.spawns, key=lambda s: np.linalg.norm(np.subtract(s.pos, m.position(1))))
        assert "corridor" not in spawn.room and spawn.room.startswith(f"f{spawn.floor}_")
        floors.add(spawn.floor)
        layouts.add(m.plan.seed)
    assert len(floors) >= 3 and 0 in floors and max(floors) >= 2, floors
    assert len(layouts) == 12, "a new layout each episode"


def test_a_body_that_walks_off_the_world_dies_with_the_reason():
    m = Match(load_scenario("building-clearance", policies={"red": "idle"}, **QUIET))
    m.reset(seed=0)
    # The ground slab reaches 40 m beyond the footprint; step off its far edge.
    edge_x = m.plan.bounds[2] + 40.0
    m.combat.respawn(m.sim, 0, (edge_x - 1.0, 8.0, 0.0), 0.0)
    walk = action_from_names(move="forward")
    for _ in range(200):
        _, _, term, trunc, info = m.step({"blue_0": walk})
        if term["blue_0"] or trunc["blue_0"]:
            break
    assert term["blue_0"] and not trunc["blue_0"]
    assert info["blue_0"]["death_cause"] == LEFT_WORLD and info["blue_0"]["died"]
    metrics = info["blue_0"]["metrics"]
    assert metrics["left_world"] == 1 and metrics["outcome"] == "failure"
    assert m.position(0)[2] > -20.0, "removed soon after leaving, not after falling for ever"


def test_step_before_reset_is_a_clear_error_and_the_match_is_whole_from_construction():
    m = Match(load_scenario("shooting-range", **QUIET))
    with pytest.raises(RuntimeError, match=r"step\(\) before reset\(\)"):
        m.step({"blue_0": IDLE})
    assert m.metrics("blue_0")["kills"] == 0 and m.done and m.world is not None


def test_tick_hooks_run_every_tick_and_stay_attached_through_a_new_layout():
    m = Match(load_scenario("arena-deathmatch", regenerate_every=1, time_limit_s=0.5, **QUIET))
    seen = []
    m.add_hook("tick", lambda match: seen.append((match.plan.seed, match.sim.tick)))
    ends = []
    m.add_hook("episode_end", lambda match: ends.append(match.outcome))
    for episode in range(2):
        m.reset(seed=episode)
        while not m.done:
            m.step({"blue_0": IDLE})
    ticks_per_episode = math.ceil(0.5 * 35 / 4) * 4
    assert [t for _, t in seen] == list(range(1, ticks_per_episode + 1)) * 2
    assert {seed for seed, _ in seen} == {0, 1}, "the hook saw both layouts"
    assert ends == ["timeout", "timeout"]
    with pytest.raises(ValueError, match="unknown hook event"):
        m.add_hook("substep", print)


class Recorder:
    """A policy that stands still and writes down what the match tells it."""

    reads = "observation"

    def __init__(self, log, batch=None):
        self.log, self.batch = log, batch

    def reset(self, seed=None):
        self.log.append("reset")

    def act(self, observation):
        self.log.append("act")
        return IDLE

    def on_death(self):
        self.log.append("death")

    def on_respawn(self):
        self.log.append("respawn")

    def on_episode_end(self, metrics):
        self.log.append(f"end {metrics['deaths']}")


def test_policies_hear_their_death_their_respawn_and_the_episode_end():
    log = []
    s = load_scenario("arena-deathmatch", time_limit_s=3.0, policies={"red": "idle"}, **QUIET)
    m = Match(s, policies={"red_1": Recorder(log)})
    m.reset(seed=0)
    m.combat.kill(m.sim, m.index["red_1"])
    while not m.done:
        m.step({"blue_0": IDLE})
    events = [e for e in log if e != "act"]
    assert events == ["reset", "death", "respawn", "end 1"]
    # Dead for a second (respawn_delay_s = 1): no act while dead.
    assert log.count("act") == m.steps - math.ceil(35 / 4)


class Batch:
    def __init__(self):
        self.calls = []

    def act_batch(self, requests):
        self.calls.append([p.slot for p, _ in requests])
        return [action_from_names(turn="left") for _ in requests]


def test_policies_sharing_a_batch_actor_are_asked_together_once_a_step():
    batch = Batch()
    policies = {}
    for name in ("red_0", "red_2"):
        policies[name] = Recorder([], batch)
        policies[name].slot = name
    s = load_scenario("arena-deathmatch", policies={"red": "idle"}, **QUIET)
    m = Match(s, policies=policies)
    m.reset(seed=0)
    yaw = [m.sim.data.qpos[m.world.agents[m.index[n]].qpos["yaw"]] for n in ("red_0", "red_1")]
    for _ in range(3):
        m.step({"blue_0": IDLE})
    assert batch.calls == [["red_0", "red_2"]] * 3
    assert all(p.log == ["reset"] for p in policies.values()), "act_batch, not act"
    after = [m.sim.data.qpos[m.world.agents[m.index[n]].qpos["yaw"]] for n in ("red_0", "red_1")]
    assert after[0] > yaw[0] + 0.5 and after[1] == pytest.approx(yaw[1])


def test_given_policies_are_checked():
    s = load_scenario("arena-deathmatch", **QUIET)
    with pytest.raises(ValueError, match="slot 'blue_0' is learned"):
        Match(s, policies={"blue_0": Recorder([])})
    with pytest.raises(ValueError, match="unknown slot 'green'"):
        Match(s, policies={"green": Recorder([])})


BUILT: list[str] = []


class CountedMatch(Match):
    def __init__(self, scenario, **options):
        BUILT.append(scenario.name)
        super().__init__(scenario, **options)


def test_every_face_builds_its_scenario_through_the_backend_factory(monkeypatch):
    monkeypatch.setitem(backend_module.BACKENDS, "range", f"{__name__}:CountedMatch")
    BUILT.clear()
    gym.make("hpsp.platform.env:hpsp/ShootingRange-v0", **QUIET).close()
    parallel_env("shooting-range", **QUIET).close()
    HpspDmEnv("shooting-range", **QUIET).close()
    assert BUILT == ["shooting-range"] * 3
    m = make_backend(load_scenario("shooting-range", **QUIET))
    assert isinstance(m, Backend) and isinstance(m, CountedMatch)
    monkeypatch.delitem(backend_module.BACKENDS, "range")
    with pytest.raises(ValueError, match="no backend for world 'range'"):
        make_backend(load_scenario("shooting-range", **QUIET))


def test_human_rendering_is_refused_with_what_works_instead():
    with pytest.raises(ValueError, match="render_mode='rgb_array'"):
        gym.make("hpsp.platform.env:hpsp/ShootingRange-v0", render_mode="human")
    env = gym.make("hpsp.platform.env:hpsp/ShootingRange-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (240, 320, 3) and frame.std() > 5
    np.testing.assert_array_equal(frame, env.render())
    env.close()


def test_a_policy_factory_is_told_the_spaces_and_names_of_its_slot(install_policies):
    install_policies(
        "ctxagents",
        "import numpy as np\n"
        "class Probe:\n"
        "    reads = 'observation'\n"
        "    def __init__(self, context): self.context = context\n"
        "    def reset(self, seed=None): pass\n"
        "    def act(self, obs): return np.zeros(7, np.int64)\n"
        "def make(arg, context): return Probe(context)\n",
        {"ctxprobe": "ctxagents:make"},
    )
    m = Match(load_scenario("arena-deathmatch", policies={"red_2": "ctxprobe"}, **QUIET))
    ctx = m.policies["red_2"].context
    assert ctx.slot == "red_2" and ctx.team == "red" and ctx.frame_skip == 4
    assert ctx.observation_space == m.observation_space and ctx.action_space == m.action_space
    assert ctx.feature_names[2] == "health" and ctx.action_names[0] == "move"
    assert "red_2" in m.observed, "a policy that reads observations gets them rendered"
