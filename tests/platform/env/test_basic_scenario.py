"""The first scenario to learn on: the target stands anywhere along the far end, so that a
routine played blind kills about half the time and pays for it, and one that aims by the
target's place kills every time and earns."""

import numpy as np
import pytest

from hpsp.platform.env.match import Match
from hpsp.platform.env.scenario import load_scenario
from hpsp.platform.env.spaces import action_from_names
from hpsp.platform.world.shooting_range import generate_range

FIRE = action_from_names(weapon="attack")
EPISODES = 40


@pytest.fixture(scope="module")
def match():
    return Match(load_scenario("basic", audio=False, render=False))


def play(m, policy, episodes=EPISODES):
    """(metrics, return, target's y at the start) of each episode of seeds 0..episodes-1."""
    out = []
    for ep in range(episodes):
        m.reset(seed=ep)
        start_y = m.position("target")[1]
        ret, t = 0.0, 0
        while not m.done:
            _, r, _, _, info = m.step({"blue_0": policy(m, t)})
            ret, t = ret + r["blue_0"], t + 1
        out.append((info["blue_0"]["metrics"], ret, start_y))
    return out


def aimer(m, t):
    """Reads the target's place (hidden state, which no learned agent gets): strafes until it
    is straight ahead, then fires. What aiming by sight could score."""
    dy = m.position("target")[1] - m.position("blue_0")[1]
    if abs(dy) < 0.12:
        return FIRE
    return action_from_names(strafe="left" if dy > 0 else "right")  # facing +x: +y is left


def kills(runs):
    return float(np.mean([met["kills"] for met, _, _ in runs]))


def test_the_target_stands_anywhere_along_the_line_drawn_afresh_each_episode(match):
    ys = np.array([y for _, _, y in play(match, lambda m, t: FIRE, 30)])
    assert len(set(np.round(ys, 3))) == len(ys), "a new place every episode"
    assert ys.min() >= 1.0 - 1e-6 and ys.max() <= 5.0 + 1e-6, "on the 4 m line about y = 3"
    assert ys.min() < 1.8 and ys.max() > 4.2, "spread over the whole line"
    assert (ys < 3.0).sum() >= 8 and (ys > 3.0).sum() >= 8, "on both sides of straight ahead"


def sweep(m, t):
    """Blind: strafes to the right end, then back across the line, firing all the way."""
    return action_from_names(strafe="right") if t < 8 else FIRE_LEFT


FIRE_LEFT = action_from_names(strafe="left", weapon="attack")


@pytest.mark.slow
def test_blind_routines_kill_half_the_time_and_pay_for_it_aiming_kills_every_time(match):
    rng = np.random.default_rng(0)
    random = play(match, lambda m, t: rng.integers(0, match.action_space.nvec))
    straight = play(match, lambda m, t: FIRE)
    swept = play(match, sweep)
    aimed = play(match, aimer)
    assert kills(random) <= 0.65, "random play kills often enough to learn from, not always"
    assert kills(swept) <= 0.7, "a rifle fired on the move strays: a sweep misses too"
    assert 0.0 < kills(straight) <= 0.3, "firing straight ahead kills only a near-middle target"
    assert kills(aimed) >= 0.85
    mean_return = {n: np.mean([r for _, r, _ in runs]) for n, runs in
                   {"random": random, "straight": straight, "sweep": swept,
                    "aimed": aimed}.items()}  # fmt: skip
    blind = max(mean_return[n] for n in ("random", "straight", "sweep"))
    assert mean_return["aimed"] > 0 > blind, mean_return
    # The straight shots that kill are those at a target standing near the middle.
    hit_y = [abs(y - 3.0) for met, _, y in straight if met["kills"]]
    assert max(hit_y) < 0.5


def test_a_line_that_does_not_fit_the_range_is_refused_naming_the_parameter():
    with pytest.raises(ValueError, match=r"target_line_m 5\.5 does not fit a 6\.0 m wide range"):
        generate_range(0, width=6.0, targets=1, target_line_m=5.5)


def test_an_action_the_scenario_lacks_is_played_as_none(match):
    """basic has ViZDoom basic's buttons: a turn, a step forward or a jump does nothing."""
    match.reset(seed=3)
    start = match.position("blue_0")
    for _ in range(5):
        match.step({"blue_0": action_from_names(move="forward", turn="left", stance="jump")})
    assert np.allclose(match.position("blue_0"), start, atol=1e-3)
    match.step({"blue_0": action_from_names(strafe="left")})
    assert match.position("blue_0")[1] > start[1] + 0.05, "a strafe to the left (+y) acts"


def test_an_actions_table_naming_no_branch_or_value_is_refused_by_name():
    from hpsp.platform.env.scenario import ScenarioError

    with pytest.raises(ScenarioError, match=r"key 'actions' .*no value \['up'\]"):
        load_scenario("basic", actions={"strafe": ["left", "up"]})
    with pytest.raises(ScenarioError, match=r"key 'actions' .*no action branch \['fly'\]"):
        load_scenario("basic", actions={"fly": ["left"]})
    with pytest.raises(ScenarioError, match="takes a list of value names"):
        load_scenario("basic", actions={"strafe": "left"})
