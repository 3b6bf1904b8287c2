"""The probe shows what a policy uses: holding an input the policy ignores changes nothing,
holding the one it is wired to changes its figures, and bad specs are refused by name."""

import json

import numpy as np
import pytest

from hpsp.platform.env.scenario import load_scenario
from hpsp.training.probe import ProbeSpec, check_probe, probe, probe_table, write_probe

# Two policies that read observations. Both turn their back to the target and strafe on a
# fixed schedule (so that no shot kills: each only costs its round); one fires while its view
# changes (wired to the image alone), the other only in the last 6 s of the episode (wired to
# the features' time left alone).
POLICIES = """
import numpy as np
from hpsp.platform.env.features import FEATURE_INDEX
from hpsp.platform.env.spaces import action_from_names

class Schedule:
    reads = "observation"
    def reset(self, seed=None):
        self.t, self.last = 0, None
    def action(self, fire):
        self.t += 1
        if self.t == 1:
            return action_from_names(stance="turn180")
        strafe = "left" if (self.t // 6) % 2 == 0 else "right"
        return action_from_names(strafe=strafe, weapon="attack" if fire else "none")

class Looks(Schedule):
    def act(self, obs):
        moved = self.last is not None and not np.array_equal(obs["rgb"], self.last)
        self.last = obs["rgb"].copy()
        return self.action(moved)

class Clock(Schedule):
    def act(self, obs):
        late = obs["features"][FEATURE_INDEX["time_left_s"]] < 6.0
        return self.action(late)

def looks(arg, ctx): return Looks()
def clock(arg, ctx): return Clock()
"""
TRIALS = 12


@pytest.fixture
def scenario(install_policies):
    install_policies("probed", POLICIES, {"looks": "probed:looks", "clock": "probed:clock"})
    return load_scenario("basic", time_limit_s=8.0, actions={})  # every action: turn180 too


def differences(doc, key):
    return doc["held"][key]["differences"]


@pytest.mark.slow
def test_holding_an_input_the_policy_ignores_changes_nothing_and_its_own_input_shows(
    scenario, tmp_path
):
    doc = probe(ProbeSpec("looks", "custom", trials=TRIALS), scenario, tmp_path)
    assert set(doc["held"]) == {"rgb", "audio", "features"}, "basic gives no route hint"
    for key in ("audio", "features"):  # not read: the very same episodes
        for name in ("kills", "hits", "return"):
            d = differences(doc, key)[name]
            assert d["mean"] == 0.0 and d["ci_low"] <= 0.0 <= d["ci_high"], (key, name, d)
    # Its image held, the view never changes, so it never fires: no rounds paid for.
    d = differences(doc, "rgb")["return"]
    assert d["ci_low"] > 0, d
    assert doc["as_is"]["kills"]["mean"] == doc["held"]["rgb"]["figures"]["kills"]["mean"] == 0


def test_a_policy_wired_to_the_time_left_shows_the_features_alone(scenario, tmp_path):
    doc = probe(
        ProbeSpec("clock", "custom", trials=TRIALS, inputs=("rgb", "features")), scenario, tmp_path
    )
    assert set(doc["held"]) == {"rgb", "features"}
    rgb = differences(doc, "rgb")["return"]
    assert rgb["mean"] == 0.0 and rgb["ci_low"] <= 0.0 <= rgb["ci_high"]
    # The features held at the episode's start: the time left never falls, it never fires.
    assert differences(doc, "features")["return"]["ci_low"] > 0
    paths = write_probe(doc, tmp_path)
    summary = json.loads(paths["json"].read_text())
    assert summary["seeds"] == [900_000, 900_000 + TRIALS - 1]
    assert summary["reference_seed"] == 900_000 + TRIALS, "outside the trials"
    assert paths["figure"].stat().st_size > 1000
    rows = paths["csv"].read_text().splitlines()
    assert len(rows) == 1 + 3 * TRIALS  # as is, rgb held, features held
    table = probe_table(doc)
    assert "features: first values" in table and "d return" in table


def test_the_held_values_are_the_reference_episodes_first_frame_silence_and_features(
    scenario, tmp_path
):
    checked = check_probe(ProbeSpec("looks", "custom", trials=3, reference_seed=5), scenario)
    v = checked.values
    assert v["rgb"].shape == (84, 84, 3) and v["rgb"].std() > 0, "a real frame, not black"
    assert not v["audio"].any()
    probe(checked, None, tmp_path)
    with np.load(tmp_path / "held.npz") as held:
        assert np.array_equal(held["rgb"], v["rgb"])


@pytest.mark.parametrize(
    "spec, message",
    [
        (dict(policy="looks", in_="nobody"), "in_: must be one of"),
        (dict(policy="fsm:hard"), "policy: 'fsm:hard' reads no observation"),
        (dict(policy="looks", trials=5, reference_seed=900_002), "reference_seed: \\(900002\\)"),
        (dict(policy="nonesuch"), "policy: "),
    ],
)
def test_a_probe_that_cannot_be_played_is_refused_before_any_episode(scenario, spec, message):
    with pytest.raises(ValueError, match=message):
        check_probe(ProbeSpec(**spec, scenario="custom"), scenario)


def test_a_spec_naming_an_unknown_or_repeated_input_is_refused():
    with pytest.raises(ValueError, match="inputs: names each input at most once"):
        ProbeSpec("looks", "custom", inputs=("rgb", "rgb"))
    with pytest.raises(ValueError, match="parameter 'inputs' must be names from"):
        ProbeSpec("looks", "custom", inputs=("depth",))
    with pytest.raises(ValueError, match="parameter 'trials'"):
        ProbeSpec("looks", "custom", trials=0)
