"""Bad input to every ``hpsp`` command, run as a user would: exit 2, one line naming the option,
no traceback, nothing written; and a real bug still shows its traceback."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from hpsp.training.cli import main


def hpsp(*args):
    return subprocess.run(
        [sys.executable, "-m", "hpsp.training.cli", *args], capture_output=True, text=True
    )


def assert_refused(out, *phrases: str) -> None:
    """Exit 2 and exactly one stderr line, holding every phrase; nothing on stdout."""
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2, out.stderr
    assert len(lines) == 1, out.stderr
    assert "Traceback" not in out.stderr and out.stdout == ""
    for phrase in phrases:
        assert phrase in lines[0]


RUN = ("run", "arena-deathmatch", "--slot", "blue_0=idle", "--episodes", "1")
WORLD = ("world", "build", "--kind", "arena", "--no-glb")
SLOW = pytest.mark.slow  # a case make test-quick leaves out


@pytest.mark.parametrize(
    ("command", "option", "value"),
    [
        pytest.param(RUN, "--seed", "-1", marks=SLOW),
        pytest.param(RUN, "--episodes", "0", marks=SLOW),
        pytest.param(RUN, "--workers", "0", marks=SLOW),
        (RUN, "--time-limit-s", "-5"),
        pytest.param(WORLD, "--seed", "-1", marks=SLOW),
        pytest.param(WORLD, "--agents", "99", marks=SLOW),
        pytest.param(WORLD, "--size", "5", marks=SLOW),
        pytest.param(WORLD, "--pillars", "25", marks=SLOW),
        pytest.param(
            ("world", "build", "--kind", "building"), "--rooms-per-floor", "1", marks=SLOW
        ),
        pytest.param(("world", "build", "--kind", "building"), "--floor-height", "9", marks=SLOW),
        pytest.param(
            ("world", "build", "--kind", "building"), "--window-density", "-0.5", marks=SLOW
        ),
        pytest.param(("sound", "demo"), "--seed", "-1", marks=SLOW),
        pytest.param(("sound", "demo"), "--rate", "48000", marks=SLOW),
        pytest.param(("demo",), "--seed", "-1", marks=SLOW),
        pytest.param(("demo",), "--episodes", "0", marks=SLOW),
    ],
)
def test_a_bad_number_is_refused_naming_its_option_and_nothing_is_written(
    tmp_path, command, option, value
):
    out_dir = tmp_path / "out"
    out = hpsp(*command, option, value, "--out", str(out_dir))
    assert_refused(out, option, value)
    assert not out_dir.exists()


@pytest.mark.parametrize("command", [RUN, WORLD, ("sound", "demo"), ("demo",)])
@pytest.mark.slow
def test_an_out_that_is_a_file_or_under_one_is_refused_in_one_line(tmp_path, command):
    afile = tmp_path / "afile"
    afile.write_text("mine\n")
    for out_dir in (afile, afile / "sub"):
        out = hpsp(*command, "--out", str(out_dir))
        assert_refused(out, "--out", str(out_dir))
    assert afile.read_text() == "mine\n" and os.listdir(tmp_path) == ["afile"]


@pytest.mark.slow
def test_an_out_that_cannot_be_created_is_refused_before_any_episode_runs():
    # /proc refuses new folders, even to root; a whole run would be lost at its end otherwise.
    out = hpsp(*RUN, "--episodes", "50", "--out", "/proc/hpsp_cannot_be_here")
    assert_refused(out, "--out", "/proc/hpsp_cannot_be_here")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_out_is_refused(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        out = hpsp(*WORLD, "--out", str(locked / "arena"))
        assert_refused(out, "--out")
        assert not list(locked.iterdir())
    finally:
        locked.chmod(0o755)


@pytest.mark.slow
def test_world_build_shows_no_progress_before_its_error(tmp_path):
    out = hpsp(*WORLD, "--agents", "20", "--out", str(tmp_path / "out"))
    assert_refused(out, "--agents", "at most 16")
    assert not (tmp_path / "out").exists()


def test_a_bug_is_not_dressed_as_bad_input(tmp_path, monkeypatch, capsys):
    """Only UsageError and SpecError read as bad input; a KeyError or ValueError of a bug
    propagates."""
    from hpsp.platform.world import compile as world

    def broken(*args, **kwargs):
        raise KeyError("a bug")

    monkeypatch.setattr(world, "compile_plan", broken)
    with pytest.raises(KeyError, match="a bug"):
        main(["world", "build", "--kind", "arena", "--out", str(tmp_path)])
    assert "error" not in capsys.readouterr().err
