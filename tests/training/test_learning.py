"""A3C learns a skill, not only a number: after a short run on the basic scenario the trained
policy (greedy) hits and kills the target clearly more often than a random policy on the same
seeds, and fires less.

Measured over three training seeds (docs/learning/README.md, docs/learning/basic.sh), on these
200 seeds, against random play's 0.20 kills and 0.23 hits an episode: two runs killed (and
hit) 0.35 (paired difference in hits +0.12, 95% interval +0.05 to +0.19), having learnt the
middle post every time and seldom a side one; the third killed 0.715, having learnt all three.

"""

import pytest

from hpsp.platform.env.scenario import load_scenario
from hpsp.training.a3c.config import make_config
from hpsp.training.a3c.trainer import train
from hpsp.training.compare import compare

# The run this test makes, as docs/learning/basic.sh measures it.
LEARNING_RUN = {"scenario": "basic", "workers": 2, "frames": 300_000, "eval_episodes": 0}
EVALUATION_SEED = 900_000  # evaluation seeds, never a training seed (those are drawn at random)
TRIALS = 200


@pytest.mark.slow
def test_a_short_a3c_run_hits_and_kills_more_than_random_play(tmp_path):
    train(make_config(**LEARNING_RUN, seed=0), tmp_path, progress=False)
    doc = compare(load_scenario("basic"), "blue_0", "random", f"ckpt:{tmp_path}/latest.pt",
                  trials=TRIALS, seed=EVALUATION_SEED, workers=2)  # fmt: skip
    random, trained = (doc["summaries"][side]["figures"] for side in ("A", "B"))
    for figure in ("hits", "kills"):  # more than random play, beyond chance (paired, 95%)
        gain = doc["differences"][figure]["absolute"]
        assert gain["ci_low"] > 0, (figure, random[figure], trained[figure])
    assert trained["kills"]["mean"] >= 1.4 * random["kills"]["mean"]
    assert trained["ammo_used"]["mean"] < random["ammo_used"]["mean"], "and it fires less"
