"""The wrench observer's velocity input filter (OBS_VEL_LPF_HZ, issue 13): exact first-order step response, no bias
on a constant external wrench, and the velocity noise's share of the force estimate reduced."""
import numpy as np
import pytest

from flightstack.grasp.observer import WrenchObserver, low_pass_step


@pytest.mark.parametrize("fc,dt", [(10.0, 0.01), (2.0, 0.005), (50.0, 0.001)])
def test_low_pass_step_is_the_first_order_step_response_at_the_samples(fc, dt):
    tau = 1.0 / (2.0 * np.pi * fc)
    y = low_pass_step(None, np.zeros(3), dt, fc)
    for k in range(1, 200):
        y = low_pass_step(y, np.ones(3), dt, fc)
        np.testing.assert_allclose(y, 1.0 - np.exp(-k * dt / tau), rtol=0, atol=1e-12)


def test_low_pass_step_starts_at_its_input_and_passes_through_when_off():
    x = np.array([0.3, -1.0, 2.0])
    np.testing.assert_array_equal(low_pass_step(None, x, 0.01, 10.0), x)
    np.testing.assert_array_equal(low_pass_step(np.zeros(3), x, 0.01, 0.0), x)


def _observe(cutoff_hz, seed, n=3000, dt=0.01, sigma_v=0.002, f_ext=-3.14):
    """A still rigid body held by rotors that carry its weight and a constant external force; the observer sees its
    velocity with white noise sigma_v (the estimator's, m/s) through the filter."""
    rng = np.random.default_rng(seed)
    m, inertia, g = 4.5, np.diag([0.1, 0.1, 0.2]), 9.80665
    obs = WrenchObserver([5, 5, 5, 2.5, 2.5, 2.5], gravity=g)
    wrench = np.array([0.0, 0.0, m * g - f_ext, 0.0, 0.0, 0.0])
    v_f = om_f = None
    fz = np.empty(n)
    for k in range(n):
        v_f = low_pass_step(v_f, rng.normal(0.0, sigma_v, 3), dt, cutoff_hz)
        om_f = low_pass_step(om_f, np.zeros(3), dt, cutoff_hz)
        fz[k] = obs.update(dt, m, inertia, v_f, om_f, np.eye(3), wrench)[2]
    return fz[n // 3:]


def test_the_filtered_observer_recovers_a_constant_force_without_bias():
    for fc in (0.0, 10.0):
        fz = _observe(fc, seed=1)
        assert abs(fz.mean() - (-3.14)) < 0.01 * 3.14


def test_the_filter_cuts_the_velocity_noise_in_the_force_estimate():
    raw = np.std(_observe(0.0, seed=2))
    filt = np.std(_observe(10.0, seed=2))
    assert raw > 0.03                 # K_w m sigma_v = 0.045 N of white noise reaches w^_z unfiltered
    assert filt < raw / 1.5
