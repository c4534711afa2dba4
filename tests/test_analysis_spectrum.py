"""PSD, band power and the oscillation detector against synthetic signals with closed-form answers."""
import math

import numpy as np
import pytest

from flightstack.analysis.spectrum import band_power, detect_oscillation, power_spectral_density

FS = 200.0


def _t(seconds):
    return np.arange(int(seconds * FS)) / FS


def test_white_noise_band_power_is_its_share_of_the_variance():
    """White noise of variance s^2 has the flat one-sided PSD 2 s^2 / fs: band [lo, hi) holds s^2 2 (hi - lo) / fs."""
    rng = np.random.default_rng(1)
    s = 0.3
    x = rng.normal(0.0, s, (int(600 * FS), 3))
    f, p = power_spectral_density(x, FS)
    np.testing.assert_allclose(np.median(p[5:-5]), 3 * 2 * s * s / FS, rtol=0.05)
    for b in band_power(f, p, ((1.0, 3.0), (10.0, 30.0))):
        lo, hi = b["band_hz"]
        assert b["power"] == pytest.approx(3 * s * s * 2 * (hi - lo) / FS, rel=0.05)
    assert band_power(f, p, ((150.0, 300.0),))[0]["power"] is None      # above Nyquist (100 Hz)


def test_sine_power_lands_in_its_band():
    """a sin(2 pi f0 t): mean square a^2 / 2, all of it in the band holding f0."""
    a, f0 = 0.2, 5.0
    x = a * np.sin(2 * math.pi * f0 * _t(60))
    f, p = power_spectral_density(x, FS)
    bands = band_power(f, p, ((1.0, 3.0), (3.0, 10.0), (10.0, 30.0)))
    assert bands[1]["power"] == pytest.approx(a * a / 2, rel=0.02)
    assert bands[0]["power"] < 1e-4 * bands[1]["power"] and bands[2]["power"] < 1e-4 * bands[1]["power"]


@pytest.mark.parametrize("amp,freq", [(0.05, 2.3), (0.02, 0.8), (0.1, 6.0)])
def test_sustained_oscillation_amplitude_and_frequency(amp, freq):
    """Angle amp sin(2 pi f t) -> gyro 2 pi f amp cos(2 pi f t) on one axis, plus gyro noise on all three."""
    rng = np.random.default_rng(2)
    t = _t(30)
    g = rng.normal(0.0, 0.005, (t.size, 3))
    g[:, 0] += 2 * math.pi * freq * amp * np.cos(2 * math.pi * freq * t)
    osc = detect_oscillation(g, FS)
    assert osc is not None and osc["axis"] == 0
    assert osc["frequency_hz"] == pytest.approx(freq, abs=0.05)
    assert osc["amplitude_rad"] == pytest.approx(amp, rel=0.1)


def test_no_oscillation_in_noise_small_motion_or_a_decaying_transient():
    rng = np.random.default_rng(3)
    t = _t(30)
    assert detect_oscillation(rng.normal(0.0, 0.05, (t.size, 3)), FS) is None          # broadband
    tiny = 2 * math.pi * 2.0 * 0.003 * np.cos(2 * math.pi * 2.0 * t)                    # 3 mrad < 10 mrad
    assert detect_oscillation(tiny, FS) is None
    decaying = 2 * math.pi * 2.0 * 0.1 * np.exp(-t / 3.0) * np.cos(2 * math.pi * 2.0 * t)
    assert detect_oscillation(decaying, FS) is None


def test_bad_input_is_one_clear_error():
    with pytest.raises(ValueError, match="at least 8 samples"):
        power_spectral_density([1.0, 2.0], FS)
    with pytest.raises(ValueError, match="sample rate"):
        power_spectral_density(np.zeros(100), 0.0)


def test_band_power_by_axis_splits_the_total_and_finds_the_axis():
    """A 2 Hz sine on z only: its power is in z's 1-3 Hz band; per band the three axes add up to the total."""
    from flightstack.analysis.spectrum import band_power_by_axis
    rng = np.random.default_rng(4)
    t = _t(60)
    g = rng.normal(0.0, 0.002, (t.size, 3))
    g[:, 2] += 0.05 * np.sin(2 * math.pi * 2.0 * t)
    axes = band_power_by_axis(g, FS)
    total = band_power(*power_spectral_density(g, FS))
    for i, b in enumerate(total):
        assert sum(axes[a][i] for a in "xyz") == pytest.approx(b["power"], rel=1e-9)
    k = [b["band_hz"] for b in total].index([1.0, 3.0])
    assert axes["z"][k] == pytest.approx(0.05 ** 2 / 2, rel=0.05)
    assert axes["x"][k] < 0.01 * axes["z"][k] and axes["y"][k] < 0.01 * axes["z"][k]
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        band_power_by_axis(np.zeros((100, 2)), FS)
