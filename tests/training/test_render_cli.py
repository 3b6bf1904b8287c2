"""Smoke tests of ``hpsp render`` as a user runs it: a video read back with PyAV's demuxer, bad
input refused before rendering, and a render killed mid-way leaving nothing at its path."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import av
import pytest

from hpsp.platform.timebase import TICK_S


def hpsp(*args):
    return subprocess.run(
        [sys.executable, "-m", "hpsp.training.cli", *args], capture_output=True, text=True
    )


ARENA = ("render", "arena-deathmatch", "--slot", "blue_0=scripted", "--size", "320x180")
SLOW = pytest.mark.slow  # a case make test-quick leaves out


@pytest.mark.slow
def test_render_writes_a_video_of_the_episode_with_its_sound(tmp_path):
    out = tmp_path / "videos" / "ep.mp4"  # the folder is made
    done = hpsp(*ARENA, "--seed", "3", "--time-limit-s", "1", "--out", str(out), "--no-progress")
    assert done.returncode == 0, done.stderr
    assert f"video: {out}" in done.stdout
    with av.open(str(out)) as c:
        video, audio = c.streams.video[0], c.streams.audio[0]
        assert video.codec_context.name == "h264"
        assert (video.codec_context.width, video.codec_context.height) == (320, 180)
        audio_s = float(audio.duration * audio.time_base)
        frames = sum(1 for _ in c.decode(video=0))
    ticks = 36  # a 1 s limit ends at the step after 35 ticks: 9 steps of 4
    assert frames == ticks
    assert abs(audio_s - ticks * TICK_S) <= TICK_S


@pytest.mark.slow
def test_agent_rate_renders_a_frame_per_step(tmp_path):
    out = tmp_path / "steps.mp4"
    done = hpsp(*ARENA, "--time-limit-s", "1", "--agent-rate", "--out", str(out), "--no-progress")
    assert done.returncode == 0, done.stderr
    with av.open(str(out)) as c:
        assert sum(1 for _ in c.decode(video=0)) == 9
        assert c.streams.video[0].average_rate == 35 / 4


@pytest.mark.parametrize(
    ("extra", "phrases"),
    [
        pytest.param(
            ("--follow", "red_9"),
            ("--follow", "unknown slot 'red_9'", "slots: ['blue_0'"),
            marks=SLOW,
        ),
        (("--slot", "green=fsm"), ("--slot", "green")),
        pytest.param(("--time-limit-s", "-1"), ("--time-limit-s",), marks=SLOW),
        pytest.param(
            ("--seed", "-2"),
            ("--seed: RenderSpec: parameter 'seed' must be in [0, 2147483647]",),
            marks=SLOW,
        ),
        pytest.param(
            ("--size", "320x181"),
            ("--size", "height must be an even integer in [136, 3840]"),
            marks=SLOW,
        ),
        pytest.param(("--size", "big"), ("--size: must be WIDTHxHEIGHT",), marks=SLOW),
    ],
)
def test_bad_input_is_refused_by_option_before_rendering(tmp_path, extra, phrases):
    out = tmp_path / "ep.mp4"
    done = hpsp(*ARENA, *extra, "--out", str(out))
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr
    for phrase in phrases:
        assert phrase in lines[0]
    assert not list(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize(
    ("name", "phrase"),
    [("ep.avi", "--out: must be the path of an .mp4 file"), ("dir.mp4", "is a folder")],
)
@pytest.mark.slow
def test_a_bad_output_path_is_refused(tmp_path, name, phrase):
    (tmp_path / "dir.mp4").mkdir()
    done = hpsp(*ARENA, "--out", str(tmp_path / name))
    assert done.returncode == 2 and phrase in done.stderr, done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.mp4"]


def test_an_unwritable_output_folder_is_refused(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    if os.access(locked, os.W_OK):  # root writes anywhere
        pytest.skip("this user can write into a read-only folder")
    done = hpsp(*ARENA, "--out", str(locked / "ep.mp4"))
    assert done.returncode == 2 and "cannot be written" in done.stderr, done.stderr


@pytest.mark.slow
def test_a_render_killed_mid_way_leaves_nothing_at_the_output_path(tmp_path):
    out = tmp_path / "killed.mp4"
    proc = subprocess.Popen(
        [sys.executable, "-m", "hpsp.training.cli", *ARENA, "--time-limit-s", "60", "--out",
         str(out), "--no-progress"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while not list(tmp_path.glob(".killed.mp4.*")) and proc.poll() is None:
            assert time.monotonic() < deadline, "the render never began writing"
            time.sleep(0.2)
        assert proc.poll() is None, "the render ended before it could be killed"
        time.sleep(1.0)  # frames are being written
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert not out.exists()
