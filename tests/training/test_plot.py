"""Learning curves (``hpsp plot``): figures of hand-made run folders, smoothing, refusals."""

from __future__ import annotations

import csv
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from hpsp.training.a3c.runfolder import EPISODE_FIELDS
from hpsp.training.cli import main
from hpsp.training.plots import (
    PlotInputError,
    default_window,
    final_value,
    frames_to_reach,
    legend_columns,
    mean_curve,
    moving_average,
    plot_runs,
    prepare,
    read_run,
)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def make_run(folder, rows, header=EPISODE_FIELDS):
    """A run folder as hpsp train leaves it, with these episode rows (updates.csv left empty)."""
    folder.mkdir(parents=True)
    (folder / "config.json").write_text("{}\n")
    (folder / "updates.csv").write_text("update,frames,worker\n")
    with open(folder / "episodes.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        writer.writerows([row.get(name, "") for name in header] if isinstance(row, dict) else row
                         for row in rows)  # fmt: skip
    return folder


def episodes(n, returns, start_frames=100, workers=2):
    """n episodes of interleaved workers, episode i ending at frame (i + 1) * start_frames with
    return returns(i) and a kill every third one."""
    won = [i % 3 == 0 for i in range(n)]
    return [
        {
            "frames": start_frames * (i + 1),
            "worker": i % workers,
            "return": returns(i),
            "outcome": "win" if won[i] else "loss",
            "kills": int(won[i]),
            "deaths": 0,
            "hits": 2,
            "shots": 4,
            "task_time_s": 7.5,
        }
        for i in range(n)
    ]


def curves_in_svg(path):
    """The ids of the smoothed curves in an SVG, which must parse as XML."""
    root = ET.parse(path).getroot()
    return sorted(
        g.get("id")
        for g in root.iter("{http://www.w3.org/2000/svg}g")
        if (g.get("id") or "").startswith("curve-")
    )


def hpsp(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "hpsp.training.cli", *args], capture_output=True, text=True, cwd=cwd
    )


def test_the_moving_average_is_the_mean_of_each_full_window():
    assert moving_average(np.array([1.0, 2.0, 3.0, 4.0, 5.0]), 2) == pytest.approx(
        [1.5, 2.5, 3.5, 4.5]
    )
    assert moving_average(np.array([0.0, 0.0, 3.0, 3.0, 6.0]), 3) == pytest.approx([1, 2, 4])
    assert moving_average(np.array([4.0, -2.0]), 1) == pytest.approx([4, -2])
    assert moving_average(np.array([1.0, 2.0]), 3).size == 0
    for bad in (0, -3, 2.5, True):
        with pytest.raises(PlotInputError, match="smooth: must be a whole number at least 1"):
            moving_average(np.ones(5), bad)


def test_frames_to_reach_is_where_the_moving_average_first_reaches_the_mark(tmp_path):
    # Returns 0, 1, 2, ... at frames 100, 200, ...: the mean of the last 4 at episode i (from
    # 0) is i - 1.5, so it first reaches 5 at i = 7 (frames 800); the last 4 average 7.5.
    log = read_run(make_run(tmp_path / "r", episodes(10, float)))
    assert frames_to_reach(log, "return", 5.0, 4) == 800
    assert frames_to_reach(log, "return", 5.5, 4) == 800  # 7 - 1.5 = 5.5, reached exactly
    assert frames_to_reach(log, "return", 5.6, 4) == 900
    assert frames_to_reach(log, "return", 9.0, 4) is None, "never reached"
    assert frames_to_reach(log, "return", 0.0, 11) is None, "fewer episodes than the window"
    assert final_value(log, "return", 4) == 7.5 and final_value(log, "return", 50) == 4.5


def test_the_default_window_is_a_tenth_of_the_episodes_up_to_50_then_a_hundredth():
    counts = (1, 9, 10, 120, 499, 500, 5_000, 6_000, 100_000)
    assert [default_window(n) for n in counts] == [1, 1, 1, 12, 49, 50, 50, 60, 1_000]


def test_a_run_is_read_by_column_name_in_frame_order(tmp_path):
    # Workers finish out of order; a later trainer may add columns in another order.
    header = ("reward_kill", "return", "frames", "outcome", "worker")
    rows = [(1.0, 0.5, 300, "win", 0), (0.0, -1.0, 100, "loss", 1), (2.0, 2.0, 200, "win", 0),
            (0.0, "nan", 400, "loss", 1)]  # fmt: skip
    log = read_run(make_run(tmp_path / "run", rows, header))
    assert log.columns["frames"].tolist() == [100, 200, 300, 400]
    assert log.columns["return"][:3].tolist() == [-1.0, 2.0, 0.5]
    assert log.curve("return")[0].tolist() == [100, 200, 300]  # a non-finite return is no point
    assert log.metrics == ("reward_kill", "return")  # outcome is text, worker an index
    with pytest.raises(PlotInputError, match="choose among reward_kill, return"):
        prepare([log.path], tmp_path / "c.png", metrics=["outcome"])


def test_a_row_cut_short_while_the_run_writes_it_is_left_out_of_its_metric(tmp_path):
    rows = episodes(21, lambda i: 1.0)
    run = make_run(tmp_path / "live", rows[:20])
    upto_return = EPISODE_FIELDS[: EPISODE_FIELDS.index("return")]
    with open(run / "episodes.csv", "a") as f:  # the trainer is writing this line
        f.write(",".join(str(rows[20].get(name, "")) for name in upto_return) + ",0.")
    log = read_run(run)
    frames, returns = log.curve("return")
    assert returns.tolist() == [1.0] * 20 + [0.0]
    frames, kills = log.curve("kills")
    assert len(kills) == 20 and frames[-1] == 2000


def test_two_runs_make_one_png_and_one_svg_with_a_curve_per_run_and_metric(tmp_path):
    a = make_run(tmp_path / "runs" / "k0", episodes(120, lambda i: i / 100))
    b = make_run(tmp_path / "runs" / "k5", episodes(80, lambda i: 1 - i / 100, start_frames=150))
    out = tmp_path / "figs" / "curves.png"
    paths = plot_runs([a, b], out, smooth=10)
    assert paths == [out, tmp_path / "figs" / "curves.svg"]
    assert out.read_bytes()[:8] == PNG_SIGNATURE
    assert curves_in_svg(paths[1]) == [
        "curve-kills-0",
        "curve-kills-1",
        "curve-return-0",
        "curve-return-1",
    ]
    svg = paths[1].read_text()
    assert "k0" in svg and "k5" in svg  # the legend names the runs by folder
    assert sorted(os.listdir(out.parent)) == ["curves.png", "curves.svg"]  # no temporary left


def test_the_curve_drawn_is_the_moving_average_at_each_windows_last_episode(tmp_path):
    rows = episodes(6, lambda i: [0.0, 2.0, 4.0, 0.0, 1.0, 8.0][i])
    rows[2]["frames"], rows[3]["frames"] = 390, 310  # workers finish out of order
    run = make_run(tmp_path / "run", rows)
    request = prepare([run], tmp_path / "c.png", metrics=["return"], smooth=3, labels=["mine"])
    assert request.labels == ("mine",) and request.windows_episodes == (3,)
    frames, means = request.logs[0].smoothed("return", 3)
    # By frames the returns are 0, 2, 0 (at 310), 4 (at 390), 1, 8.
    assert frames.tolist() == [310, 390, 500, 600]
    assert means == pytest.approx([2 / 3, 2, 5 / 3, 13 / 3])


def test_the_same_runs_give_the_same_bytes(tmp_path):
    run = make_run(tmp_path / "run", episodes(60, lambda i: np.sin(i / 5)))
    first = [p.read_bytes() for p in plot_runs([run], tmp_path / "a" / "c.png")]
    second = [p.read_bytes() for p in plot_runs([run], tmp_path / "b" / "c.png")]
    assert first == second


def test_by_default_each_run_is_smoothed_over_a_tenth_of_its_own_episodes(tmp_path):
    # One window for all, set by the shortest run, left the long run's curve as noisy as 3
    # episodes: the figure's point is to compare trends.
    long = make_run(tmp_path / "long", episodes(900, lambda i: 0.0))
    short = make_run(tmp_path / "short", episodes(30, lambda i: 0.0))
    assert prepare([long, short], tmp_path / "c.png").windows_episodes == (50, 3)
    assert prepare([long, short], tmp_path / "c.png", smooth=7).windows_episodes == (7, 7)


def test_runs_with_the_same_folder_name_are_told_apart_by_their_paths(tmp_path):
    a = make_run(tmp_path / "a" / "run", episodes(20, lambda i: 0.0))
    b = make_run(tmp_path / "b" / "run", episodes(20, lambda i: 1.0))
    assert prepare([a, b], tmp_path / "c.png").labels == (str(a), str(b))


@pytest.mark.parametrize(
    ("change", "parameter", "phrase"),
    [
        ({"runs": ["nowhere"]}, "runs", "run 'nowhere' is not a folder"),
        ({"runs": []}, "runs", "at least one run"),
        ({"metrics": ["accuracy"]}, "metrics", "'accuracy' is not a numeric column"),
        ({"metrics": ["outcome"]}, "metrics", "'outcome' is not a numeric column"),
        ({"metrics": ["seed"]}, "metrics", "'seed' is not a numeric column"),
        ({"metrics": ["frames"]}, "metrics", "'frames' is not a numeric column"),
        ({"metrics": ["kills", "kills"]}, "metrics", "'kills' is given twice"),
        ({"smooth": 0}, "smooth", "at least 1, got 0"),
        ({"smooth": 41}, "smooth", "give at most 40"),
        ({"labels": ["one", "two"]}, "labels", "give as many labels as runs (1), got 2"),
        ({"labels": "mine"}, "labels", "a sequence of labels, one per run, not 'mine'"),
        ({"out": "curves.jpg"}, "out", "must be a .png file"),
    ],
)
def test_bad_input_is_refused_naming_the_parameter_and_nothing_is_written(
    tmp_path, change, parameter, phrase
):
    run = make_run(tmp_path / "run", episodes(40, lambda i: 0.0))
    before = sorted(p.name for p in tmp_path.rglob("*"))
    kwargs = {"runs": [run], "out": tmp_path / "figs" / "curves.png"} | change
    with pytest.raises(PlotInputError, match=re.escape(phrase)) as refused:
        plot_runs(**kwargs)
    assert refused.value.parameter == parameter
    assert sorted(p.name for p in tmp_path.rglob("*")) == before


def test_an_out_that_is_a_folder_is_refused_before_drawing(tmp_path):
    run = make_run(tmp_path / "run", episodes(20, lambda i: 0.0))
    folder = tmp_path / "curves.png"
    folder.mkdir()
    with pytest.raises(PlotInputError, match=re.escape(f"out: '{folder}' is a folder")):
        plot_runs([run], folder)
    assert sorted(os.listdir(tmp_path)) == ["curves.png", "run"]
    assert os.listdir(tmp_path / "curves.png") == []


def test_a_run_without_episodes_is_refused_by_name(tmp_path):
    empty = make_run(tmp_path / "fresh", [])
    notrun = tmp_path / "notrun"
    notrun.mkdir()
    nocolumn = make_run(tmp_path / "old", [(1, 2)], header=("step", "return"))
    for run, phrase in [
        (empty, f"run '{empty}' has no finished episodes"),
        (notrun, f"run '{notrun}' has no episodes.csv"),
        (nocolumn, f"run '{nocolumn}': episodes.csv has no numeric 'frames' column"),
    ]:
        with pytest.raises(PlotInputError, match=re.escape(phrase)):
            read_run(run)


@pytest.mark.slow
def test_hpsp_plot_writes_the_figure_a_user_asks_for(tmp_path):
    a = make_run(tmp_path / "k0", episodes(50, lambda i: i / 50))
    b = make_run(tmp_path / "k3", episodes(50, lambda i: 0.5))
    out = hpsp("plot", str(a), str(b), "--out", str(tmp_path / "figs" / "c.png"),
               "--metric", "return", "--metric", "hits", "--label", "zero", "--label", "three",
               "--smooth", "5")  # fmt: skip
    assert out.returncode == 0, out.stderr
    svg = tmp_path / "figs" / "c.svg"
    assert (tmp_path / "figs" / "c.png").read_bytes()[:8] == PNG_SIGNATURE
    curves = ["curve-hits-0", "curve-hits-1", "curve-return-0", "curve-return-1"]
    assert curves_in_svg(svg) == curves
    assert "zero" in svg.read_text() and "three" in svg.read_text()
    assert str(svg) in out.stdout


def refused_by_hpsp_plot(capsys, *args) -> str:
    """The one line ``hpsp plot ARGS`` prints when it refuses them with exit status 2."""
    assert main(["plot", *args]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and captured.out == "", captured
    assert lines[0].startswith("hpsp plot: error: ")
    return lines[0]


def test_hpsp_plot_refuses_bad_options_by_name_and_writes_nothing(tmp_path, capsys):
    a = make_run(tmp_path / "k0", episodes(50, lambda i: i / 50))
    for args, phrase in [
        ((str(tmp_path / "nowhere"),), f"RUN: run '{tmp_path / 'nowhere'}' is not a folder"),
        ((str(a), "--smooth", "0"), "--smooth: must be a whole number at least 1, got 0"),
        ((str(a), "--smooth", "51"), "--smooth: 51 episodes is more than run"),
        ((str(a), "--metric", "accuracy"), "--metric: 'accuracy' is not a numeric column"),
        ((str(a), "--label", "x", "--label", "y"), "--label: give as many labels as runs (1)"),
        ((str(a),), "c.jpg' must be a .png file"),
    ]:
        out = "c.jpg" if args == (str(a),) else "c.png"
        line = refused_by_hpsp_plot(capsys, *args, "--out", str(tmp_path / "bad" / out))
        assert phrase in line, line
    assert not (tmp_path / "bad").exists()


def test_hpsp_plot_refuses_an_out_folder_it_cannot_write(tmp_path, capsys):
    run = make_run(tmp_path / "run", episodes(20, lambda i: 0.0))
    afile = tmp_path / "afile"
    afile.write_text("mine\n")
    for out in (afile / "c.png", "/proc/hpsp_cannot_be_here/c.png"):
        line = refused_by_hpsp_plot(capsys, str(run), "--out", str(out))
        assert f"--out: '{Path(out).parent}'" in line, line
    assert afile.read_text() == "mine\n"
    assert sorted(os.listdir(tmp_path)) == ["afile", "run"]


@pytest.mark.slow
def test_hpsp_plot_has_help():
    out = hpsp("plot", "--help")
    assert out.returncode == 0 and "learning curves" in out.stdout and "--smooth" in out.stdout


def test_the_legend_has_as_many_columns_as_fit_the_figure():
    assert legend_columns(["k0", "k5"]) == 2
    assert legend_columns([f"seed {i}" for i in range(9)]) == 4
    long = ["teacher kept, timeout charged -2", "teacher kept, timeout free",
            "teacher kept, timeout charged -2, weapon labels balanced"]  # fmt: skip
    assert legend_columns(long) == 1
    assert legend_columns(long[:2]) == 2


def test_runs_that_share_a_label_are_drawn_as_their_mean_in_a_band(tmp_path):
    low = make_run(tmp_path / "k5-seed0", episodes(60, lambda i: 0.0))
    high = make_run(tmp_path / "k5-seed1", episodes(50, lambda i: 2.0, start_frames=110))
    alone = make_run(tmp_path / "k0-seed0", episodes(60, lambda i: i / 60))
    logs = [read_run(r) for r in (low, high)]
    frames, mean, lowest, highest = mean_curve(logs, "return", [10, 10])
    # Each run's moving average begins at its 10th episode; they overlap from the later start
    # to the earlier end.
    assert frames[0] == 1100 and frames[-1] == 5500 and len(frames) == 200
    assert mean == pytest.approx(1.0) and lowest == pytest.approx(0.0)
    assert highest == pytest.approx(2.0)
    request = prepare([low, high, alone], tmp_path / "c.png", smooth=10, mean=True,
                      labels=["K = 5", "K = 5", "K = 0"])  # fmt: skip
    assert request.groups() == [("K = 5", [0, 1]), ("K = 0", [2])]
    svg = plot_runs([low, high, alone], tmp_path / "c.png", smooth=10, mean=True,
                    labels=["K = 5", "K = 5", "K = 0"])[1]  # fmt: skip
    assert curves_in_svg(svg) == ["curve-kills-0", "curve-kills-1", "curve-return-0",
                                  "curve-return-1"]  # fmt: skip
    assert "K = 5, mean of 2" in svg.read_text() and "K = 0, mean of 1" in svg.read_text()


def test_a_mean_is_refused_without_shared_labels_or_common_frames(tmp_path, capsys):
    early = make_run(tmp_path / "early", episodes(20, lambda i: 0.0))
    late = make_run(tmp_path / "late", episodes(20, lambda i: 0.0, start_frames=100_000))
    runs = (str(early), str(late), "--mean", "--out", str(tmp_path / "bad" / "c.png"))
    line = refused_by_hpsp_plot(capsys, *runs)
    assert "--label: the mean is over runs that share a label" in line, line
    line = refused_by_hpsp_plot(capsys, *runs, "--label", "x", "--label", "x")
    assert "RUN: the runs labelled 'x' cover no frames together" in line, line
    assert not (tmp_path / "bad").exists()


def test_curves_against_wall_time_sort_and_draw_by_it_and_a_log_without_it_is_refused(tmp_path):
    rows = episodes(20, float)
    for i, row in enumerate(rows):
        row["wall_s"] = 120.0 - 6 * i  # out of frames' order: the curve follows wall time
    log = read_run(make_run(tmp_path / "r", rows), x="wall_s")
    xs, values = log.curve("return")
    assert list(xs) == sorted(xs) and values[0] == 19.0 and "wall_s" not in log.metrics
    paths = plot_runs([tmp_path / "r"], tmp_path / "w.png", x="wall_s")
    assert "wall time, minutes" in paths[1].read_text()
    old = [{k: v for k, v in row.items() if k != "wall_s"} for row in episodes(5, float)]
    make_run(tmp_path / "old", old, header=tuple(f for f in EPISODE_FIELDS if f != "wall_s"))
    with pytest.raises(PlotInputError, match="no numeric 'wall_s' column") as e:
        prepare([tmp_path / "old"], tmp_path / "o.png", x="wall_s")
    assert e.value.parameter == "x"
    with pytest.raises(PlotInputError, match="must be one of frames, wall_s"):
        read_run(tmp_path / "r", x="seconds")
