"""The first scenario to learn on: random play hits by chance, and hitting pays for the shots."""

import numpy as np

from hpsp.platform.env.match import Match
from hpsp.platform.env.scenario import load_scenario
from hpsp.platform.env.spaces import action_from_names

FIRE = action_from_names(weapon="attack")


def play(m, policy, episodes):
    out = []
    for ep in range(episodes):
        m.reset(seed=ep)
        post = m.position("target")[1]
        ret = 0.0
        while not m.done:
            _, r, _, _, info = m.step({"blue_0": policy(m)})
            ret += r["blue_0"]
        out.append((info["blue_0"]["metrics"], ret, post))
    return out


def test_random_play_hits_now_and_then_on_every_post_and_a_hit_pays_for_the_shots():
    m = Match(load_scenario("basic", audio=False, render=False))
    rng = np.random.default_rng(0)
    runs = play(m, lambda _: rng.integers(0, m.action_space.nvec), 40)
    posts = {round(y, 2) for _, _, y in runs}
    assert len(posts) == 3, "the target stands on each of the three posts"
    kills = sum(met["kills"] for met, _, _ in runs)
    assert 2 <= kills <= 30, "chance hits: learnable from random play, not given away"
    # Firing straight ahead kills the target on the middle post, and that episode pays.
    fire = play(m, lambda _: FIRE, 12)
    middle = [(met, ret) for met, ret, y in fire if abs(y - 3.0) < 0.1]
    sides = [(met, ret) for met, ret, y in fire if abs(y - 3.0) >= 0.1]
    assert middle and all(met["outcome"] == "success" for met, _ in middle)
    assert all(met["kills"] == 0 for met, _ in sides)
    assert min(ret for _, ret in middle) > 0 > max(ret for _, ret in sides)


def test_one_turn_step_then_a_shot_kills_the_target_on_either_side_post():
    m = Match(load_scenario("basic", audio=False, render=False))
    turns = {"left": action_from_names(turn="left"), "right": action_from_names(turn="right")}
    seen = set()
    for ep in range(20):
        m.reset(seed=ep)
        post = m.position("target")[1]
        if abs(post - 3.0) < 0.1:
            continue
        side = "left" if post > 3.0 else "right"  # the shooter faces +x: +y is on its left
        seen.add(side)
        m.step({"blue_0": turns[side]})
        while not m.done:
            _, _, _, _, info = m.step({"blue_0": FIRE})
        assert info["blue_0"]["metrics"]["outcome"] == "success", (ep, side)
        assert info["blue_0"]["metrics"]["shots"] <= 3
    assert seen == {"left", "right"}


def test_a_fan_that_does_not_fit_the_range_is_refused_by_name():
    import pytest

    from hpsp.platform.world.shooting_range import generate_range

    with pytest.raises(ValueError, match=r"target_fan_deg 40.0 puts target0 at y = -0.78 m"):
        generate_range(0, length=8.0, width=6.0, targets=3, target_fan_deg=40.0)
