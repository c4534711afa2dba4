"""The root estimator's output-rate low-pass (issue 12, EST_YAW_LPF_HZ for z, EST_RP_LPF_HZ for x and y):
kernels.rate_lowpass against scipy.signal.butter's filter run by a plain difference equation, its closed-form gains,
and the estimator's use of it (only the output rates, each axis with its own cutoff; the attitude integration raw;
off = the raw rate bit for bit; restart after a dropout; bad cutoffs rejected)."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st
from scipy.signal import butter, freqz

import flightstack  # noqa: F401  (sets NUMBA_CACHE_DIR)
from flightstack.estimation import RootStateEstimator, kernels as K
from hal.types import ImuSample, MocapSample
from params.robot_description import load_description

DESC = load_description()


def scipy_difference_equation(x, cutoff_hz, dt):
    """Oracle: scipy's 2nd-order Butterworth (b, a) run as y_k = sum b x - sum a y, started with y = x on the first
    two samples (the estimator's start)."""
    b, a = butter(2, cutoff_hz, fs=1.0 / dt)
    y = np.array(x, float)
    for k in range(2, len(x)):
        y[k] = (b[0] * x[k] + b[1] * x[k - 1] + b[2] * x[k - 2] - a[1] * y[k - 1] - a[2] * y[k - 2]) / a[0]
    return y


def kernel_run(x, cutoff_hz, dt):
    y = np.array(x, float)
    for k in range(2, len(x)):
        y[k] = K.rate_lowpass(x[k], x[k - 1], x[k - 2], y[k - 1], y[k - 2], dt, cutoff_hz)
    return y


@settings(max_examples=40, deadline=None)
@given(st.floats(0.5, 80.0), st.sampled_from([0.005, 0.0025, 0.001, 0.01]), st.integers(0, 2 ** 31))
def test_kernel_is_scipys_butterworth(cutoff, dt, seed):
    assume(cutoff * dt < 0.45)      # past it the kernel passes the sample (tested below)
    x = np.random.default_rng(seed).normal(0.0, 1.0, 300)
    assert np.allclose(kernel_run(x, cutoff, dt), scipy_difference_equation(x, cutoff, dt), rtol=1e-9, atol=1e-9)  # poles near 1 at low cutoffs amplify rounding


@pytest.mark.parametrize("f_hz,gain", [(0.0, 1.0), (10.0, 1.0 / math.sqrt(2.0))])
def test_gain_at_zero_and_at_the_cutoff(f_hz, gain):
    """A sinusoid at the cutoff comes out at -3 dB (the pre-warped bilinear transform keeps the analogue
    Butterworth's gain there), a constant at unit gain; measured on the kernel's steady state."""
    dt, n = 0.005, 4000
    t = np.arange(n) * dt
    x = np.cos(2.0 * math.pi * f_hz * t)
    y = kernel_run(x, 10.0, dt)[n // 2:]
    amplitude = math.sqrt(2.0 * np.mean(y ** 2)) if f_hz > 0.0 else float(np.mean(y))
    assert amplitude == pytest.approx(gain, rel=2e-3)


def test_higher_frequencies_fall_as_the_filters_response():
    """At 40 Hz (200 Hz samples, 10 Hz cutoff) the output's amplitude is scipy's |H| there (~0.066)."""
    dt, n = 0.005, 4000
    t = np.arange(n) * dt
    y = kernel_run(np.sin(2.0 * math.pi * 40.0 * t), 10.0, dt)[n // 2:]
    b, a = butter(2, 10.0, fs=200.0)
    h = abs(freqz(b, a, worN=[40.0], fs=200.0)[1][0])
    assert math.sqrt(2.0 * np.mean(y ** 2)) == pytest.approx(h, rel=1e-2)
    assert h < 0.1


@pytest.mark.parametrize("cutoff,dt", [(0.0, 0.005), (-1.0, 0.005), (10.0, 0.0), (95.0, 0.005)])
def test_off_or_out_of_range_passes_the_sample(cutoff, dt):
    assert K.rate_lowpass(0.7, 0.1, -0.3, 0.2, 0.4, dt, cutoff) == 0.7


def _fly(est, gyro, n=400, dt=0.005):
    """Level, still, mocap at 100 Hz; gyro(t) the IMU's rate; the estimator's output rates per sample."""
    out = []
    for k in range(n):
        t = k * dt
        est.predict(ImuSample(t, np.asarray(gyro(t), float), np.array([0.0, 0.0, 9.80665])))
        if k % 2 == 0:
            est.update(MocapSample(t, np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])))
        out.append(np.array(est.state().angular_velocity))
    return np.array(out)


@pytest.mark.parametrize("rp,yaw", [(0.0, 10.0), (30.0, 0.0), (20.0, 10.0)])
def test_estimator_filters_each_output_rate_with_its_cutoff(rp, yaw):
    """A 40 Hz rate on every axis: each output rate is the kernel's filter of the raw rate at its axis's cutoff
    (x, y: rp; z: yaw; 0 = raw) minus the bias estimate, which is that of the unfiltered estimator; the attitude
    filter's states (it integrates the raw rate) are bit for bit those of the unfiltered estimator."""
    def gyro(t):
        return 0.05 * math.sin(2.0 * math.pi * 40.0 * t) * np.array([1.0, -0.5, 1.0])
    raw_est, lpf_est = RootStateEstimator(DESC), RootStateEstimator(DESC, rp_lpf_hz=rp, yaw_lpf_hz=yaw)
    raw, lpf = _fly(raw_est, gyro), _fly(lpf_est, gyro)
    assert np.array_equal(raw_est.snap, lpf_est.snap)
    g = np.array([gyro(k * 0.005) for k in range(400)])
    bias = g - raw                                  # the raw output is the gyro minus the bias estimate
    for i, cutoff in enumerate((rp, rp, yaw)):
        if cutoff == 0.0:
            assert np.array_equal(lpf[:, i], raw[:, i])
        else:
            assert np.allclose(lpf[:, i], kernel_run(g[:, i], cutoff, 0.005) - bias[:, i], atol=1e-12)
            assert np.std(lpf[200:, i]) < 0.5 * np.std(raw[200:, i])


def test_off_is_the_raw_rate_bit_for_bit():
    def gyro(t):
        return np.array([0.01, -0.02, 0.03 * math.sin(9.0 * t)])
    a, b = RootStateEstimator(DESC), RootStateEstimator(DESC, rp_lpf_hz=0.0, yaw_lpf_hz=0.0)
    ra, rb = _fly(a, gyro, 200), _fly(b, gyro, 200)
    assert np.array_equal(ra, rb)
    row = a.hist[a.meta[K.M_HEAD]]
    assert np.array_equal(row[K.H_RATE:K.H_RATE + 3], row[1:4])  # the columns hold the raw rates when off


def test_filter_restarts_after_a_dropout():
    """After an IMU gap longer than the estimator's longest interval (0.1 s) the filter's state is not the
    signal's: the first sample after it comes out unfiltered, and the next ones filter from there."""
    est = RootStateEstimator(DESC, rp_lpf_hz=20.0, yaw_lpf_hz=10.0)
    for k in range(50):
        est.predict(ImuSample(k * 0.005, np.zeros(3), np.array([0.0, 0.0, 9.80665])))
    t = 49 * 0.005 + 0.5
    est.predict(ImuSample(t, np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 9.80665])))
    assert est.hist[est.meta[K.M_HEAD], K.H_RATE + 2] == 1.0
    est.predict(ImuSample(t + 0.005, np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 9.80665])))
    assert est.hist[est.meta[K.M_HEAD], K.H_RATE + 2] == 1.0   # the interval before spans the gap: still a restart
    est.predict(ImuSample(t + 0.010, np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 9.80665])))
    assert est.hist[est.meta[K.M_HEAD], K.H_RATE + 2] == pytest.approx(1.0, abs=1e-12)  # a constant stays constant


@pytest.mark.parametrize("name", ["rp_lpf_hz", "yaw_lpf_hz"])
@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_bad_cutoff_is_a_clear_error(name, bad):
    with pytest.raises(ValueError, match=name):
        RootStateEstimator(DESC, **{name: bad})


def test_vehicle_reads_the_parameter():
    """EST_RP_LPF_HZ and EST_YAW_LPF_HZ are read when the flight stack starts and reach the vehicle's estimator."""
    from flightstack.parameters import ParameterRegistry
    from flightstack.parameters.definitions import DEFINITIONS
    from tools.sitl.inprocess import InProcessSitl
    for name in ("EST_RP_LPF_HZ", "EST_YAW_LPF_HZ"):
        spec = {d.name: d for d in DEFINITIONS}[name]
        assert spec.min == 0.0 and spec.reboot_required
    reg = ParameterRegistry()
    reg.set("EST_YAW_LPF_HZ", 7.5)
    reg.set("EST_RP_LPF_HZ", 31.0)
    s = InProcessSitl(DESC, reg, seed=0)
    try:
        assert s.vehicle.estimator.prm[K.P_YAW_LPF] == 7.5 and s.vehicle.estimator.prm[K.P_RP_LPF] == 31.0
    finally:
        s.close()
