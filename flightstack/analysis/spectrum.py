"""Gyro spectra of the paper's flight experiments (sec. 5.2): power spectral density and band powers (Fig. 14) and
the detection of a sustained oscillation (Fig. 15A/16b).

Pure functions over a uniformly sampled series (the IMU's gyro as the vehicle flies, rad/s); scipy's Welch
estimator (Hann window, 50 % overlap, mean removed, one-sided density) does the spectral work, so the integral of
the PSD over all bins is the series' variance.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.signal import welch

# Fig. 14's range is 0-50 Hz; bands split it roughly by decade halves (the done-when asks about every band > 1 Hz)
DEFAULT_BANDS = ((0.1, 1.0), (1.0, 3.0), (3.0, 10.0), (10.0, 30.0), (30.0, 50.0))
SEGMENT_S = 4.0          # Welch segment: 0.25 Hz bins
PEAK_HALF_WIDTH = 2      # bins either side of a peak that hold a Hann-windowed sinusoid's power


def _as_2d(samples) -> np.ndarray:
    x = np.asarray(samples, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < 8:
        raise ValueError(f"need a series of at least 8 samples, got shape {np.shape(samples)}")
    return x


def _welch(x: np.ndarray, fs: float, segment_s: float):
    nperseg = int(min(x.shape[0], max(8, round(segment_s * fs))))
    return welch(x, fs=fs, window="hann", nperseg=nperseg, detrend="constant", axis=0, scaling="density")


def power_spectral_density(samples, fs: float, segment_s: float = SEGMENT_S) -> tuple[np.ndarray, np.ndarray]:
    """(f [Hz], PSD [(rad/s)^2/Hz]) of a series (N,) or (N, axes), the axes' densities summed (the power of the
    rate vector)."""
    if not fs > 0:
        raise ValueError(f"sample rate {fs!r} must be positive")
    f, p = _welch(_as_2d(samples), fs, segment_s)
    return f, p.sum(axis=1)


def band_power(f, psd, bands=DEFAULT_BANDS) -> list[dict]:
    """[{"band_hz": [lo, hi], "power": P}]: the PSD integrated over lo <= f < hi (rectangle rule over Welch's bins,
    (rad/s)^2); power None for a band above the Nyquist frequency."""
    f = np.asarray(f, float)
    psd = np.asarray(psd, float)
    df = float(f[1] - f[0]) if f.size > 1 else 0.0
    out = []
    for lo, hi in bands:
        if lo >= f[-1]:
            out.append({"band_hz": [lo, hi], "power": None})
            continue
        m = (f >= lo) & (f < hi)
        out.append({"band_hz": [lo, hi], "power": float(psd[m].sum() * df)})
    return out


AXIS_NAMES = ("x", "y", "z")


def band_power_by_axis(samples, fs: float, bands=DEFAULT_BANDS, segment_s: float = SEGMENT_S) -> dict:
    """{"x": [P per band], "y": [...], "z": [...]}: band_power of each axis of an (N, 3) rate series on its own
    (same Welch estimate), so the axes' powers add up to power_spectral_density's band power. Which axis holds a
    band's power tells the mode apart (docs/gyro_bands.md: the rhombus excess is all on the root link's z)."""
    x = _as_2d(samples)
    if x.shape[1] != len(AXIS_NAMES):
        raise ValueError(f"need a series of shape (N, 3), got {np.shape(samples)}")
    if not fs > 0:
        raise ValueError(f"sample rate {fs!r} must be positive")
    f, p = _welch(x, fs, segment_s)
    return {name: [b["power"] for b in band_power(f, p[:, k], bands)] for k, name in enumerate(AXIS_NAMES)}


def _peak_power(f, p, f0: float) -> float:
    k = int(np.argmin(np.abs(f - f0)))
    lo, hi = max(0, k - PEAK_HALF_WIDTH), min(len(f), k + PEAK_HALF_WIDTH + 1)
    return float(p[lo:hi].sum() * (f[1] - f[0]))


def detect_oscillation(rates, fs: float, band=(0.3, 20.0), min_amplitude_rad: float = 0.01,
                       min_fraction: float = 0.5, segments: int = 4, segment_s: float = SEGMENT_S) -> dict | None:
    """A sustained oscillation in angular rates (N,) or (N, axes) [rad/s], or None.

    Per axis: the strongest PSD peak f_p inside `band`; a sinusoid a sin(2 pi f t) of the angle has rate power
    P = (2 pi f a)^2 / 2, so its angle amplitude is a = sqrt(2 P) / (2 pi f_p), P the PSD summed over the peak's
    +-PEAK_HALF_WIDTH bins; f_p is refined as the power-weighted mean frequency of those bins. It counts as an
    oscillation when a >= min_amplitude_rad, the peak holds >= min_fraction of the band's power (narrow band, not
    broadband noise), and it is sustained: in each of `segments` equal parts of the series the amplitude at f_p is
    >= min_fraction of the whole series' (a decaying transient fails the later parts). The axis of the largest
    such amplitude is reported: {"amplitude_rad", "frequency_hz", "axis"}."""
    x = _as_2d(rates)
    f, p = _welch(x, fs, segment_s)
    df = f[1] - f[0]
    inband = (f >= band[0]) & (f <= band[1])
    if not inband.any():
        return None
    best = None
    n_seg = x.shape[0] // segments
    for axis in range(x.shape[1]):
        pa = p[:, axis]
        idx = np.flatnonzero(inband)
        k = int(idx[np.argmax(pa[idx])])
        lo, hi = max(0, k - PEAK_HALF_WIDTH), min(len(f), k + PEAK_HALF_WIDTH + 1)
        w = pa[lo:hi]
        if w.sum() <= 0:
            continue
        f_p = float((f[lo:hi] * w).sum() / w.sum())
        if f_p <= 0:
            continue
        peak = float(w.sum() * df)
        total = float(pa[inband].sum() * df)
        amp = math.sqrt(2.0 * peak) / (2.0 * math.pi * f_p)
        if amp < min_amplitude_rad or peak < min_fraction * total:
            continue
        sustained = n_seg >= 8
        for s in range(segments if sustained else 0):
            fs_, ps_ = _welch(x[s * n_seg:(s + 1) * n_seg, axis:axis + 1], fs, segment_s)
            a_s = math.sqrt(2.0 * _peak_power(fs_, ps_[:, 0], f_p)) / (2.0 * math.pi * f_p)
            if a_s < min_fraction * amp:
                sustained = False
                break
        if sustained and (best is None or amp > best["amplitude_rad"]):
            best = {"amplitude_rad": round(amp, 5), "frequency_hz": round(f_p, 3), "axis": axis}
    return best

