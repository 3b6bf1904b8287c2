"""A3C learns to look: after a short run on basic (the target anywhere along the far end, where
a routine played blind kills about half the time) the trained policy kills the target on
unseen seeds, greedy and sampled, and with its image held at one fixed frame its kills fall to
at most half of them, below random play's: it aims by what it sees (the probe, ``hpsp probe``).

Measured over three training seeds (``bash docs/learning/basic.sh 0 1 2``, this test's run:
600k frames, 2 workers, 4.6-5.1 min of training beside other work; docs/learning/README.md),
on these 200 seeds, random play killing 0.52 an episode:

| training seed | kills, greedy / sampled | image held: greedy / sampled |
|---|---|---|
| 0 | 1.000 / 1.000 | 0.000 / 0.005 |
| 1 | 1.000 / 1.000 | 0.330 / 0.330 |
| 2 | 1.000 / 1.000 | 0.000 / 0.005 |

Every seed learnt to kill by 200-250k frames. Held at the reference frame (its target on the
left), seeds 0 and 2 strafe left and never fire: they fire only once aligned. Seed 1 still
fires on the way, so with its image held it sweeps left firing and kills the targets it
crosses: 0.330, what a blind sweep to the left kills on these seeds, and about the most a policy
that looks can kill with that frame held (CI's run of seed 0 learnt seed 1's habit and killed
0.335 held, sampled). The test's bound, half the kills (0.5), lies between that sweep and random
play's 0.52: a policy that kills as well blind fails it, one that looks passes it by 33 kills
in 200 episodes.
"""

import pytest

from hpsp.platform.env.scenario import load_scenario
from hpsp.training.a3c.config import make_config
from hpsp.training.a3c.trainer import train
from hpsp.training.probe import ProbeSpec, probe

# The run this test makes, as docs/learning/basic.sh measures it.
LEARNING_RUN = {"scenario": "basic", "workers": 2, "frames": 600_000, "eval_episodes": 0}
EVALUATION_SEED = 900_000  # evaluation seeds, never a training seed (those are drawn at random)
TRIALS = 200
KILLS = 0.8  # an episode, at least, greedy and sampled
HELD_SHARE = 1 / 2  # the image held fixed: at most this share of those kills


@pytest.mark.slow
def test_a_short_a3c_run_kills_by_sight_on_unseen_seeds(tmp_path):
    train(make_config(**LEARNING_RUN, seed=0), tmp_path, progress=False)
    basic = load_scenario("basic")
    for mode in ("", "?sample"):
        spec = ProbeSpec(f"ckpt:{tmp_path}/latest.pt{mode}", inputs=("rgb",), trials=TRIALS,
                         seed=EVALUATION_SEED, workers=2)  # fmt: skip
        doc = probe(spec, basic, tmp_path / f"probe{mode[1:]}")
        kills = doc["as_is"]["kills"]["mean"]
        held = doc["held"]["rgb"]["figures"]["kills"]["mean"]
        assert kills >= KILLS, (mode, kills, held)
        assert held <= HELD_SHARE * kills, (mode, kills, held)
