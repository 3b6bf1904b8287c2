"""Sound synthesis: deterministic waveforms, timbre by weapon and material, the low-pass bank."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hpsp.platform.sim.sounds import (
    SUPPORTED_RATES_HZ,
    SoundBank,
    level_db,
    sound_key,
    synthesize,
)


def centroid_hz(x, rate):
    spec = np.abs(np.fft.rfft(x.astype(np.float64))) ** 2
    f = np.fft.rfftfreq(len(x), 1 / rate)
    return float(np.sum(f * spec) / np.sum(spec))


KEYS = [
    "shot:pistol",
    "shot:rifle",
    "shot:unknown_gun",
    "empty_click:rifle",
    "reload_start:rifle",
    "reload_end:pistol",
    "footstep:concrete",
    "footstep:wood",
    "land:metal",
    "jump",
    "impact:glass",
    "impact:drywall",
    "door:wood",
    "hurt",
    "death",
]


@pytest.mark.parametrize("key", KEYS)
def test_every_sound_is_a_float32_unit_peak_deterministic_waveform(key):
    a = synthesize(key, 0, 22050, seed=1)
    b = synthesize(key, 0, 22050, seed=1)
    assert a.dtype == np.float32 and a.ndim == 1 and 100 < len(a) <= 22050
    assert np.max(np.abs(a)) == pytest.approx(1.0)
    assert a[0] != 0.0  # the sound starts at its first sample: arrival times are exact
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, synthesize(key, 0, 22050, seed=2))
    assert not np.array_equal(a[:100], synthesize(key, 1, 22050, seed=1)[:100])


def test_timbre_follows_the_material_and_the_weapon():
    rate = 22050
    glass = centroid_hz(synthesize("impact:glass", 0, rate), rate)
    concrete = centroid_hz(synthesize("impact:concrete", 0, rate), rate)
    assert glass > 1.3 * concrete
    metal = synthesize("impact:metal", 0, rate)
    drywall = synthesize("impact:drywall", 0, rate)
    assert len(metal) > len(drywall)  # metal rings on
    assert level_db("shot", "rifle") > level_db("shot", "pistol") > level_db("footstep", amount=1.5)
    assert level_db("footstep", amount=3.0) == pytest.approx(
        level_db("footstep", amount=1.5) + 6.0206, abs=1e-3
    )
    assert level_db("hit") == -np.inf
    assert sound_key("footstep", material="wood") == "footstep:wood"
    assert sound_key("shot", weapon="rifle", material="wood") == "shot:rifle"


def test_unsupported_rates_are_refused_with_the_supported_list():
    with pytest.raises(ValueError, match="11025, 22050, 44100"):
        SoundBank(48000)
    assert SUPPORTED_RATES_HZ == (11025, 22050, 44100)


def test_the_low_pass_bank_dulls_without_shifting_the_start():
    bank = SoundBank(22050)
    raw = bank.waveform("shot:rifle")
    k = bank.lowpass_index(400.0)
    assert bank.lowpass_cutoffs_hz[k] == pytest.approx(400.0, rel=0.07)
    dull = bank.filtered("shot:rifle", 0, k)
    assert dull.shape == raw.shape and dull.dtype == np.float32
    assert centroid_hz(dull, 22050) < 0.5 * centroid_hz(raw, 22050)
    assert dull[0] != 0.0  # a causal filter: the sound still starts at sample 0
    assert bank.filtered("shot:rifle", 0, -1) is raw
    assert bank.lowpass_index(1e6) == -1
    assert bank.lowpass_index(math.inf) == -1


def test_the_disk_cache_round_trips_and_the_memory_cache_reuses(tmp_path):
    first = SoundBank(11025, seed=3, cache_dir=tmp_path)
    a = first.waveform("impact:wood", 2)
    assert first.waveform("impact:wood", 2) is a
    files = list(tmp_path.glob("*.npy"))
    assert len(files) == 1 and not list(tmp_path.glob("*.tmp"))
    second = SoundBank(11025, seed=3, cache_dir=tmp_path)
    np.testing.assert_array_equal(second.waveform("impact:wood", 2), a)
    np.testing.assert_array_equal(a, synthesize("impact:wood", 2, 11025, seed=3))


def test_environments_in_one_process_share_a_bank_of_their_rate_and_seed():
    """A worker's environments synthesise each sound once, and hear what a bank of their own
    would have made."""
    from hpsp.platform.env.gym_env import HpspEnv
    from hpsp.platform.sim.sounds import SoundBank, shared_bank

    envs = [HpspEnv("arena-deathmatch", render=False) for _ in range(2)]
    try:
        banks = [env.unwrapped.match.acoustics.bank for env in envs]
        assert banks[0] is banks[1] is shared_bank(banks[0].rate_hz, banks[0].seed)
        own = SoundBank(banks[0].rate_hz, banks[0].seed)
        assert np.array_equal(banks[0].waveform("shot:rifle"), own.waveform("shot:rifle"))
        assert shared_bank(banks[0].rate_hz, banks[0].seed + 1) is not banks[0]
    finally:
        for env in envs:
            env.close()
