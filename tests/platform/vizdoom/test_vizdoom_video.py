"""hpsp render films a ViZDoom episode: the player's screen, its HUD and sound, and no map
(ViZDoom has no hpsp plan to draw one from)."""

import subprocess
import sys

import av
import numpy as np
import pytest

from hpsp.platform.video.compose import HUD_BG_RGB, layout

pytest.importorskip("vizdoom", reason="ViZDoom is not installed: pip install 'hpsp[vizdoom]'")

SIZE = (480, 270)


@pytest.mark.slow
def test_hpsp_render_films_vizdoom_without_a_map_panel(tmp_path):
    out = tmp_path / "doom.mp4"
    cmd = [sys.executable, "-m", "hpsp.training.cli", "render", "vizdoom-basic"]
    cmd += ["--slot", "blue_0=random", "--time-limit-s", "1", "--size", "480x270"]
    cmd += ["--out", str(out), "--no-progress"]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    with av.open(str(out)) as c:
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    with av.open(str(out)) as c:
        sound = np.concatenate([f.to_ndarray() for f in c.decode(audio=0)], axis=1)
    assert len(frames) == 36  # 9 steps of 4 tics: one frame a tic
    lay = layout(*SIZE)
    last = frames[-1].astype(float)
    fp = last[: lay.first_person.h, : lay.first_person.w]
    assert fp.std() > 10.0  # Doom's room, not a blank panel
    m = lay.map
    panel = last[m.y + 8 : m.y + m.h - 8, m.x + 8 : m.x + m.w - 8]
    assert np.abs(panel - HUD_BG_RGB).max() < 12  # left out: background only (H.264's noise)
    assert sound.shape[0] == 2 and sound.shape[1] > 0


def test_trails_of_a_backend_without_a_plan_are_refused_by_reason():
    from hpsp.platform.env.backend import make_backend
    from hpsp.platform.env.scenario import load_scenario
    from hpsp.platform.video.trails import TrackRecorder

    backend = make_backend(load_scenario("vizdoom-basic", policies={"blue_0": "random"}))
    try:
        with pytest.raises(ValueError, match="no floor plan to draw trails on"):
            TrackRecorder(backend)
    finally:
        backend.close()
