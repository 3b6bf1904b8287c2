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

Every seed learnt to kill by 200-250k frames. With its image held, a policy plays one routine
whatever the frame (held at the first frames of seeds 900201-900203, the target right, left of
the middle and straight ahead, seed 1 kills 0.330 and seed 0 0.000 each time, greedy): seeds 0
and 2 strafe and never fire, since they fire only once aligned; seed 1 fires on its way, so held
it sweeps left firing and kills the targets it crosses, 0.330, what a blind left sweep kills on
these seeds. CI's run of seed 0, on another machine, learnt seed 1's habit (0.335 held,
sampled). So the bound is half the kills, not a third: between that sweep and random play's
0.52, a policy that kills as well blind fails it, and one that looks passes it by 33 kills in
200 episodes.
"""

import pytest

from hpsp.training.a3c.config import make_config
from hpsp.training.a3c.trainer import train
from hpsp.training.probe import ProbeSpec, probe_policy

# The run this test makes, as docs/learning/basic.sh measures it.
LEARNING_RUN = {
    "algo": "a3c",
    "scenario": "basic",
    "workers": 2,
    "frames": 600_000,
    "eval_episodes": 0,
}
EVALUATION_SEED = 900_000  # evaluation seeds, never a training seed (those are drawn at random)
TRIALS = 200
KILLS = 0.8  # an episode, at least, greedy and sampled
HELD_SHARE = 1 / 2  # the image held fixed: at most this share of those kills


@pytest.mark.slow
def test_a_short_a3c_run_kills_by_sight_on_unseen_seeds(tmp_path):
    train(make_config(**LEARNING_RUN, seed=0), tmp_path, progress=False)
    for mode in ("", "?sample"):
        spec = ProbeSpec(f"ckpt:{tmp_path}/latest.pt{mode}", "basic", inputs=("rgb",),
                         trials=TRIALS, seed=EVALUATION_SEED, workers=2,
                         out=tmp_path / f"probe{mode[1:]}")  # fmt: skip
        doc = probe_policy(spec, progress=False)["probe"]
        kills = doc["as_is"]["kills"]["mean"]
        held = doc["held"]["rgb"]["figures"]["kills"]["mean"]
        assert kills >= KILLS, (mode, kills, held)
        assert held <= HELD_SHARE * kills, (mode, kills, held)
