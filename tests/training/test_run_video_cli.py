"""``hpsp run`` with --video, --trails and its summary figure, run as a user would."""

from __future__ import annotations

import json
import subprocess
import sys

import av
import cv2
import pytest


def hpsp(*args):
    return subprocess.run(
        [sys.executable, "-m", "hpsp.training.cli", *args], capture_output=True, text=True
    )


RUN = ("run", "arena-deathmatch", "--slot", "blue_0=scripted", "--seed", "4", "--quiet")


@pytest.mark.slow
def test_run_films_its_first_episode_draws_trails_and_the_summary(tmp_path):
    out, videos, trails = tmp_path / "run", tmp_path / "videos", tmp_path / "trails"
    done = hpsp(
        *RUN, "--episodes", "2", "--time-limit-s", "3", "--out", str(out), "--video", str(videos),
        "--video-size", "320x180", "--trails", str(trails), "--no-progress",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    doc = json.loads((out / "results.json").read_text())
    summary = cv2.imread(str(out / "summary.png"))
    assert summary is not None and summary.std() > 10
    first = doc["episodes"][0]
    film = videos / "episode0_seed4.mp4"
    assert sorted(p.name for p in videos.iterdir()) == [film.name]
    # The film is the run's episode played again: the same outcome, time and length.
    assert f"video: {film} ({first['outcome']} after {first['task_time_s']:.2f} s)" in done.stdout
    with av.open(str(film)) as c:
        assert sum(1 for _ in c.decode(video=0)) == first["steps"] * 4
    assert sorted(p.name for p in trails.iterdir()) == [
        "episode0_floor0.png",
        "episode1_floor0.png",
    ]


@pytest.mark.slow
def test_bad_video_options_are_refused_before_any_episode(tmp_path):
    for extra, phrase in (
        (("--video-episodes", "3"), "--video-episodes: films at most the 2 episodes played"),
        (("--video-follow", "nobody"), "--video-follow: unknown slot 'nobody'"),
        (("--video-size", "10x10"), "--video-size: width must be an even integer"),
    ):
        done = hpsp(*RUN, "--episodes", "2", "--out", str(tmp_path / "run"),
                    "--video", str(tmp_path / "videos"), *extra)  # fmt: skip
        assert done.returncode == 2 and phrase in done.stderr, done.stderr
        assert not list(tmp_path.iterdir())
