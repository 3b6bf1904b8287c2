"""``hpsp compare``: paired trials of two policies in one slot, the paired intervals on known
numbers, task time counted at the limit for failures, refusals before any episode, the CLI."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

from hpsp.platform.env.scenario import load_scenario, with_policies
from hpsp.training.compare import (
    CompareSpec,
    compare,
    compare_policies,
    compare_table,
    relative_difference,
)
from hpsp.training.specs import SpecError


def hpsp(*args):
    return subprocess.run(
        [sys.executable, "-m", "hpsp.training.cli", *args], capture_output=True, text=True
    )


# --- the interval maths on known numbers -------------------------------------------------------


def test_relative_difference_of_two_hand_worked_pairs():
    # Resampling two trials gives (0,0), (0,1), (1,0), (1,1) equally often: B/A - 1 is
    # 2/1 - 1 = 1, 4/3 - 1 = 1/3 twice, and 2/2 - 1 = 0; the 2.5% and 97.5% points are 0 and 1.
    got = relative_difference(np.array([1.0, 2.0]), np.array([2.0, 2.0]))
    assert got["mean"] == pytest.approx(1 / 3, abs=1e-15)
    assert (got["ci_low"], got["ci_high"]) == (0.0, 1.0)
    assert got["n"] == 2


def test_b_half_as_much_again_as_a_in_every_trial_is_exactly_fifty_percent_more():
    a = np.random.default_rng(3).uniform(1.0, 9.0, 40)
    got = relative_difference(a, 1.5 * a)
    assert (got["mean"], got["ci_low"], got["ci_high"]) == pytest.approx((0.5, 0.5, 0.5))


def test_a_resample_with_nothing_on_the_a_side_is_an_unbounded_rise():
    # A = [0, 1], B = [1, 1]: the resample (0, 0) has A's mean 0 and B's 1; (1, 1) gives 0.
    got = relative_difference(np.array([0.0, 1.0]), np.array([1.0, 1.0]))
    assert got["mean"] == 1.0
    assert (got["ci_low"], got["ci_high"]) == (0.0, math.inf)


def test_relative_difference_matches_scipys_paired_percentile_bootstrap():
    rng = np.random.default_rng(7)
    a = rng.gamma(4.0, 10.0, 200)
    b = 0.7 * a + rng.normal(0.0, 4.0, 200).clip(-0.5 * a)  # about 30% less, correlated
    ref = stats.bootstrap(
        (a, b),
        lambda x, y, axis: y.mean(axis) / x.mean(axis) - 1,
        paired=True,
        vectorized=True,
        method="percentile",
        n_resamples=20_000,
        random_state=1,
    ).confidence_interval
    got = relative_difference(a, b)
    assert got["mean"] == pytest.approx(b.mean() / a.mean() - 1, rel=1e-12)
    width = ref.high - ref.low
    assert got["ci_low"] == pytest.approx(ref.low, abs=0.05 * width)
    assert got["ci_high"] == pytest.approx(ref.high, abs=0.05 * width)


def test_pairing_narrows_the_interval_when_trials_differ_more_than_policies():
    # Trials vary tenfold; B is 10% more than A in each, give or take 2%: the unpaired
    # interval is wide, the paired one tight around +10%.
    rng = np.random.default_rng(11)
    a = rng.uniform(1.0, 10.0, 100)
    b = a * rng.uniform(1.08, 1.12, 100)
    unpaired = stats.bootstrap(
        (a, b),
        lambda x, y, axis: y.mean(axis) / x.mean(axis) - 1,
        vectorized=True,
        method="percentile",
        random_state=1,
    ).confidence_interval
    got = relative_difference(a, b)
    assert 0.08 < got["ci_low"] < 0.1 < got["ci_high"] < 0.12
    assert got["ci_high"] - got["ci_low"] < 0.1 * (unpaired.high - unpaired.low)


def test_relative_difference_against_nothing_is_undefined():
    got = relative_difference(np.zeros(5), np.ones(5))
    assert math.isnan(got["mean"]) and math.isnan(got["ci_low"]) and math.isnan(got["ci_high"])
    assert got["undefined"] == "mean of A is 0"


def test_unpaired_values_are_refused():
    with pytest.raises(ValueError, match="a and b must be paired 1-D arrays"):
        relative_difference(np.ones(3), np.ones(4))


# --- paired trials ---------------------------------------------------------------------------


def test_a_policy_against_itself_differs_in_nothing():
    basic = load_scenario("basic", render=False, audio=False)
    doc = compare(basic, "blue_0", "random", "random", trials=3, seed=4)
    rows = {side: [r for r in doc["rows"] if r["side"] == side] for side in "AB"}
    assert [r["seed"] for r in rows["A"]] == [r["seed"] for r in rows["B"]] == [4, 5, 6]
    assert doc["seeds"] == [4, 5, 6]
    for ra, rb in zip(rows["A"], rows["B"], strict=True):
        assert ra | {"side": "B"} == rb  # the same episode, shot for shot
    assert sum(r["shots"] for r in rows["A"]) > 0  # random play fires: there was something to vary
    for name, d in doc["differences"].items():
        if d["absolute"]["n"] == 0:  # success_time_s, and no trial won
            assert name == "success_time_s"
            assert not any(r["outcome"] == "success" for r in rows["A"])
            continue
        assert d["absolute"]["mean"] == 0.0, name
        rel = d["relative"]
        if math.isnan(rel["mean"]):  # A's mean is 0 (no kills): no relative difference
            assert doc["summaries"]["A"]["figures"][name]["mean"] == 0.0, name
        else:
            assert (rel["mean"], rel["ci_low"], rel["ci_high"]) == (0.0, 0.0, 0.0), name


def test_failures_count_at_the_time_limit_and_successes_at_their_time():
    # The clearer dies against hard defenders at 11 s of 40 in trial 3 (seed 3); trial 0 times
    # out. The scripted shooter of basic kills its target at once in seed 1.
    clearance = load_scenario(
        "building-clearance",
        time_limit_s=40.0,
        render=False,
        audio=False,
        policies={"red": "fsm:hard"},
    )
    doc = compare(clearance, "blue_0", "fsm-clearer", "idle", trials=1, seed=3)
    died = next(r for r in doc["rows"] if r["side"] == "A")
    assert died["outcome"] == "failure" and not died["survived"]
    assert died["episode_time_s"] < 30.0
    assert died["task_time_s"] == 40.0
    basic = load_scenario("basic", render=False, audio=False, actions={})  # it turns to aim
    doc = compare(basic, "blue_0", "idle", "scripted", trials=1, seed=1)
    idle, shooter = doc["rows"]
    assert idle["outcome"] == "timeout" and idle["task_time_s"] == 10.0
    assert shooter["outcome"] == "success" and shooter["kills"] == 1
    assert shooter["task_time_s"] == shooter["episode_time_s"] < 1.0
    task = doc["differences"]["task_time_s"]["relative"]
    assert task["mean"] == pytest.approx(shooter["task_time_s"] / 10.0 - 1.0)


def test_the_time_over_successes_counts_only_the_trials_won():
    # Scripted wins seeds 2-4 on the shooting range within the 3 s limit but seed 2 (a timeout,
    # as in the test below); idle wins none.
    shooting = load_scenario("shooting-range", render=False, audio=False, time_limit_s=3.0)
    doc = compare(shooting, "blue_0", "scripted", "scripted", trials=3, seed=2)
    rows = [r for r in doc["rows"] if r["side"] == "A"]
    won = [r["episode_time_s"] for r in rows if r["outcome"] == "success"]
    assert 0 < len(won) < len(rows)
    a = doc["summaries"]["A"]["figures"]["success_time_s"]
    assert a["n"] == len(won) and a["mean"] == pytest.approx(np.mean(won))
    assert doc["summaries"]["A"]["figures"]["task_time_s"]["mean"] > a["mean"]
    same = doc["differences"]["success_time_s"]
    assert same["absolute"]["n"] == len(won) and same["absolute"]["mean"] == 0.0
    doc = compare(shooting, "blue_0", "scripted", "idle", trials=3, seed=2)
    assert doc["summaries"]["B"]["figures"]["success_time_s"]["n"] == 0
    assert math.isnan(doc["summaries"]["B"]["figures"]["success_time_s"]["mean"])
    none = doc["differences"]["success_time_s"]
    assert none["absolute"]["n"] == 0 and none["relative"]["undefined"] == "no trial won by both"
    assert "n/a (no success)" in compare_table(doc)
    for side in "AB":  # a compare.json of an older hpsp, without the figure, still reads
        del doc["summaries"][side]["figures"]["success_time_s"]
    del doc["differences"]["success_time_s"]
    assert "success_time_s" not in compare_table(doc) and "task_time_s" in compare_table(doc)


def test_the_task_time_interval_stays_within_the_time_limit():
    # Seed 2 times out at the 3 s limit and seed 3 succeeds just before it: the t interval of
    # two trials would run past the 3 s that no trial's task time can exceed.
    shooting = load_scenario("shooting-range", render=False, audio=False, time_limit_s=3.0)
    doc = compare(shooting, "blue_0", "idle", "scripted", trials=2, seed=2)
    assert [r["outcome"] for r in doc["rows"] if r["side"] == "B"] == ["timeout", "success"]
    shooter = doc["summaries"]["B"]["figures"]["task_time_s"]
    assert shooter["ci_low"] < shooter["mean"] < 3.0 and shooter["ci_high"] == 3.0
    idle = doc["summaries"]["A"]["figures"]["task_time_s"]
    assert (idle["mean"], idle["ci_low"], idle["ci_high"]) == (3.0, 3.0, 3.0)


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        ({"slot": "green_0"}, "slot must be one of ['blue_0', 'target'], got 'green_0'"),
        ({"trials": 0}, "trials must be at least 1, got 0"),
        ({"workers": 0}, "workers must be at least 1, got 0"),
        ({"policy_b": "wizard"}, "policy_b: unknown policy 'wizard'"),
    ],
)
def test_the_python_call_refuses_bad_input_by_parameter(bad, message):
    basic = load_scenario("basic", render=False, audio=False)
    call = {"slot": "blue_0", "policy_a": "idle", "policy_b": "random", "trials": 1} | bad
    with pytest.raises(ValueError) as refused:
        compare(basic, **call)
    assert message in str(refused.value)


def test_a_comparison_cut_off_goes_on_where_it_stopped(tmp_path, monkeypatch):
    from hpsp.training import evaluation

    basic = load_scenario("basic", render=False, audio=False)
    journal = tmp_path / "trials.partial.jsonl"
    whole = compare(basic, "blue_0", "random", "idle", trials=4, seed=4, journal=journal)
    lines = journal.read_text().splitlines()
    assert len(lines) == 8
    journal.write_text("\n".join(lines[:3]) + "\n" + lines[3][:40])  # cut off mid-line
    played = []
    play = evaluation._play
    monkeypatch.setattr(evaluation, "_play", lambda m, job: played.append(job) or play(m, job))
    again = compare(basic, "blue_0", "random", "idle", trials=4, seed=4, journal=journal)
    assert again["rows"] == whole["rows"] and again["differences"] == whole["differences"]
    assert len(played) == 5, "the three whole lines kept, the cut one and the rest played"
    assert len(journal.read_text().splitlines()) == 9  # the cut line, then five on lines of theirs
    shorter = with_policies(basic, {})
    shorter = dataclasses.replace(shorter, time_limit_s=basic.time_limit_s / 2)
    compare(shorter, "blue_0", "random", "idle", trials=4, seed=4, journal=journal)
    assert len(played) == 13, "another scenario reuses nothing"


@pytest.mark.slow
def test_ctrl_c_keeps_the_episodes_played_and_the_same_command_goes_on(tmp_path):
    import signal
    import time

    args = [sys.executable, "-m", "hpsp.training.cli", "compare", "basic", "--in", "blue_0",
            "--a", "random", "--b", "idle", "--trials", "400", "--out", str(tmp_path),
            "--no-progress"]  # fmt: skip
    journal = tmp_path / "trials.partial.jsonl"

    # A shell's background job ignores SIGINT, and its children inherit that (a test suite run
    # with nohup ... &): Ctrl-C's default is given back to the command.
    def interruptible():
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    run = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           preexec_fn=interruptible)  # fmt: skip
    deadline = time.monotonic() + 120
    while not (journal.exists() and journal.read_text().count("\n") >= 3):
        assert run.poll() is None and time.monotonic() < deadline, run.communicate()
        time.sleep(0.1)
    run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=60)
    assert run.returncode == 130, err
    assert f"kept in {journal}; the same command goes on" in err
    kept = journal.read_text().count("\n")
    assert 3 <= kept < 800 and not (tmp_path / "compare.json").exists()
    again = subprocess.run(args, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert "going on from" in again.stdout and not journal.exists()
    assert json.loads((tmp_path / "compare.json").read_text())["trials"] == 400


def test_an_episode_key_follows_the_checkpoints_bytes(tmp_path):
    from hpsp.training.evaluation import episode_key

    ckpt = tmp_path / "a.pt"
    ckpt.write_bytes(b"one")
    scenario = with_policies(load_scenario("basic"), {"blue_0": f"ckpt:{ckpt}?sample"})
    before = episode_key(scenario)
    assert episode_key(scenario) == before
    ckpt.write_bytes(b"two")
    assert episode_key(scenario) != before


# --- the command line ------------------------------------------------------------------------


@pytest.mark.slow
def test_compare_cli_plays_paired_trials_prints_tables_and_writes_json_and_csv(tmp_path):
    out = hpsp(
        "compare", "building-clearance", "--in", "blue_0", "--a", "fsm-clearer",
        "--b", "fsm-clearer:easy", "--slot", "red=fsm:hard", "--trials", "3", "--seed", "2",
        "--time-limit-s", "30", "--out", str(tmp_path), "--no-progress",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "A = fsm-clearer (" in out.stdout and "B = fsm-clearer:easy (" in out.stdout
    assert "(B - A) / A" in out.stdout and "task_time_s" in out.stdout
    assert str(tmp_path / "compare.json") in out.stdout
    doc = json.loads((tmp_path / "compare.json").read_text())
    assert doc["scenario"] == "building-clearance" and doc["slot"] == "blue_0"
    assert doc["policies"] == {"A": "fsm-clearer", "B": "fsm-clearer:easy"}
    assert doc["other_policies"] == {"red_0": "fsm:hard", "red_1": "fsm:hard", "red_2": "fsm:hard"}
    assert doc["trials"] == 3 and doc["seeds"] == [2, 3, 4] and doc["time_limit_s"] == 30.0
    assert not (tmp_path / "trials.partial.jsonl").exists(), "the journal goes once it is done"
    rows = list(csv.DictReader((tmp_path / "compare.csv").open()))
    assert [(r["trial"], r["seed"], r["side"]) for r in rows] == [
        (str(k), str(2 + k), side) for side in "AB" for k in range(3)
    ]
    # The summaries and differences, recomputed from the CSV a user gets.
    kills = {
        side: np.array([float(r["kills"]) for r in rows if r["side"] == side]) for side in "AB"
    }
    for side in "AB":
        assert doc["summaries"][side]["figures"]["kills"]["mean"] == pytest.approx(
            kills[side].mean()
        )
    d = kills["B"] - kills["A"]
    low, high = (
        stats.t.interval(0.95, 2, loc=d.mean(), scale=stats.sem(d)) if d.std() else (d.mean(),) * 2
    )
    absolute = doc["differences"]["kills"]["absolute"]
    assert (absolute["ci_low"], absolute["ci_high"]) == pytest.approx((low, high), abs=1e-2)
    times = [float(r["task_time_s"]) for r in rows]
    assert all(t == 30.0 for t, r in zip(times, rows, strict=True) if r["outcome"] != "success")


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        ({"scenario": "nowhere"}, "scenario: unknown scenario 'nowhere'"),
        ({"in_": "green_0"}, "in_: must be one of the slots ['blue_0', 'target'], got 'green_0'"),
        ({"a": "wizard"}, "a: unknown policy 'wizard'"),
        ({"b": "fsm:expert"}, "b: unknown FSM profile 'expert'"),
        ({"slots": {"target": "wizard"}}, "slots: unknown policy 'wizard'"),
        ({"slots": {"green": "idle"}}, "slots: unknown slot 'green'"),
        ({"time_limit_s": 1e6}, "time_limit_s"),
    ],
)
def test_bad_input_is_refused_by_field_before_anything_runs(tmp_path, bad, message):
    call = {"scenario": "basic", "in_": "blue_0", "a": "idle", "b": "random", "trials": 1}
    call |= {"out": tmp_path / "r"} | bad
    with pytest.raises(ValueError) as refused:
        compare_policies(CompareSpec(**call), progress=False)
    assert message in str(refused.value)
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        ({"trials": 0}, "parameter 'trials' must be in [1, 1000000], got 0"),
        ({"workers": 0}, "parameter 'workers' must be in [1, 256], got 0"),
        ({"slots": {"blue_0": "fsm"}}, "slots: blue_0 is the slot compared"),
        ({"time_limit_s": 0.0}, "parameter 'time_limit_s'"),
    ],
)
def test_a_spec_out_of_bounds_is_refused_when_made(bad, message):
    call = {"scenario": "basic", "in_": "blue_0", "a": "idle", "b": "random"} | bad
    with pytest.raises(ValueError) as refused:
        CompareSpec(**call)
    assert message in str(refused.value)


def test_an_output_folder_that_cannot_be_written_is_refused(tmp_path, capsys):
    (tmp_path / "taken").write_text("a file")
    spec = CompareSpec("basic", "blue_0", "idle", "random", trials=1, out=tmp_path / "taken")
    with pytest.raises(SpecError) as refused:
        compare_policies(spec, progress=False)
    assert f"out: '{tmp_path / 'taken'}' is a file, not a folder" in str(refused.value)
    assert (tmp_path / "taken").read_text() == "a file"
    assert capsys.readouterr().out == ""  # not one trial begun


@pytest.mark.slow
def test_compare_cli_draws_its_figure_and_films_both_sides(tmp_path):
    films = tmp_path / "films"
    out = hpsp(
        "compare", "basic", "--in", "blue_0", "--a", "random", "--b", "idle", "--trials", "2",
        "--time-limit-s", "1", "--out", str(tmp_path / "cmp"), "--video", str(films),
        "--video-size", "320x180", "--no-progress",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    figure = tmp_path / "cmp" / "compare.png"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f"figure: {figure}" in out.stdout
    assert sorted(p.name for p in films.iterdir()) == ["A_trial0_seed0.mp4", "B_trial0_seed0.mp4"]
    refused = hpsp("compare", "basic", "--in", "blue_0", "--a", "random", "--b", "idle",
                   "--trials", "2", "--video", str(films), "--video-episodes", "3",
                   "--out", str(tmp_path / "no"))  # fmt: skip
    assert refused.returncode == 2 and "--video-episodes" in refused.stderr
    assert not (tmp_path / "no").exists()


@pytest.mark.slow
def test_the_return_is_a_signed_figure_and_a_learned_policy_says_how_it_acts(tmp_path):
    import torch

    from hpsp.agents.mdsl.policy import save_weights
    from hpsp.training.a3c.config import make_config
    from hpsp.training.a3c.setup import NetworkSpec, initial_network, make_env
    from hpsp.training.compare import acting

    cfg = make_config(scenario="basic")
    env = make_env(cfg)
    torch.manual_seed(0)  # one fresh network, whatever ran before in this process
    net = initial_network(NetworkSpec.of(cfg), env)
    with torch.no_grad():  # a flat policy head: greedy, it picks the first combination, none
        for head in net.policy:
            head.weight.zero_()
            head.bias.zero_()
    path = save_weights(tmp_path / "fresh.pt", net)
    env.close()
    basic = load_scenario("basic", time_limit_s=2.0)
    doc = compare(basic, "blue_0", f"ckpt:{path}?sample", f"ckpt:{path}", trials=3, seed=0)
    sampled = doc["summaries"]["A"]["figures"]["return"]
    assert sampled["ci_low"] < min(0.0, sampled["mean"]), "a negative return, not clipped at 0"
    greedy = [(r["return"], r["episode_time_s"]) for r in doc["rows"] if r["side"] == "B"]
    for got, seconds in greedy:  # the steps of 2 s (2.06 s) at -0.3 a second, no round fired
        assert got == pytest.approx(-0.3 * seconds) and seconds >= 2.0
    assert doc["differences"]["return"]["relative"]["undefined"] == "signed"
    assert "return" in compare_table(doc) and "?sample, sampled" in compare_table(doc)
    assert acting("ckpt:m.pt") == ", greedy" and acting("ckpt:m.pt?sample=0.5") == ", sampled"
    assert acting("run:arena?sample") == ", sampled" and acting("fsm-clearer") == ""
