"""Task time as the figures count it: a failed clearance never scores better for dying early."""

from hpsp.training.a3c.worker import episode_row
from hpsp.training.evaluation import Episode, summarise, team_figures

SLOT = {"team": "blue", "policy": "fsm-clearer", "kills": 0, "deaths": 1, "survival_s": 11.3,
        "survived": False, "shots": 4, "hits": 0, "ammo_used": 4, "rooms_cleared": 1}  # fmt: skip


def episode(outcome: str, time_s: float) -> Episode:
    return Episode(0, 3, outcome, time_s, 100, {"blue_0": SLOT}, "", time_limit_s=40.0)


def test_a_failure_counts_at_the_time_limit_and_a_success_at_its_time():
    assert team_figures(episode("failure", 11.3))["blue"]["task_time_s"] == 40.0
    assert team_figures(episode("success", 25.0))["blue"]["task_time_s"] == 25.0
    both = summarise([episode("failure", 11.3), episode("success", 25.0)])
    assert both["teams"]["blue"]["figures"]["task_time_s"]["mean"] == 32.5


def test_a_training_episode_logs_its_own_time_and_its_task_time_as_counted():
    died = episode_row({"return": -3.0}, {"outcome": "failure", "task_time_s": 11.3}, 40.0)
    assert died == {"return": -3.0, "outcome": "failure", "task_time_s": 40.0,
                    "episode_time_s": 11.3}  # fmt: skip
    won = episode_row({}, {"outcome": "success", "task_time_s": 25.0}, 40.0)
    assert won["task_time_s"] == won["episode_time_s"] == 25.0
