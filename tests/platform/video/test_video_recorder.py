"""Episode videos read back with PyAV's demuxer: streams, sizes, frame counts, sound, the map."""

from __future__ import annotations

import math

import av
import numpy as np
import pytest

from hpsp.platform.env.match import Match
from hpsp.platform.env.scenario import load_scenario
from hpsp.platform.env.spaces import action_from_names
from hpsp.platform.timebase import TICK_S
from hpsp.platform.video.compose import layout
from hpsp.platform.video.recorder import Recorder, VideoSettings
from hpsp.platform.video.topdown import team_rgb

IDLE = action_from_names()
FIRE = action_from_names(weapon="attack")
SIZE = (320, 180)  # the smallest useful frame: a test needs no more
SCENARIO = """
name = "video-test"
world = "range"
time_limit_s = {time_limit}
frame_skip = 4
goal = "none"
weapons = ["rifle"]

[world_params]
length = 16.0
width = 10.0
targets = 1

[observation]
width = 32
height = 32
audio = true
audio_rate = 22050

[[slots]]
name = "me"
team = "blue"
policy = "idle"

[[slots]]
name = "gun"
team = "red"
policy = "learned"
"""


def make_match(tmp_path, time_limit: float = 1.0) -> Match:
    path = tmp_path / "video-test.toml"
    path.write_text(SCENARIO.format(time_limit=time_limit))
    return Match(load_scenario(path), extra_observed=("me",))


def place(m: Match, slot: str, x: float, y: float, yaw: float) -> None:
    m.combat.respawn(m.sim, m.index[slot], (x, y, 0.0), yaw)


def record(tmp_path, name: str, gun_at, fire_step=None, move_to=None, agent_rate=False):
    """Films 'me' at (5, 5) facing +x for one episode while 'gun' stands at ``gun_at``
    (x, y, yaw), fires on step ``fire_step`` and is moved to ``move_to`` halfway."""
    m = make_match(tmp_path)
    rec = Recorder(m, "me", VideoSettings(*SIZE, agent_rate=agent_rate))
    out = tmp_path / f"{name}.mp4"
    rec.arm(out)
    m.reset(seed=0)
    place(m, "me", 5.0, 5.0, 0.0)
    place(m, "gun", *gun_at)
    step = 0
    while not m.done:
        if move_to is not None and step == 4:
            place(m, "gun", *move_to)
        m.step({"gun": FIRE if step == fire_step else IDLE})
        step += 1
    rec.close()
    return out, m, rec


def top_level_boxes(path) -> list[str]:
    """The MP4's top-level box types in file order."""
    data, boxes, at = path.read_bytes(), [], 0
    while at + 8 <= len(data):
        size = int.from_bytes(data[at : at + 4], "big")
        boxes.append(data[at + 4 : at + 8].decode("latin-1"))
        if size == 1:  # a 64-bit size follows the type
            size = int.from_bytes(data[at + 8 : at + 16], "big")
        if size < 8:
            break
        at += size
    return boxes


def read(path):
    """Every decoded video frame (RGB) and the sound (2, n), and the two streams."""
    with av.open(str(path)) as c:
        video, audio = c.streams.video[0], c.streams.audio[0]
        info = {
            "video_codec": video.codec_context.name,
            "pix_fmt": video.codec_context.pix_fmt,
            "size": (video.codec_context.width, video.codec_context.height),
            "audio_codec": audio.codec_context.name,
            "channels": audio.codec_context.channels,
            "audio_s": float(audio.duration * audio.time_base),
            "rate": audio.codec_context.sample_rate,
            "fps": video.average_rate,
        }
        frames, sound = [], []
        for packet in c.demux(video, audio):
            for f in packet.decode():
                if isinstance(f, av.VideoFrame):
                    frames.append(f.to_ndarray(format="rgb24"))
                else:
                    sound.append(f.to_ndarray())
    return frames, np.concatenate(sound, axis=1), info


def test_a_video_holds_h264_of_the_size_and_a_frame_per_tick_and_sound_as_long(tmp_path):
    out, m, _ = record(tmp_path, "plain", (10.0, 5.0, math.pi))
    frames, _, info = read(out)
    ticks = m.steps * m.scenario.frame_skip
    assert info["video_codec"] == "h264" and info["pix_fmt"] == "yuv420p"
    assert info["size"] == SIZE
    assert len(frames) == ticks
    assert info["fps"] == 35
    assert info["audio_codec"] == "aac" and info["channels"] == 2 and info["rate"] == 22050
    assert abs(info["audio_s"] - ticks * TICK_S) <= TICK_S
    lay = layout(*SIZE)
    fp = frames[-1][: lay.first_person.h, : lay.first_person.w]
    assert fp.std() > 10.0  # the range's walls, floor and the other agent: not a blank frame
    assert frames[-1].std() > 10.0
    assert not list(tmp_path.glob(".plain.mp4*"))  # the temporary file was renamed
    boxes = top_level_boxes(out)  # faststart: the index first, so a browser plays it at once
    assert boxes.index("moov") < boxes.index("mdat")


def test_agent_rate_makes_one_frame_per_step(tmp_path):
    out, m, _ = record(tmp_path, "steps", (10.0, 5.0, math.pi), agent_rate=True)
    frames, _, info = read(out)
    assert len(frames) == m.steps
    assert info["fps"] == 35 / 4
    assert abs(info["audio_s"] - m.steps * 4 * TICK_S) <= 4 * TICK_S


def map_pixels_like(frame: np.ndarray, rgb: tuple[int, int, int]) -> np.ndarray:
    """Where the map panel of a frame has (about) this colour."""
    r = layout(*SIZE).map
    panel = frame[r.y : r.y + r.h, r.x : r.x + r.w].astype(int)
    return (np.abs(panel - np.array(rgb)) < 60).all(axis=2)


def red_pixels_near(frame: np.ndarray, centre: tuple[int, int], radius: int) -> int:
    close = map_pixels_like(frame, team_rgb(1))
    u, v = centre
    rows = slice(max(0, v - radius), v + radius + 1)
    cols = slice(max(0, u - radius), u + radius + 1)
    return int(close[rows, cols].sum())


def test_the_map_marker_moves_where_the_agent_is_moved(tmp_path):
    start, end = (10.0, 3.0, math.pi), (12.0, 8.0, math.pi)
    out, _, rec = record(tmp_path, "moved", start, move_to=end)
    frames, _, _ = read(out)
    view = rec._map
    a, b = view.to_px(*start[:2]), view.to_px(*end[:2])
    assert math.dist(a, b) > 8  # far enough apart on the panel to tell
    radius = 4
    first, last = frames[0], frames[-1]
    assert red_pixels_near(first, a, radius) > 3 * max(1, red_pixels_near(first, b, radius))
    assert red_pixels_near(last, b, radius) > 3 * max(1, red_pixels_near(last, a, radius))


def yellow(frame: np.ndarray) -> np.ndarray:
    """Where the map panel is yellow-orange like a tracer (H.264 pales a thin line's colour)."""
    r = layout(*SIZE).map
    red, green, blue = np.moveaxis(frame[r.y : r.y + r.h, r.x : r.x + r.w].astype(int), 2, 0)
    return (red > 150) & (green > 110) & (red - blue > 90) & (green - blue > 50)


def test_a_shot_draws_a_tracer_from_the_shooter_to_where_it_struck(tmp_path):
    """The gun at (5, 8) fires along +y into the wall 2 m away on step 1 (ticks 4-7)."""
    out, _, rec = record(tmp_path, "tracer", (5.0, 8.0, math.pi / 2), fire_step=1)
    frames, _, _ = read(out)
    before, after = yellow(frames[2]), yellow(frames[8])
    assert before.sum() == 0
    rows, cols = np.nonzero(after)
    assert len(rows) >= 4
    u0, v0 = rec._map.to_px(5.0, 8.0)
    u1, v1 = rec._map.to_px(5.0, 10.0)
    # Every tracer pixel lies near the segment from the gun to the wall (a 2 px line that
    # H.264's half-resolution colour smears by a pixel or two).
    for u, v in zip(cols, rows, strict=True):
        assert min(u0, u1) - 5 <= u <= max(u0, u1) + 5 and min(v0, v1) - 5 <= v <= max(v0, v1) + 5


def energy(sound: np.ndarray) -> tuple[float, float]:
    return float((sound[0] ** 2).sum()), float((sound[1] ** 2).sum())


@pytest.mark.slow
def test_a_shot_is_heard_and_louder_in_the_ear_it_is_on(tmp_path):
    """'me' faces +x; its left is +y. The gun fires away from it, once from each side."""
    quiet = energy(read(record(tmp_path, "quiet", (5.0, 8.0, math.pi / 2))[0])[1])
    left = energy(read(record(tmp_path, "left", (5.0, 8.0, math.pi / 2), fire_step=1)[0])[1])
    right = energy(read(record(tmp_path, "right", (5.0, 2.0, -math.pi / 2), fire_step=1)[0])[1])
    assert sum(left) > 100 * max(sum(quiet), 1e-9)
    assert left[0] > 1.5 * left[1]
    assert right[1] > 1.5 * right[0]


def test_a_recorder_refuses_an_unknown_slot_and_one_whose_audio_is_not_mixed(tmp_path):
    m = make_match(tmp_path)
    with pytest.raises(ValueError, match="unknown slot 'nobody' to follow; slots"):
        Recorder(m, "nobody")
    path = tmp_path / "video-test.toml"
    unmixed = Match(load_scenario(path))
    with pytest.raises(ValueError, match=r"audio of slot 'me' is not mixed.*extra_observed"):
        Recorder(unmixed, "me")


@pytest.mark.parametrize(
    "settings, message",
    [
        ({"width": 321}, r"width must be an even integer in \[240, 3840\], got 321"),
        ({"height": 100}, r"height must be an even integer in \[136, 3840\], got 100"),
    ],
)
def test_bad_video_settings_are_refused_by_name(settings, message):
    with pytest.raises(ValueError, match=message):
        VideoSettings(**settings)


def test_an_aborted_recording_leaves_nothing_at_its_path(tmp_path):
    m = make_match(tmp_path, time_limit=2.0)
    rec = Recorder(m, "me", VideoSettings(*SIZE))
    out = tmp_path / "cut.mp4"
    rec.arm(out)
    m.reset(seed=0)
    for _ in range(3):
        m.step({"gun": IDLE})
    assert rec.recording and list(tmp_path.glob(".cut.mp4.*"))  # being written aside
    rec.abort()
    assert not out.exists() and not list(tmp_path.glob(".cut.mp4.*"))
