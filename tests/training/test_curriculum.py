"""Curricula: a file's stages checked, the promotion by the kills of a stage's own episodes,
and a run that goes on through its stages, logs each episode's, and resumes in its stage."""

import csv

import pytest
import torch

from hpsp.training.a3c.config import make_config
from hpsp.training.a3c.curriculum import (
    Curriculum,
    CurriculumError,
    Promotion,
    Stage,
    load_curriculum,
)
from hpsp.training.a3c.runfolder import load_training_checkpoint
from hpsp.training.a3c.trainer import train
from hpsp.training.specs import SpecError

SMALL = {"workers": 1, "envs_per_worker": 2, "render": False, "memory_steps": 2, "n_steps": 10,
         "eval_episodes": 0}  # fmt: skip


def write(path, text):
    path.write_text(text)
    return path


def basic_stages(tmp_path, window=2, first_bar=0.0):
    """Three stages of basic's spaces: basic, then shorter episodes, then basic again."""
    short = write(tmp_path / "short.toml", 'extends = "basic"\nname = "basic-short"\n'
                  "time_limit_s = 2.0\n")  # fmt: skip
    return write(
        tmp_path / "c.toml",
        f"""name = "c"
window_episodes = {window}
[[stages]]
scenario = "basic"
promote_kills = {first_bar}
[[stages]]
scenario = "{short}"
promote_kills = 0.0
[[stages]]
scenario = "basic"
""",
    )


def test_the_shipped_curriculum_loads_and_leads_to_the_deathmatchs_bots():
    c = load_curriculum("arena-fighter")
    assert c.scenarios == ("arena-fighter-1", "arena-fighter-2", "arena-fighter-3")
    assert [s.promote_kills is None for s in c.stages] == [False, False, True]


@pytest.mark.parametrize("stages, message", [
    ('[[stages]]\nscenario = "basic"\n[[stages]]\nscenario = "basic"\n',
     r"stages\[0\] \('basic'\) needs promote_kills"),
    ('[[stages]]\nscenario = "basic"\npromote_kills = 1.0\n', r"stages\[0\] .* is the last"),
    ('[[stages]]\nscenario = "basic"\npromote = 1.0\n', "promote"),
    ("", "stages"),
])  # fmt: skip
def test_a_malformed_curriculum_is_refused_naming_its_key(tmp_path, stages, message):
    path = write(tmp_path / "bad.toml", f'name = "bad"\n{stages}')
    with pytest.raises(CurriculumError, match=message):
        load_curriculum(path)
    with pytest.raises(ValueError, match=r"unknown curriculum 'nope'; curricula: .*arena-fighter"):
        load_curriculum("nope")


def test_a_stage_is_earned_by_the_mean_kills_of_its_own_last_episodes():
    c = Curriculum("c", (Stage("a", 1.0), Stage("b", 2.0), Stage("c")), window_episodes=3)
    p = Promotion(c)
    assert [p.episode(0, k) for k in (0, 1, 1, 2)] == [False, False, False, True]
    assert p.stage == 1 and p.mean_kills() != p.mean_kills(), "the new stage starts afresh"
    assert not p.episode(0, 99), "an episode of the stage before counts for nothing"
    assert [p.episode(1, 2) for _ in range(3)] == [False, False, True] and p.stage == 2
    assert not any(p.episode(2, 50) for _ in range(10)), "the last stage is played to the end"


def test_a_curriculum_and_a_mix_are_refused_together_and_a_bad_stage_by_name(tmp_path):
    with pytest.raises(SpecError, match=r"^curriculum: a run trains in a curriculum's stages or"):
        make_config(curriculum="arena-fighter", mix=("basic",), scenario="arena-deathmatch")
    from hpsp.training.a3c.config import check_scenarios

    with pytest.raises(SpecError, match=r"^curriculum: unknown curriculum"):
        check_scenarios(make_config(curriculum="nope"))
    skip = write(tmp_path / "skip.toml", 'extends = "basic"\nname = "basic-2"\nframe_skip = 2\n')
    other = write(tmp_path / "c.toml", 'name = "c"\n[[stages]]\nscenario = "basic"\n'
                  f'promote_kills = 1.0\n[[stages]]\nscenario = "{skip}"\n')  # fmt: skip
    with pytest.raises(
        ValueError, match="parameter 'curriculum': scenario 'basic-2' has another observation space"
    ):
        train(make_config(curriculum=str(other), frames=100, **SMALL), tmp_path / "r",
              progress=False)  # fmt: skip


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_a_run_goes_through_its_stages_logs_each_episodes_and_resumes_in_its_stage(tmp_path):
    curriculum = basic_stages(tmp_path)
    cfg = make_config(curriculum=str(curriculum), frames=2400, **SMALL)
    train(cfg, tmp_path / "r", progress=False)
    episodes = rows(tmp_path / "r" / "episodes.csv")
    stages = [int(e["stage"]) for e in episodes]
    assert stages[:2] == [0, 0] and set(stages) == {0, 1, 2}, "two episodes, then on"
    assert stages == sorted(stages), "a stage once left is not played again"
    names = {int(e["stage"]): e["scenario"] for e in episodes}
    assert names == {0: "basic", 1: "basic-short", 2: "basic"}
    saved, _ = load_training_checkpoint(tmp_path / "r")
    assert saved["stage"] == 2
    train(make_config(curriculum=str(curriculum), frames=saved["frames"] + 800, **SMALL),
          tmp_path / "r", resume=True, progress=False)  # fmt: skip
    later = rows(tmp_path / "r" / "episodes.csv")[len(episodes) :]
    assert later and {int(e["stage"]) for e in later} == {2}, "resumed in its stage"


@pytest.mark.slow
def test_a_stage_not_earned_is_played_on(tmp_path):
    curriculum = basic_stages(tmp_path, window=2, first_bar=1000.0)
    train(make_config(curriculum=str(curriculum), frames=1600, **SMALL), tmp_path / "r",
          progress=False)  # fmt: skip
    assert {e["stage"] for e in rows(tmp_path / "r" / "episodes.csv")} == {"0"}
    assert torch.load(tmp_path / "r" / "latest.pt", weights_only=True)["stage"] == 0
