"""``hpsp sound demo`` run as a user would: labelled stereo WAV files a person can listen to."""

import json
import subprocess
import sys
import wave

import numpy as np
import pytest


def hpsp(*args):
    return subprocess.run(
        [sys.executable, "-m", "hpsp.training.cli", *args], capture_output=True, text=True
    )


def read_wav(path):
    with wave.open(str(path), "rb") as w:
        assert (w.getnchannels(), w.getsampwidth()) == (2, 2)
        pcm = np.frombuffer(w.readframes(w.getnframes()), dtype="<i2").reshape(-1, 2)
        return w.getframerate(), pcm.T.astype(np.float64) / 32767.0


@pytest.mark.slow
def test_sound_demo_has_help():
    for args in (["sound"], ["sound", "demo"]):
        out = hpsp(*args, "--help")
        assert out.returncode == 0 and "usage: hpsp sound" in out.stdout


@pytest.mark.slow
def test_sound_demo_writes_labelled_examples_a_person_can_hear(tmp_path):
    out = hpsp("sound", "demo", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    index = json.loads((tmp_path / "index.json").read_text())
    names = {e["file"] for e in index["examples"]}
    assert {
        "shot_left.wav",
        "shot_right.wav",
        "shot_behind_drywall.wav",
        "shot_behind_concrete.wav",
        "shot_upstairs.wav",
    } <= names
    assert not list(tmp_path.glob("*.tmp")) and not list(tmp_path.glob(".*"))
    clips = {n: read_wav(tmp_path / n) for n in names}
    assert all(rate == 22050 and audio.shape == (2, 2 * 22050) for rate, audio in clips.values())

    def energy(name, ch):
        return float(np.sum(clips[name][1][ch] ** 2))

    assert energy("shot_left.wav", 0) > 3 * energy("shot_left.wav", 1)
    assert energy("shot_right.wav", 1) > 3 * energy("shot_right.wav", 0)
    assert energy("shot_behind_drywall.wav", 0) > energy("shot_behind_concrete.wav", 0) > 0


def test_sound_demo_refuses_an_unsupported_rate(tmp_path):
    out = hpsp("sound", "demo", "--out", str(tmp_path), "--rate", "48000")
    assert out.returncode == 2
    assert "11025, 22050, 44100" in out.stderr
    assert not list(tmp_path.iterdir())
