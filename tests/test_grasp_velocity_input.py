"""The wrench observer's velocity input through the IMU's accelerometer filter (issue 13, the box's Alg. 2 overshoot).

Eq 104 takes the momentum m v from the CoG velocity, which the root-link estimator gets mostly from the accelerometer
(its mocap correction has a bandwidth near 1 Hz). The realistic IMU is the spinal board's ICM-20948 with the lab's
accelerometer DLPF of 5.7 Hz (sim_bridge/profiles/realistic.yaml, jsk icm_20948.cpp setAccelLpf(6)), a first-order lag
of 28 ms. The estimator integrates the filtered specific force as if it were current: in the box hand-over (realistic,
seed 0) the root link swings at up to 0.25 rad/s and its estimated vertical velocity was off the truth by -0.031 to
+0.029 m/s, the CoG velocity by up to 0.035 m/s, so K_w m dv = 5 x 7.6 x 0.03 = 1.1 N entered w^_z and Alg. 2 kept
0.339 kg; replayed with the true CoG velocity the same observer and Alg. 2 give 0.315 kg, and the bridge's own
object-on-robot contact force through the observer's filter 0.315 kg (docs/grasping.md).

Bound: Alg. 2 within 5 % of the 0.32 kg box needs |K_w m dv| <= 0.05 x 0.32 x g, i.e. dv <= 4 mm/s for the quad's
7.6 kg at K_w = 5/s. The first test checks the harness (an unfiltered accelerometer, estimator without a filter model,
is tracked within the bound); the second is the defect: the estimator configured with the board's DLPF
(EST_ACC_LPF_HZ, kernels.accel_dlpf_inverse) tracks the filtered accelerometer within the bound (before it modelled
the filter: 31 mm/s here); the third pins what the model is for: without it the filtered accelerometer is 8x over.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from flightstack.estimation import RootStateEstimator
from hal.types import ImuSample, MocapSample

Q_LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
GRAVITY = 9.80665
PROFILE = Path(__file__).resolve().parents[1] / "sim_bridge" / "profiles" / "realistic.yaml"
# 5 % of the 0.32 kg box as a force, over the observer's K_w m (Table 2's K_w = 5/s, the quad's 7.6 kg)
DV_BOUND = 0.05 * 0.32 * GRAVITY / (5.0 * 7.6)


def _max_velocity_error(accel_lpf_hz: float | None, modelled_lpf_hz: float = 0.0) -> float:
    """Largest |v_z estimated - v_z true| around a vertical velocity pulse of 0.1 m/s over 0.3 s (peak 1.05 m/s^2,
    the size of the root link's swing at the box's release), level attitude; the accelerometer's specific force
    through a first-order low-pass of accel_lpf_hz (None: unfiltered), sampled at 200 Hz; mocap at 100 Hz,
    noise-free, stamped at capture. Truth integrated at 1 kHz. The estimator models a DLPF of modelled_lpf_hz."""
    est = RootStateEstimator(accel_lpf_hz=modelled_lpf_hz)
    dt, amp, width, t0 = 1e-3, 0.1, 0.3, 2.0
    alpha = 1.0 - math.exp(-2.0 * math.pi * accel_lpf_hz * dt) if accel_lpf_hz else 1.0
    f_meas, z, v, worst = GRAVITY, 0.0, 0.0, 0.0
    for k in range(int(3.0 / dt)):
        t = k * dt
        s = (t - t0) / width
        a = amp * math.pi / width * math.sin(2.0 * math.pi * s) if 0.0 <= s <= 1.0 else 0.0
        f_meas += alpha * ((a + GRAVITY) - f_meas)
        z += v * dt + 0.5 * a * dt * dt
        v += a * dt
        if k % 5 == 0:
            est.predict(ImuSample(t, np.zeros(3), np.array([0.0, 0.0, f_meas])))
        if k % 10 == 0:
            est.update(MocapSample(t, np.array([0.0, 0.0, z]), Q_LEVEL))
            if t > t0 - 0.5:
                worst = max(worst, abs(float(est.state().velocity[2]) - v))
    return worst


def test_the_estimator_tracks_an_unfiltered_accelerometer_within_the_mass_bound():
    assert _max_velocity_error(None) < 0.25 * DV_BOUND


def _realistic_lpf() -> float:
    lpf = float(yaml.safe_load(PROFILE.read_text())["imu"]["accel_lpf_hz"]["value"])
    assert lpf == pytest.approx(5.7)
    return lpf


def test_the_estimator_tracks_the_realistic_accelerometer_within_the_mass_bound():
    lpf = _realistic_lpf()
    assert _max_velocity_error(lpf, modelled_lpf_hz=lpf) < DV_BOUND


def test_the_filtered_accelerometer_taken_as_current_misses_the_bound():
    assert _max_velocity_error(_realistic_lpf(), modelled_lpf_hz=0.0) > 5.0 * DV_BOUND
