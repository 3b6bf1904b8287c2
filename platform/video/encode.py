"""MP4 writing through PyAV (its own ffmpeg): H.264 yuv420p with faststart, AAC stereo sound."""

from __future__ import annotations

import contextlib
import os
from fractions import Fraction
from pathlib import Path

import numpy as np

from hpsp.platform.fileio import replace_with, temporary_beside, unwritable_reason

# x264's speed preset: "veryfast" encodes a 960x540 frame in a few milliseconds on one core,
# a small share of a frame's rendering, at a size a browser plays without trouble.
X264_PRESET = "veryfast"
X264_CRF = "23"  # x264's default quality
AAC_BIT_RATE = 128_000  # stereo, bits per second


def check_output_path(path: Path) -> Path:
    """Checks that an MP4 can be written at ``path``, creating its folder if it is missing.

    Called before any rendering, so that a bad path costs nothing.

    Raises:
        ValueError: the path does not end in .mp4, is a folder, or its folder cannot be made or
            written (nothing is created for a bad name).
    """
    path = Path(path)
    if path.suffix.lower() != ".mp4":
        raise ValueError(f"must be the path of an .mp4 file, got '{path}'")
    if path.is_dir():
        raise ValueError(f"'{path}' is a folder, not an .mp4 file")
    folder = path.parent
    reason = unwritable_reason(folder)
    if reason is not None:
        raise ValueError(f"'{path}': its folder '{folder}' cannot be written: {reason}")
    return path


class Mp4Writer:
    """Writes an episode's frames and sound into an MP4 that appears at ``path`` only when done.

    Frames and audio go to a hidden temporary file beside ``path``; ``close`` finishes the
    streams and renames it into place, ``abort`` deletes it. A process killed mid-way leaves at
    most that hidden file, never a partial file at ``path``.

    Args:
        path: the .mp4 to write.
        width, height: frame size in pixels, even numbers (yuv420p halves the colour planes).
        fps: frames per second, a Fraction for rates such as 35/4.
        audio_rate_hz: sample rate of the stereo sound; None for a silent video.
    """

    def __init__(
        self,
        path: Path,
        width: int,
        height: int,
        fps: Fraction,
        audio_rate_hz: int | None = None,
    ):
        import av  # imported here: only videos need it

        for name, value in (("width", width), ("height", height)):
            if not isinstance(value, int) or value < 16 or value % 2:
                raise ValueError(f"{name} must be an even integer of at least 16, got {value!r}")
        self.path = Path(path)
        self.width, self.height = width, height
        fd, tmp = temporary_beside(self.path, suffix=".tmp.mp4")
        os.close(fd)
        self.tmp_path = Path(tmp)
        self.frames = 0
        self.audio_samples = 0
        try:
            self._out = av.open(
                str(self.tmp_path), "w", format="mp4", options={"movflags": "+faststart"}
            )
            v = self._out.add_stream("libx264", rate=Fraction(fps))
            v.width, v.height, v.pix_fmt = width, height, "yuv420p"
            v.options = {"preset": X264_PRESET, "crf": X264_CRF}
            self._video = v
            self._audio = None
            if audio_rate_hz is not None:
                a = self._out.add_stream("aac", rate=int(audio_rate_hz))
                a.layout = "stereo"
                a.bit_rate = AAC_BIT_RATE
                self._audio = a
        except BaseException:
            self.tmp_path.unlink(missing_ok=True)
            raise
        self._av = av

    def add_frame(self, rgb: np.ndarray) -> None:
        """One uint8 (height, width, 3) RGB frame."""
        if rgb.shape != (self.height, self.width, 3) or rgb.dtype != np.uint8:
            raise ValueError(
                f"frame must be uint8 ({self.height}, {self.width}, 3), got {rgb.dtype} {rgb.shape}"
            )
        frame = self._av.VideoFrame.from_ndarray(rgb, format="rgb24")
        frame.pts = self.frames
        self.frames += 1
        self._out.mux(self._video.encode(frame))

    def add_audio(self, samples: np.ndarray) -> None:
        """Float (2, n) stereo samples in [-1, 1], following the ones before."""
        if self._audio is None:
            raise ValueError("this writer has no audio stream (audio_rate_hz=None)")
        samples = np.ascontiguousarray(samples, dtype=np.float32)
        if samples.ndim != 2 or samples.shape[0] != 2:
            raise ValueError(f"audio must have shape (2, n), got {samples.shape}")
        if samples.shape[1] == 0:
            return
        frame = self._av.AudioFrame.from_ndarray(samples, format="fltp", layout="stereo")
        frame.sample_rate = self._audio.rate
        frame.pts = self.audio_samples
        self.audio_samples += samples.shape[1]
        self._out.mux(self._audio.encode(frame))

    def close(self) -> Path:
        """Flushes both encoders, finishes the file and renames it to ``path``."""
        try:
            self._out.mux(self._video.encode(None))
            if self._audio is not None:
                self._out.mux(self._audio.encode(None))
            self._out.close()
            replace_with(self.tmp_path, self.path)
        except BaseException:
            self.abort()
            raise
        return self.path

    def abort(self) -> None:
        """Drops the video: the temporary file is deleted, nothing appears at ``path``."""
        with contextlib.suppress(Exception):  # a container that failed half-way may not close
            self._out.close()
        self.tmp_path.unlink(missing_ok=True)
