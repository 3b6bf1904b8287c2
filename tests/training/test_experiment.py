"""``hpsp experiment``: a small experiment file trained, evaluated and plotted by one command,
the finished steps kept on a second call, a curriculum run started from the run before it, and
malformed files refused before anything runs."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from hpsp.training import experiments
from hpsp.training.cli import main
from hpsp.training.experiments import (
    ExperimentError,
    experiment_names,
    fsm_digest,
    load_experiment,
    plan_for,
    steps,
)

TINY = """
name = "tiny"
description = "Two short runs on basic, the second from the first; one comparison; one plot."

[[runs]]
name = "first"
scenario = "basic"
frames = 800
seed = 3
options = { algo = "a3c", workers = 1, envs_per_worker = 2, render = false, eval_episodes = 0 }

[[runs]]
name = "second"
label = "second (from first)"
scenario = "basic"
frames = 800
init = "run:first"
options = { algo = "a3c", workers = 1, envs_per_worker = 2, render = false, eval_episodes = 0 }

[[evaluations]]
name = "second-vs-random"
scenario = "basic"
a = "random"
b = "run:second"
trials = 2
seed = 900000

[[plots]]
name = "curves"
runs = ["first", "second"]
baseline = ["first"]
window = 2
"""


def hpsp(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "hpsp.training.cli", *args], capture_output=True, text=True, cwd=cwd
    )


@pytest.mark.slow
def test_an_experiment_runs_whole_then_keeps_what_is_done(tmp_path):
    path = tmp_path / "tiny.toml"
    model = tmp_path / "models" / "tiny.pt"
    path.write_text(TINY.replace('init = "run:first"', f'init = "run:first"\nmodel = "{model}"'))
    runs, out = tmp_path / "runs", tmp_path / "docs"
    args = ("experiment", str(path), "--runs", str(runs), "--out", str(out), "--no-progress")
    first = hpsp(*args)
    assert first.returncode == 0, first.stderr
    for name in ("first", "second"):
        assert torch.load(runs / name / "latest.pt", weights_only=True)["frames"] >= 800
    second_cfg = json.loads((runs / "second" / "config.json").read_text())
    assert second_cfg["init"] == str(runs / "first" / "latest.pt"), "started from run:first"
    doc = json.loads((out / "second-vs-random" / "compare.json").read_text())
    assert doc["trials"] == 2 and doc["seeds"] == [900000, 900001]
    assert doc["policies"]["B"] == f"ckpt:{runs / 'second' / 'latest.pt'}"
    assert (out / "curves.png").stat().st_size > 0 and (out / "curves.svg").exists()
    results = (out / "results.md").read_text()
    assert "| second (from first) | basic | 800 |" in results
    assert "second-vs-random" in results and "![curves](curves.png)" in results
    assert "| run | final return | frames to reach the mark |" in results
    # The baseline's own moving average reaches its final return by its last episode at latest.
    assert re.search(r"\n\| first \| -?\d+\.\d{3} \| [\d,]+ \| (0\.\d\d|1\.00) \|\n", results)
    assert re.search(r"\n\| second \(from first\) \| -?\d+\.\d{3} \| ", results)
    saved = torch.load(model, weights_only=True)  # the run's weights, in 16 bits
    trained = torch.load(runs / "second" / "latest.pt", weights_only=True)["model"]
    assert saved["run"] == "second" and saved["frames"] >= 800
    for k, v in trained.items():
        assert saved["model"][k].dtype == (torch.float16 if v.is_floating_point() else v.dtype)
        torch.testing.assert_close(saved["model"][k].to(v.dtype), v, atol=2e-3, rtol=2e-3)
    stamps = {
        p: p.stat().st_mtime_ns
        for p in (runs / "first" / "latest.pt", out / "second-vs-random" / "compare.json", model)
    }
    notes = "## Notes\n\nWritten by hand: kept when the page is written again.\n"
    (out / "results.md").write_text(results + "\n" + notes)
    again = hpsp(*args)
    assert again.returncode == 0, again.stderr
    assert again.stdout.count("done") == 3, again.stdout  # two runs and the evaluation
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps, "nothing done twice"
    rewritten = (out / "results.md").read_text()
    assert rewritten.endswith(notes) and rewritten.count("## Notes") == 1
    more = hpsp(*args[:2], "--runs", str(runs), "--out", str(out), "--dry-run")
    assert more.returncode == 0 and "done" in more.stdout


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            ('init = "run:first"', 'init = "run:nobody"'),
            "'init' must be 'run:NAME' of an imitation or a run",
        ),
        (('b = "run:second"', 'b = "run:later"'), "key 'b' must be a policy name or 'run:NAME'"),
        (('b = "run:second"', 'b = "run:second?often"'), "key 'b' must be a policy name or"),
        (('b = "run:second"', 'b = "run:second?sample=0"'), "key 'b' must be a policy name or"),
        (('b = "run:second"', 'b = "run:second/first"'), "'run:NAME/latest'"),
        (('runs = ["first", "second"]', 'runs = ["third"]'), "key 'runs' must be names from"),
        (('baseline = ["first"]', 'baseline = ["zeroth"]'), "key 'baseline' must be names"),
        (("window = 2", "window = 0"), "key 'window' must be"),
        (("window = 2", 'window = 2\nlabels = ["one"]'), "key 'labels' must be one per run (2)"),
        (("window = 2", "window = 2\nmean = true"), "no two of its runs share a label"),
        (("workers = 1, envs", "workers = 0, envs"), "parameter 'workers' must be in [1, 64]"),
        (("workers = 1, envs", "seed = 1, envs"), "'seed' is the run's own key"),
        (("frames = 800\nseed = 3", "frames = -1\nseed = 3"), "key 'frames' must be"),
        (('name = "second"\n', 'name = "first"\n'), "name 'first' must be unique"),
    ],
)
def test_a_malformed_file_is_refused_naming_the_entry_and_key(tmp_path, capsys, change, message):
    path = refused(tmp_path, TINY.replace(*change, 1), message)
    # The console script's own entry point, in this process: the same exit status and stderr.
    status = main(["experiment", str(path), "--runs", str(tmp_path / "r"), "--out",
                   str(tmp_path / "o")])  # fmt: skip
    assert status == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "r").exists() and not (tmp_path / "o").exists()


def refused(tmp_path: Path, text: str, message: str) -> Path:
    """The file written, refused by ``load_experiment`` with ``message`` and its path."""
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ExperimentError) as e:
        load_experiment(path)
    assert message in str(e.value) and str(path) in str(e.value), str(e.value)
    return path


# TINY with its shared keys in [defaults]: the runs' scenario, frames and options, the
# evaluation's scenario and seed, the plot's runs.
SHARED = """
name = "tiny"
description = "Two short runs on basic, the second from the first; one comparison; one plot."

[defaults.runs]
scenario = "basic"
frames = 800
options = { algo = "a3c", workers = 1, envs_per_worker = 2, render = false, eval_episodes = 0 }

[defaults.evaluations]
scenario = "basic"
trials = 2
seed = 900000

[defaults.plots]
runs = ["first", "second"]

[[runs]]
name = "first"
seed = 3

[[runs]]
name = "second"
label = "second (from first)"
init = "run:first"

[[evaluations]]
name = "second-vs-random"
a = "random"
b = "run:second"

[[plots]]
name = "curves"
baseline = ["first"]
window = 2
"""


def test_defaults_are_shared_by_every_entry_of_their_kind(tmp_path):
    path = tmp_path / "shared.toml"
    path.write_text(SHARED)
    spelt_out = tmp_path / "tiny.toml"
    spelt_out.write_text(TINY)
    assert load_experiment(path) == load_experiment(spelt_out)


def test_an_entrys_own_keys_win_and_its_tables_merge_key_by_key(tmp_path):
    path = tmp_path / "shared.toml"
    path.write_text(
        SHARED.replace("eval_episodes = 0 }", "eval_episodes = 0, rewards = { death = -1.0 } }")
        .replace('name = "first"\nseed = 3\n', 'name = "first"\nseed = 3\nframes = 900\n'
                 'options = { workers = 2, rewards = { kill = 2.0 } }\n')
        .replace('seed = 900000\n', 'seed = 900000\npolicies = { red = "fsm" }\n')
        .replace('b = "run:second"\n', 'b = "run:second"\ntrials = 3\n'
                 'policies = { blue_1 = "random" }\n')
    )  # fmt: skip
    exp = load_experiment(path)
    first, second = exp.runs
    assert (first.frames, second.frames) == (900, 800), "the entry's key wins"
    shared = {"algo": "a3c", "envs_per_worker": 2, "render": False, "eval_episodes": 0}
    assert first.options == shared | {"workers": 2, "rewards": {"death": -1.0, "kill": 2.0}}
    assert second.options == shared | {"workers": 1, "rewards": {"death": -1.0}}
    (evaluation,) = exp.evaluations
    assert evaluation.trials == 3 and evaluation.seed == 900000
    assert evaluation.policies == {"red": "fsm", "blue_1": "random"}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("[defaults.runs]\nscenario", "[defaults.runs]\nframez = 1\nscenario"),
         "[defaults.runs]: unknown key 'framez'; known keys: ['scenario', 'frames'"),
        (("[defaults.plots]", "[defaults.plot]"), "[defaults]: unknown key 'plot'"),
        (("[defaults.runs]\nscenario", "[defaults.runs]\nname = \"all\"\nscenario"),
         "[defaults.runs]: key 'name' is each entry's own"),
        (("trials = 2\n", "trials = 0\n"), "[defaults.evaluations]: key 'trials' must be in"),
        # A shared option A3CConfig refuses: named in the first entry that has it.
        (("workers = 1, envs", "workers = 0, envs"), "[[runs]] 'first': options: A3CConfig: "
         "parameter 'workers' must be in [1, 64]"),
    ],
)  # fmt: skip
def test_a_malformed_defaults_table_is_refused_naming_it_and_the_key(tmp_path, change, message):
    refused(tmp_path, SHARED.replace(*change, 1), message)


def test_the_shipped_experiments_load_and_an_unknown_name_lists_them():
    names = experiment_names()
    assert names, "experiments are shipped"
    for name in names:
        exp = load_experiment(name)
        assert exp.name == name and (exp.runs or exp.imitations)
    out = hpsp("experiment", "nothing-such")
    assert out.returncode == 2 and "unknown experiment 'nothing-such'" in out.stderr
    assert all(n in out.stderr for n in names)


PARALLEL = """
name = "parallel"
description = "Two independent runs and one from the first, two at a time."
{runs}
"""
RUN = """
[[runs]]
name = "{name}"
scenario = "basic"
frames = {frames}
seed = {seed}
{init}
options = {{ workers = 1, envs_per_worker = 2, render = false, eval_episodes = 0 }}
"""


@pytest.mark.slow
def test_jobs_train_runs_side_by_side_on_their_own_cores_and_a_stop_resumes(tmp_path):
    import os
    import signal
    import time

    runs = [("a", 40_000, 1, ""), ("b", 40_000, 2, ""), ("c", 800, 3, 'init = "run:a"')]
    path = tmp_path / "parallel.toml"
    path.write_text(PARALLEL.format(runs="".join(
        RUN.format(name=n, frames=f, seed=s, init=i) for n, f, s, i in runs)))  # fmt: skip
    folder = tmp_path / "runs"
    args = [sys.executable, "-m", "hpsp.training.cli", "experiment", str(path), "--jobs", "2",
            "--runs", str(folder), "--out", str(tmp_path / "docs"), "--no-progress"]  # fmt: skip
    process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240

    def updates(n: str) -> int:
        log = folder / n / "updates.csv"
        return len(log.read_text().splitlines()) - 1 if log.exists() else 0

    while min(updates("a"), updates("b")) < 2:  # both have trained a little
        assert process.poll() is None and time.monotonic() < deadline, process.communicate()
        time.sleep(0.5)
    process.send_signal(signal.SIGTERM)
    out, err = process.communicate(timeout=120)
    assert process.returncode == 130, err
    assert "interrupted: the same command resumes" in err
    allowed = sorted(os.sched_getaffinity(0))  # with one core allowed, both runs share it
    cores = {n: f"core {allowed[k % len(allowed)]}" for k, n in enumerate("ab")}
    for n in "ab":
        assert f"run {n}: basic, 40,000 frames, {cores[n]}" in out, out
        frames = torch.load(folder / n / "latest.pt", weights_only=True)["frames"]
        assert 0 < frames < 40_000, "stopped with a checkpoint, part way"
    assert not (folder / "c").exists(), "c waits for a"
    state = json.loads((folder / "experiment.json").read_text())
    assert set(state["runs"]) == {"a", "b"} and all(
        r["seconds"] > 0 for r in state["runs"].values()
    )
    # The same command resumes them; a and b now stop a few updates after their checkpoints.
    stopped = {n: torch.load(folder / n / "latest.pt", weights_only=True)["frames"] for n in "ab"}
    runs = [(n, stopped[n] + 400 if n in stopped else f, s, i) for n, f, s, i in runs]
    path.write_text(PARALLEL.format(runs="".join(
        RUN.format(name=n, frames=f, seed=s, init=i) for n, f, s, i in runs)))  # fmt: skip
    again = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    for n, frames, *_ in runs:
        assert torch.load(folder / n / "latest.pt", weights_only=True)["frames"] >= frames
    for n in "ab":  # resumed, not started again: the frames logged never go back
        rows = (folder / n / "updates.csv").read_text().splitlines()[1:]
        frames = [int(row.split(",")[1]) for row in rows]
        assert frames == sorted(frames) and frames[-1] >= stopped[n] + 400
    c_cfg = json.loads((folder / "c" / "config.json").read_text())
    assert c_cfg["init"] == str(folder / "a" / "latest.pt"), "c started from a's end"
    assert "Traceback" not in (folder / "c" / "experiment.log").read_text()


def test_a_run_in_an_evaluation_acts_greedily_or_by_sampling(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY.replace('b = "run:second"', 'b = "run:second?sample"'))
    plan = plan_for(load_experiment(path), tmp_path / "runs", tmp_path / "docs")
    evaluation = plan.exp.evaluations[0]
    assert plan.policy(evaluation.b) == f"ckpt:{tmp_path / 'runs' / 'second' / 'latest.pt'}?sample"
    assert plan.policy("run:first") == f"ckpt:{tmp_path / 'runs' / 'first' / 'latest.pt'}"
    assert plan.policy(evaluation.a) == "random"
    path.write_text(TINY.replace('b = "run:second"', 'b = "run:second?sample=0.5"'))
    plan = plan_for(load_experiment(path), tmp_path / "runs", tmp_path / "docs")
    latest = tmp_path / "runs" / "second" / "latest.pt"
    assert plan.policy(plan.exp.evaluations[0].b) == f"ckpt:{latest}?sample=0.5"


def test_a_run_in_an_evaluation_is_its_best_weights_or_where_it_ended(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY.replace('b = "run:second"', 'b = "run:second/latest?sample"'))
    plan = plan_for(load_experiment(path), tmp_path / "runs", tmp_path / "docs")
    run = tmp_path / "runs" / "first"
    run.mkdir(parents=True)
    (run / "best.pt").touch()
    assert plan.policy("run:first") == f"ckpt:{run / 'best.pt'}"
    assert plan.policy("run:first/latest") == f"ckpt:{run / 'latest.pt'}"
    second = tmp_path / "runs" / "second" / "latest.pt"
    assert plan.policy(plan.exp.evaluations[0].b) == f"ckpt:{second}?sample"


def test_an_evaluation_is_played_again_once_the_fsm_agents_code_changed(tmp_path, monkeypatch):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    plan = plan_for(load_experiment(path), tmp_path / "runs", tmp_path / "docs")
    e = plan.exp.evaluations[0]
    (plan.out / e.name).mkdir(parents=True)
    (plan.out / e.name / "compare.json").write_text("{}")
    simulator = experiments.simulator_digest()
    plan.state["evaluations"][e.name] = {"inputs": experiments._inputs(plan, e),
                                         "simulator": simulator}  # fmt: skip
    assert ("evaluation", e.name, "done") in steps(plan)
    monkeypatch.setattr(experiments, "fsm_digest", lambda: "0123456789abcdef")
    assert ("evaluation", e.name, "done") not in steps(plan), "played against older FSM agents"


REPLAYED = """
name = "replayed"
description = "One short comparison on the shooting range."

[[evaluations]]
name = "range"
scenario = "shooting-range"
a = "scripted"
b = "idle"
trials = 1
seed = 2
time_limit_s = 3.0
"""


@pytest.mark.slow
def test_an_evaluation_played_with_an_older_simulator_is_marked_and_replayed_when_named(tmp_path):
    path = tmp_path / "replayed.toml"
    path.write_text(REPLAYED)
    runs, out = tmp_path / "runs", tmp_path / "docs"
    args = ("experiment", str(path), "--runs", str(runs), "--out", str(out), "--no-progress")
    table, state = out / "range" / "compare.json", runs / experiments.STATE_FILE

    def played():
        return table.stat().st_mtime_ns

    def record():
        return json.loads(state.read_text())["evaluations"]["range"]

    assert hpsp(*args).returncode == 0
    assert record()["simulator"] == experiments.simulator_digest()
    first = played()
    again = hpsp(*args)
    assert again.returncode == 0 and "range  done\n" in again.stdout and played() == first
    assert "Note:" not in (out / "results.md").read_text()
    older = json.loads(state.read_text())
    older["evaluations"]["range"]["simulator"] = "0123456789abcdef"
    state.write_text(json.dumps(older))
    marked = hpsp(*args)  # not played again unasked, but marked in the steps and in results.md
    assert marked.returncode == 0 and played() == first
    assert "done, played with an older simulator (hpsp.platform 0123456789abcdef, now " in (
        marked.stdout
    )
    assert "(--replay range plays it again)" in marked.stdout
    assert f"`hpsp experiment {path} --replay range` plays it again." in (
        (out / "results.md").read_text()
    )
    refused = hpsp(*args, "--replay", "rang")
    assert refused.returncode == 2 and played() == first
    assert "--replay: 'rang' is not an evaluation of replayed (its evaluations: range)" in (
        refused.stderr
    )
    replayed = hpsp(*args, "--replay", "range")
    assert replayed.returncode == 0 and "range  play again (--replay): compare" in replayed.stdout
    assert played() != first and record()["simulator"] == experiments.simulator_digest()
    assert "Note:" not in (out / "results.md").read_text()


def test_the_simulator_digest_follows_the_platforms_source(tmp_path):
    import hpsp.platform

    source = Path(next(iter(hpsp.platform.__path__))) / "sim"
    copy = tmp_path / "sim"
    copy.mkdir()
    for f in source.glob("*.py"):
        (copy / f.name).write_bytes(f.read_bytes())
    assert experiments.simulator_digest(copy) == experiments.simulator_digest(source)
    combat = copy / "combat.py"
    combat.write_text(combat.read_text() + "\n# changed\n")
    assert experiments.simulator_digest(copy) != experiments.simulator_digest(source)
    assert experiments.simulator_digest(source) != experiments.simulator_digest()  # all of it


def test_two_processes_on_one_experiment_keep_each_others_records(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    runs, docs = tmp_path / "runs", tmp_path / "docs"
    evaluating = plan_for(load_experiment(path), runs, docs)  # loaded before either wrote
    training = plan_for(load_experiment(path), runs, docs)
    evaluating.put("evaluations", "e", lambda record: {"inputs": {"k": 1}, "seconds": 5.0})
    training.put("runs", "first", lambda record: {"seconds": record.get("seconds", 0.0) + 2.0})
    training.put("runs", "first", lambda record: {"seconds": record.get("seconds", 0.0) + 3.0})
    state = json.loads((runs / experiments.STATE_FILE).read_text())
    assert state["evaluations"] == {"e": {"inputs": {"k": 1}, "seconds": 5.0}}
    assert state["runs"] == {"first": {"seconds": 5.0}}
    assert plan_for(load_experiment(path), runs, docs).state == state == training.state


def test_the_fsm_digest_follows_the_agents_source(tmp_path):
    import hpsp.agents.fsm

    source = Path(hpsp.agents.fsm.__file__).parent
    copy = tmp_path / "fsm"
    copy.mkdir()
    for f in source.glob("*.py"):
        (copy / f.name).write_bytes(f.read_bytes())
    assert fsm_digest(copy) == fsm_digest() == fsm_digest()
    clearer = copy / "clearer.py"
    clearer.write_text(clearer.read_text().replace("STAND_AIM_TOL = 3.0", "STAND_AIM_TOL = 4.0"))
    assert fsm_digest(copy) != fsm_digest()


def test_a_mean_plot_gives_the_frames_each_labels_mean_curve_takes_to_the_mark(tmp_path):
    """Two baseline seeds climbing to a final return of 0.95, and two seeds of another
    configuration at 1.0 and 0.92 throughout: one of those never reaches the mark alone, their
    mean (0.96) does from its first moving average on."""
    runs = {"a1": [k / 10 for k in range(1, 11)], "a2": [k / 10 for k in range(1, 11)],
            "b1": [1.0] * 10, "b2": [0.92] * 10}  # fmt: skip
    text = 'name = "means"\ndescription = "synthetic"\n'
    for name, returns in runs.items():
        text += f'[[runs]]\nname = "{name}"\nscenario = "basic"\nframes = 1000\n'
        folder = tmp_path / "runs" / name
        folder.mkdir(parents=True)
        rows = "".join(f"{100 * (k + 1)},{r}\n" for k, r in enumerate(returns))
        (folder / "episodes.csv").write_text("frames,return\n" + rows)
    text += ('[[plots]]\nname = "curves"\nruns = ["a1", "a2", "b1", "b2"]\n'
             'labels = ["A", "A", "B", "B"]\nbaseline = ["a1", "a2"]\n'
             'mean = true\nwindow = 2\n')  # fmt: skip
    path = tmp_path / "means.toml"
    path.write_text(text)
    plan = plan_for(load_experiment(path), tmp_path / "runs", tmp_path / "docs")
    rows = experiments.reach_table(plan, plan.exp.plots[0])
    assert "| b1 | 1.000 | 200 | 0.20 |" in rows
    assert "| b2 | 0.920 | not reached | - |" in rows
    assert "| B (2) | 0.960 | 200 | 0.20 |" in rows
    assert any(row.startswith("| A (2) | 0.950 | ") for row in rows), rows


IMITATED = """
name = "imitated"
description = "A warm start by imitation, a run from it and an evaluation of it."

[[imitations]]
name = "bc"
scenario = "shooting-range"
teacher = "scripted"
episodes = 2
options = { time_limit_s = 2.0, epochs = 1, window_steps = 4, batch_windows = 4 }
model = "MODEL"

[[runs]]
name = "tuned"
scenario = "shooting-range"
frames = 200
init = "run:bc"
options = { workers = 1, eval_episodes = 0, actions = "branches" }  # the imitation's heads

[[evaluations]]
name = "bc-vs-random"
scenario = "shooting-range"
a = "random"
b = "run:bc?sample"
trials = 2
seed = 900000
"""


@pytest.mark.slow
def test_an_imitation_is_done_first_then_started_from_evaluated_and_kept(tmp_path):
    path, model = tmp_path / "imitated.toml", tmp_path / "models" / "bc.pt"
    path.write_text(IMITATED.replace("MODEL", str(model)))
    runs, out = tmp_path / "runs", tmp_path / "docs"
    args = ("experiment", str(path), "--runs", str(runs), "--out", str(out), "--no-progress")
    first = hpsp(*args)
    assert first.returncode == 0, first.stderr
    weights = runs / "bc" / "imitation.pt"
    assert torch.load(weights, weights_only=True)["imitation"]["teacher"] == "scripted"
    assert json.loads((runs / "tuned" / "config.json").read_text())["init"] == str(weights)
    doc = json.loads((out / "bc-vs-random" / "compare.json").read_text())
    assert doc["policies"]["B"] == f"ckpt:{weights}?sample"
    results = (out / "results.md").read_text()
    assert "## Imitations" in results
    assert re.search(r"\n\| bc \| shooting-range \| scripted \| 2 \| [\d,]+ \| \d\.\d{3} \| "
                     r"\d+% \| - \| \d\.\d\d \|\n", results), results  # fmt: skip
    assert torch.load(model, weights_only=True)["run"] == "bc"
    stamps = {p: p.stat().st_mtime_ns for p in (weights, out / "bc-vs-random" / "compare.json")}
    again = hpsp(*args)
    assert again.returncode == 0, again.stderr
    done = [line.split()[:2] for line in again.stdout.splitlines() if line.endswith(" done")]
    assert done == [["imitation", "bc"], ["run", "tuned"], ["evaluation", "bc-vs-random"]], done
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps, "nothing done twice"
    # Another spec: the imitation is to be done again, and the evaluation of it played again.
    path.write_text(IMITATED.replace("MODEL", str(model)).replace("epochs = 1", "epochs = 2"))
    todo = dict(((kind, name), what) for kind, name, what in
                steps(plan_for(load_experiment(path), runs, out)))  # fmt: skip
    assert todo[("imitation", "bc")] == "imitate scripted: 2 episodes of shooting-range"
    assert todo[("evaluation", "bc-vs-random")] != "done"
    assert todo[("run", "tuned")] == "done"


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            ('name = "tuned"', 'name = "bc"'),
            "name 'bc' must be unique, not empty, without '/' (among the runs and the imitations)",
        ),
        (("epochs = 1,", "episodes = 3, epochs = 1,"), "'episodes' is the imitation's own key"),
        (("epochs = 1,", "epochs = 0,"), "parameter 'epochs' must be"),
        (
            ('teacher = "scripted"', 'teacher = "scripted"\ninit = "run:tuned"'),
            "key 'init' must be a checkpoint's path",
        ),
        (('b = "run:bc?sample"', 'b = "run:bc/latest"'), "of an imitation in ['bc']"),
        (('init = "run:bc"', 'init = "run:cb"'), "an imitation or a run listed before it (['bc'"),
    ],
)
def test_a_malformed_imitation_is_refused_naming_the_entry_and_key(tmp_path, change, message):
    refused(tmp_path, IMITATED.replace(*change, 1), message)


def test_a_run_with_a_wall_time_budget_is_done_once_its_checkpoint_has_trained_it(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(
        TINY.replace(
            "render = false, eval_episodes = 0 }",
            "render = false, eval_episodes = 0, wall_time_s = 60 }",
            1,
        )
    )
    plan = plan_for(load_experiment(path), tmp_path / "runs", tmp_path / "docs")
    first, second = plan.exp.runs
    assert not plan.run_done(first)
    (tmp_path / "runs" / "first").mkdir(parents=True)
    for seconds, done in ((59.0, False), (60.0, True)):
        torch.save({"frames": 100, "seconds": seconds}, tmp_path / "runs" / "first" / "latest.pt")
        assert plan.run_done(first) is done, seconds
        said = {name: what for _, name, what in steps(plan)}
        assert (
            said["first"] == "done"
            if done
            else said["first"].endswith("or 60 s of wall time, which comes first")
        )
    torch.save({"frames": 800}, tmp_path / "runs" / "first" / "latest.pt")
    assert plan.run_done(first), "its frames done"
    assert not plan.run_done(second)
    assert "wall time" not in {n: w for _, n, w in steps(plan)}["second"]
