"""The root estimator's model of the board's accelerometer DLPF (issue 13, grasp5): kernels.accel_dlpf_inverse
against a plain numpy implementation and against the filter it inverts (scipy.signal.lfilter, and the simulator's own
BoardImu low-pass), and the estimator's use of it (parameters, history columns, velocity through the filter)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.signal import lfilter

import flightstack  # noqa: F401  (sets NUMBA_CACHE_DIR)
from flightstack.estimation import RootStateEstimator, kernels as K
from hal.types import ImuSample, MocapSample
from params.robot_description import load_description

DESC = load_description()
vec = st.lists(st.floats(-50.0, 50.0), min_size=3, max_size=3).map(np.array)


def numpy_inverse(f, f_prev, dt, cutoff_hz):
    """Oracle: the DLPF written as f = f_prev + alpha (a - f_prev) solved for a with numpy."""
    alpha = -np.expm1(-2.0 * np.pi * cutoff_hz * dt) if cutoff_hz > 0.0 and dt > 0.0 else 0.0
    if alpha == 0.0:
        return np.array(f, float)
    return np.asarray(f_prev) + (np.asarray(f) - np.asarray(f_prev)) / alpha


@settings(max_examples=60, deadline=None)
@given(vec, vec, st.floats(1e-4, 0.2), st.floats(0.0, 500.0))
def test_kernel_matches_numpy(f, f_prev, dt, cutoff):
    out = np.empty(3)
    K.accel_dlpf_inverse(f, f_prev, dt, cutoff, out)
    assert np.allclose(out, numpy_inverse(f, f_prev, dt, cutoff), rtol=1e-12, atol=1e-9)


def test_zero_cutoff_or_interval_passes_samples_through():
    out = np.empty(3)
    f = np.array([1.0, -2.0, 9.8])
    for cutoff, dt in ((0.0, 0.005), (5.7, 0.0), (5.7, -1.0)):
        K.accel_dlpf_inverse(f, np.zeros(3), dt, cutoff, out)
        assert np.array_equal(out, f)


def test_inverse_recovers_the_input_of_scipy_lfilter():
    """A first-order low-pass y_k = (1 - alpha) y_k-1 + alpha x_k (scipy's lfilter) on a random signal; the inverse
    of each filtered pair gives the signal back."""
    rng = np.random.default_rng(3)
    dt, cutoff = 0.005, 5.7
    alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff * dt)
    x = rng.normal(0.0, 2.0, (400, 3))
    y = lfilter([alpha], [1.0, alpha - 1.0], x, axis=0, zi=np.outer([1.0 - alpha], x[0]))[0]
    out = np.empty(3)
    for k in range(1, len(x)):
        K.accel_dlpf_inverse(y[k], y[k - 1], dt, cutoff, out)
        assert np.allclose(out, x[k], atol=1e-9)


def test_inverse_recovers_the_simulated_board_low_pass():
    """The simulator's BoardImu runs its DLPF at the output rate (sim_bridge/sensors.py); its noise-free samples
    taken back through the inverse give the specific force it was fed (FLU; the board reports FRD)."""
    from sim_bridge.sensors import BoardImu
    spec = {"rate_hz": 200.0, "gyro_noise_density": 0.0, "accel_noise_density": 0.0, "gyro_lpf_hz": 51.2,
            "accel_lpf_hz": 5.7, "gyro_random_walk": 0.0, "accel_random_walk": 0.0, "rotor_mass_kg": 0.0,
            "balance_grade_mm_s": 0.0, "gyro_vibration_ratio": 0.0}
    imu = BoardImu(spec, np.random.default_rng(0), np.zeros(3), np.zeros(3), 4, 7.6, 30.0, 100.0)
    frd = np.array([1.0, -1.0, -1.0])
    t = np.arange(200) * 0.005
    truth = np.stack([0.5 * np.sin(7.0 * t), np.cos(3.0 * t), 9.8 + np.sin(20.0 * t) ** 2], axis=1)
    reported = np.array([imu.sample(tk, (0.0, 0.0, 0.0), tuple(a), np.zeros(4), 1.0).accel for tk, a in
                         zip(t, truth)]) * frd
    out = np.empty(3)
    worst = 0.0
    for k in range(1, len(t)):
        K.accel_dlpf_inverse(reported[k], reported[k - 1], 0.005, 5.7, out)
        worst = max(worst, float(np.max(np.abs(out - truth[k]))))
    assert worst < 1e-9
    assert float(np.max(np.abs(reported[1:] - truth[1:]))) > 0.1   # the filter's lag is there to undo


def test_estimator_keeps_the_reported_sample_and_integrates_the_inverse():
    est = RootStateEstimator(DESC, accel_lpf_hz=5.7)
    f0, f1 = np.array([0.0, 0.0, 9.8]), np.array([0.2, 0.0, 9.9])
    est.predict(ImuSample(0.0, np.zeros(3), f0))
    est.predict(ImuSample(0.005, np.zeros(3), f1))
    row = est.hist[est.meta[K.M_HEAD]]
    assert np.array_equal(row[7:10], f1)
    assert np.allclose(row[4:7], numpy_inverse(f1, f0, 0.005, 5.7), atol=1e-12)
    plain = RootStateEstimator(DESC)        # default: no filter model (the samples are the specific force)
    plain.predict(ImuSample(0.0, np.zeros(3), f0))
    plain.predict(ImuSample(0.005, np.zeros(3), f1))
    assert np.array_equal(plain.hist[plain.meta[K.M_HEAD], 4:7], f1)


def test_estimator_on_a_filtered_accelerometer_follows_the_unfiltered_one():
    """A step of 1 m/s^2 up, level, mocap at 100 Hz: through the 5.7 Hz filter with the filter modelled the
    velocity matches the run with the unfiltered samples (to the discretisation), unmodelled it lags by tau a."""
    dt, cutoff = 0.005, 5.7
    alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff * dt)
    runs = {}
    for name, filt, model in (("truth", False, 0.0), ("modelled", True, cutoff), ("unmodelled", True, 0.0)):
        est = RootStateEstimator(DESC, accel_lpf_hz=model, imu_position=[0, 0, 0], mocap_position=[0, 0, 0])
        f, z, v, vel = 9.80665, 0.0, 0.0, []
        for k in range(400):
            t = k * dt
            a = 1.0 if t >= 1.0 else 0.0
            f = f + alpha * (a + 9.80665 - f) if filt else a + 9.80665
            est.predict(ImuSample(t, np.zeros(3), np.array([0.0, 0.0, f])))
            if k % 2 == 0:
                est.update(MocapSample(t, np.array([0.0, 0.0, z]), np.array([1.0, 0, 0, 0])))
            z += v * dt + 0.5 * a * dt * dt
            v += a * dt
            vel.append(float(est.state().velocity[2]))
        runs[name] = np.array(vel)
    assert float(np.max(np.abs(runs["modelled"] - runs["truth"]))) < 1e-9
    assert float(np.max(np.abs(runs["unmodelled"] - runs["truth"]))) > 0.5 / (2.0 * math.pi * cutoff) * 1.0


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_bad_cutoff_is_a_clear_error(bad):
    with pytest.raises(ValueError, match="accel_lpf_hz"):
        RootStateEstimator(DESC, accel_lpf_hz=bad)


def test_sitl_configures_the_estimator_for_the_simulated_board():
    """dragon sitl / InProcessSitl set EST_ACC_LPF_HZ to the profile's DLPF (the realistic board's 5.7 Hz, the
    parameter's default: the lab's setAccelLpf(6)), 0 for the ideal world's unfiltered IMU."""
    from flightstack.parameters import ParameterRegistry
    from sim_bridge.profiles import load_profile
    from tools.sitl.runner import board_sets
    realistic = load_profile("realistic")
    assert board_sets(None) == ["EST_ACC_LPF_HZ=0"]
    assert board_sets(realistic) == ["EST_ACC_LPF_HZ=5.7"]
    assert ParameterRegistry().get("EST_ACC_LPF_HZ") == pytest.approx(float(realistic["imu"]["accel_lpf_hz"]))
