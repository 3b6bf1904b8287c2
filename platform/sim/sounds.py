"""Waveform synthesis for sound events: deterministic from a seed, cached on first use."""

from __future__ import annotations

import io
import math
import os
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from hpsp.platform.fileio import atomic_write_bytes
from hpsp.platform.timebase import AUDIO_RATES_HZ

SUPPORTED_RATES_HZ = AUDIO_RATES_HZ
TRIM_LEVEL = 1e-3  # -60 dB of the peak
TAKES_PER_SOUND = 4  # variations of each sound, so repeated footsteps do not sound identical

# Levels at 1 m in "game dB": real SPL compressed so that footsteps stay audible next to gunfire
# (a real gunshot is some 90 dB above a footstep; here it is about 55). The mixer maps
# FULL_SCALE_DB to a sample peak of 1.0.
FULL_SCALE_DB = 118.0
DEFAULT_GUNSHOT_DB = 128.0
EVENT_LEVEL_DB = {
    "empty_click": 64.0,
    "reload_start": 66.0,
    "reload_end": 68.0,
    "footstep": 74.0,  # at walking speed; scaled by speed
    "jump": 62.0,
    "land": 78.0,  # at 3 m/s impact speed; scaled by impact speed
    "impact": 95.0,
    "door": 76.0,
    "hurt": 86.0,
    "death": 88.0,
}
WALK_SPEED_MPS = 1.5
LAND_REFERENCE_MPS = 3.0
SILENT_KINDS = ("hit", "kill")  # bookkeeping events: heard through hurt, death and impact


@dataclass(frozen=True)
class GunVoice:
    """How one weapon sounds: level at 1 m, crack and boom time constants, thump pitch."""

    level_db: float
    crack_s: float
    boom_s: float
    thump_hz: float
    tail_s: float
    brightness_hz: float


GUN_VOICES = {
    "pistol": GunVoice(127.0, 0.003, 0.035, 140.0, 0.18, 5000.0),
    "smg": GunVoice(126.0, 0.002, 0.030, 160.0, 0.15, 6000.0),
    "rifle": GunVoice(131.0, 0.002, 0.050, 100.0, 0.25, 7000.0),
    "shotgun": GunVoice(132.0, 0.004, 0.070, 80.0, 0.30, 3500.0),
    "sniper": GunVoice(133.0, 0.002, 0.060, 90.0, 0.35, 8000.0),
}


@dataclass(frozen=True)
class Timbre:
    """How a material sounds when struck: modal partials (Hz), their decay, and the noise band."""

    partials_hz: tuple[float, ...]
    decay_s: float
    noise_hz: float
    noise_decay_s: float


MATERIAL_TIMBRES = {
    "concrete": Timbre((180.0, 410.0), 0.025, 1800.0, 0.02),
    "brick": Timbre((220.0, 520.0), 0.025, 2000.0, 0.02),
    "drywall": Timbre((140.0, 330.0), 0.04, 1200.0, 0.03),
    "wood": Timbre((320.0, 760.0, 1300.0), 0.06, 2500.0, 0.025),
    "glass": Timbre((2300.0, 4100.0, 6300.0), 0.12, 7000.0, 0.02),
    "metal": Timbre((850.0, 1930.0, 3170.0, 4400.0), 0.30, 5000.0, 0.02),
    "earth": Timbre((90.0,), 0.03, 700.0, 0.04),
}
GENERIC_TIMBRE = Timbre((250.0, 600.0), 0.04, 1800.0, 0.03)


def check_rate(rate_hz: int) -> int:
    """Returns the rate if supported; otherwise raises ValueError naming the supported ones."""
    if rate_hz not in SUPPORTED_RATES_HZ:
        raise ValueError(
            f"rate_hz must be one of {list(SUPPORTED_RATES_HZ)} (samples per second), "
            f"got {rate_hz!r}"
        )
    return int(rate_hz)


def gun_voice(weapon: str) -> GunVoice:
    """The voice of a weapon; an unknown name gets a generic voice varied by its name."""
    if weapon in GUN_VOICES:
        return GUN_VOICES[weapon]
    u = (zlib.crc32(weapon.encode()) % 1000) / 1000.0
    return GunVoice(DEFAULT_GUNSHOT_DB, 0.003, 0.03 + 0.03 * u, 90.0 + 80.0 * u, 0.2, 5500.0)


def level_db(kind: str, weapon: str = "", amount: float = 0.0) -> float:
    """Level at 1 m (game dB) of an event, or -inf for kinds that make no sound."""
    if kind in SILENT_KINDS:
        return -math.inf
    if kind == "shot":
        return gun_voice(weapon).level_db
    base = EVENT_LEVEL_DB[kind]
    if kind == "footstep":
        return base + 20.0 * math.log10(max(amount, 0.2) / WALK_SPEED_MPS)
    if kind == "land":
        return base + 20.0 * math.log10(max(amount, 0.5) / LAND_REFERENCE_MPS)
    return base


def sound_key(kind: str, weapon: str = "", material: str = "") -> str:
    """The name of the waveform an event plays: timbre by weapon or by material."""
    if kind in ("shot", "empty_click", "reload_start", "reload_end"):
        return f"{kind}:{weapon}"
    if kind in ("footstep", "land", "impact", "door"):
        return f"{kind}:{material}"
    return kind


def _band_noise(
    rng: np.random.Generator, n: int, rate_hz: int, lo_hz: float, hi_hz: float
) -> np.ndarray:
    """White noise band-limited to [lo, hi] with soft (Gaussian in log-frequency) edges."""
    spec = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1.0 / rate_hz)
    f[0] = 1.0
    logf = np.log2(f)
    w = np.exp(-0.5 * (np.minimum(logf - math.log2(lo_hz), 0.0) / 0.7) ** 2)
    w *= np.exp(-0.5 * (np.maximum(logf - math.log2(hi_hz), 0.0) / 0.7) ** 2)
    w[0] = 0.0
    return np.fft.irfft(spec * w, n)


def _env(t: np.ndarray, decay_s: float, attack_s: float = 0.0) -> np.ndarray:
    e = np.exp(-t / decay_s)
    if attack_s > 0:
        e *= np.minimum(t / attack_s + 0.05, 1.0)
    return e


def _modes(t: np.ndarray, partials_hz, decay_s: float, rng: np.random.Generator) -> np.ndarray:
    out = np.zeros_like(t)
    for i, f in enumerate(partials_hz):
        detune = 1.0 + 0.02 * rng.standard_normal()
        out += (
            np.sin(2 * math.pi * f * detune * t + rng.uniform(0, 2 * math.pi))
            * np.exp(-t * (1.0 + 0.5 * i) / decay_s)
            / (1.0 + i)
        )
    return out


def _gunshot(v: GunVoice, rng, rate_hz: int) -> np.ndarray:
    n = int(rate_hz * (v.tail_s * 1.6 + 0.05))
    t = np.arange(n) / rate_hz
    nyq = rate_hz / 2
    crack = _band_noise(rng, n, rate_hz, 800.0, min(v.brightness_hz * 1.5, nyq))
    crack *= _env(t, v.crack_s)
    boom = _band_noise(rng, n, rate_hz, 60.0, min(v.brightness_hz / 3, nyq)) * _env(t, v.boom_s)
    thump = np.sin(2 * math.pi * v.thump_hz * t * (1.0 - 0.3 * t)) * _env(t, v.boom_s * 0.8)
    tail = _band_noise(rng, n, rate_hz, 150.0, min(2500.0, nyq)) * _env(t, v.tail_s / 2, 0.01)
    fade = np.clip((t[-1] - t) / (0.4 * t[-1]), 0.0, 1.0)  # the tail fades out, no click
    return 1.0 * crack + 0.9 * boom + 0.6 * thump + 0.08 * tail * fade


def _struck(tb: Timbre, rng, rate_hz: int, hardness: float = 1.0) -> np.ndarray:
    n = int(rate_hz * min(max(tb.decay_s, tb.noise_decay_s) * 6 + 0.02, 1.0))
    t = np.arange(n) / rate_hz
    hi = min(tb.noise_hz * hardness, rate_hz / 2)
    noise = _band_noise(rng, n, rate_hz, 100.0, hi) * _env(t, tb.noise_decay_s)
    return noise + 0.7 * _modes(t, tb.partials_hz, tb.decay_s, rng)


def _mechanism(rng, rate_hz: int, clicks: tuple[float, ...], pitch_hz: float) -> np.ndarray:
    """Metallic clicks at the given times (s): clicks, magazine out and in, bolt."""
    n = int(rate_hz * (max(clicks) + 0.08))
    t = np.arange(n) / rate_hz
    out = np.zeros(n)
    for c in clicks:
        tt = np.clip(t - c, 0.0, None)
        on = t >= c
        tick = _band_noise(rng, n, rate_hz, 1500.0, min(9000.0, rate_hz / 2)) * _env(tt, 0.004)
        out += on * (tick + 0.5 * np.sin(2 * math.pi * pitch_hz * tt) * _env(tt, 0.01))
    return out


def _voice(rng, rate_hz: int, f0_hz: float, dur_s: float, falling: float) -> np.ndarray:
    """A short vocal grunt: a glottal pulse train with a falling pitch through formant noise."""
    n = int(rate_hz * dur_s)
    t = np.arange(n) / rate_hz
    f = f0_hz * (1.0 - falling * t / dur_s)
    phase = 2 * math.pi * np.cumsum(f) / rate_hz
    src = sum(np.sin(k * phase) / k for k in range(1, 12) if k * f0_hz < rate_hz / 2)
    breath = _band_noise(rng, n, rate_hz, 300.0, min(3000.0, rate_hz / 2))
    env = np.sin(math.pi * np.clip(t / dur_s, 0, 1)) ** 0.7
    return (src + 0.3 * breath) * env


def synthesize(key: str, take: int, rate_hz: int, seed: int = 0) -> np.ndarray:
    """The waveform (float32 mono, peak 1) of sound ``key`` (see ``sound_key``), one of its takes.

    Pure: the same key, take, rate and seed always give the same samples.
    """
    check_rate(rate_hz)
    rng = np.random.default_rng([seed, zlib.crc32(key.encode()), take, rate_hz])
    kind, _, variant = key.partition(":")
    if kind == "shot":
        x = _gunshot(gun_voice(variant), rng, rate_hz)
    elif kind == "empty_click":
        x = _mechanism(rng, rate_hz, (0.0,), 2400.0)
    elif kind == "reload_start":
        x = _mechanism(rng, rate_hz, (0.0, 0.09), 900.0)
    elif kind == "reload_end":
        x = _mechanism(rng, rate_hz, (0.0, 0.22, 0.3), 1100.0)
    elif kind in ("footstep", "land", "impact", "door"):
        tb = MATERIAL_TIMBRES.get(variant, GENERIC_TIMBRE)
        if kind == "footstep":
            x = _struck(tb, rng, rate_hz, hardness=0.5) * 0.8
        elif kind == "land":
            x = _struck(tb, rng, rate_hz, hardness=0.4) + 0.5 * _struck(tb, rng, rate_hz, 0.3)
        elif kind == "impact":
            x = _struck(tb, rng, rate_hz, hardness=2.5)
        else:  # a door: the hinge creaks, then the leaf knocks against its stop
            n = int(0.35 * rate_hz)
            t = np.arange(n) / rate_hz
            creak = np.sin(2 * math.pi * np.cumsum(420 + 180 * np.sin(9 * t)) / rate_hz)
            creak *= np.sin(math.pi * t / t[-1]) * 0.4
            x = np.concatenate([creak, _struck(tb, rng, rate_hz, 0.8)])
    elif kind == "jump":
        x = _band_noise(rng, int(0.12 * rate_hz), rate_hz, 200.0, 1500.0) * _env(
            np.arange(int(0.12 * rate_hz)) / rate_hz, 0.03, 0.01
        )
    elif kind == "hurt":
        x = _voice(rng, rate_hz, 180.0 + 20.0 * take, 0.28, 0.3)
    elif kind == "death":
        x = _voice(rng, rate_hz, 150.0 + 10.0 * take, 0.8, 0.55)
    else:
        raise ValueError(f"no sound for key '{key}'")
    x = np.asarray(x, dtype=np.float64)
    x /= np.max(np.abs(x))
    # Below -60 dB the rest is silence; trimming it keeps mixing cheap.
    x = x[: int(np.flatnonzero(np.abs(x) > TRIM_LEVEL)[-1]) + 1]
    x[0] = x[0] if x[0] != 0 else 1e-6  # a sound starts at its first sample, audibly or not
    return x.astype(np.float32)


_SHARED_BANKS: dict[tuple[int, int], SoundBank] = {}


def shared_bank(rate_hz: int, seed: int) -> SoundBank:
    """This process's ``SoundBank`` of a rate and seed, made on first use: the environments
    a training worker steps side by side share one synthesis and one copy of its waveforms
    (eight banks of the same sounds made each its own and held eight copies, a cost in time and
    in cache; the waveforms are the same, as the seed fixes them)."""
    key = (int(rate_hz), int(seed))
    bank = _SHARED_BANKS.get(key)
    if bank is None:
        bank = _SHARED_BANKS[key] = SoundBank(*key)
    return bank


def user_cache_dir() -> Path:
    """Where waveforms may be cached on disk: $XDG_CACHE_HOME/hpsp/sounds (or ~/.cache)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "hpsp" / "sounds"


class SoundBank:
    """Synthesised waveforms and their low-passed versions for one sample rate, made on first use.

    The low-pass bank holds each waveform filtered by a one-pole low-pass at cutoffs spaced a
    sixth of an octave apart, so the mixer can play a sound muffled by any set of walls without
    filtering at run time.

    Args:
        rate_hz: 11025, 22050 or 44100.
        seed: synthesis seed; the same seed gives the same waveforms.
        cache_dir: if given, waveforms are also kept there as ``.npy`` files (written atomically)
            and read back by later processes. ``None`` keeps them in memory only.
    """

    LOWPASS_BASE_HZ = 50.0
    LOWPASS_STEPS_PER_OCTAVE = 6

    def __init__(self, rate_hz: int = 22050, seed: int = 0, cache_dir: Path | str | None = None):
        self.rate_hz = check_rate(rate_hz)
        self.seed = int(seed)
        self.cache_dir = Path(cache_dir) if cache_dir is not None else None
        top = 0.45 * self.rate_hz
        n = math.floor(self.LOWPASS_STEPS_PER_OCTAVE * math.log2(top / self.LOWPASS_BASE_HZ))
        self.lowpass_cutoffs_hz = self.LOWPASS_BASE_HZ * 2.0 ** (
            np.arange(n + 1) / self.LOWPASS_STEPS_PER_OCTAVE
        )
        self._waves: dict[tuple[str, int], np.ndarray] = {}
        self._filtered: dict[tuple[str, int, int], np.ndarray] = {}

    def waveform(self, key: str, take: int = 0) -> np.ndarray:
        """The unfiltered waveform (float32, peak 1) of a sound key and take."""
        k = (key, take % TAKES_PER_SOUND)
        wave = self._waves.get(k)
        if wave is None:
            wave = self._load_or_synthesize(*k)
            wave.setflags(write=False)
            self._waves[k] = wave
        return wave

    def lowpass_index(self, cutoff_hz: float) -> int:
        """Index in the bank nearest to a cutoff, or -1 if the cutoff is above the bank."""
        if cutoff_hz > self.lowpass_cutoffs_hz[-1] * 2 ** (0.5 / self.LOWPASS_STEPS_PER_OCTAVE):
            return -1
        k = round(
            self.LOWPASS_STEPS_PER_OCTAVE * math.log2(max(cutoff_hz, 1e-3) / self.LOWPASS_BASE_HZ)
        )
        return min(max(k, 0), len(self.lowpass_cutoffs_hz) - 1)

    def filtered(self, key: str, take: int, lowpass_index: int) -> np.ndarray:
        """The waveform through the bank's one-pole low-pass ``lowpass_index`` (-1: unfiltered)."""
        if lowpass_index < 0:
            return self.waveform(key, take)
        k = (key, take % TAKES_PER_SOUND, lowpass_index)
        out = self._filtered.get(k)
        if out is None:
            fc = self.lowpass_cutoffs_hz[lowpass_index]
            a = 1.0 - math.exp(-2.0 * math.pi * fc / self.rate_hz)
            out = _one_pole(self.waveform(key, take), a)
            out.setflags(write=False)
            self._filtered[k] = out
        return out

    def warm(self, keys: list[str] | tuple[str, ...]) -> None:
        """Makes every take and low-pass version of the given sound keys now, not on first use.

        A scenario that calls this at set-up never pays for synthesis during an episode.
        """
        for key in keys:
            for take in range(TAKES_PER_SOUND):
                for k in range(-1, len(self.lowpass_cutoffs_hz)):
                    self.filtered(key, take, k)

    def _load_or_synthesize(self, key: str, take: int) -> np.ndarray:
        if self.cache_dir is None:
            return synthesize(key, take, self.rate_hz, self.seed)
        safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in key)
        path = self.cache_dir / (
            f"{safe}-{zlib.crc32(key.encode()):08x}-{take}-{self.rate_hz}-{self.seed}.npy"
        )
        if path.exists():
            try:
                return np.load(path, allow_pickle=False)
            except (OSError, ValueError):
                pass  # a damaged cache file is made again below
        wave = synthesize(key, take, self.rate_hz, self.seed)
        try:
            buf = io.BytesIO()
            np.save(buf, wave, allow_pickle=False)
            atomic_write_bytes(path, buf.getvalue())
        except OSError:
            pass  # a read-only cache only costs the synthesis next time
        return wave


@njit(cache=True)
def _one_pole(x, a):
    """y[n] = y[n-1] + a (x[n] - y[n-1]) from rest, in float64, as float32."""
    out = np.empty(x.shape[0], dtype=np.float32)
    y = 0.0
    for n in range(x.shape[0]):
        y += a * (x[n] - y)
        out[n] = y
    return out
