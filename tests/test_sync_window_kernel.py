"""The sync window's compiled per-tick kernel (runtime/sync_kernel.py) against the Python form it replaced in the
vehicle's tick (WindowStats.add_control / add_roll_rates / add_truth / add_truth_height on the truth errors as
Vehicle._truth_errors computed them), bit for bit, on random windows (issue 11 item 4)."""
import math

import numpy as np
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from flightstack.control.pose_control import attitude_error
from flightstack.runtime import sync as S
from flightstack.runtime.sync_kernel import truth_rotation_kernel, window_tick
from params.rotation import quat_to_rot, rot_from_rpy

_q = arrays(np.float64, 4, elements=st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)).filter(
    lambda q: float(np.dot(q, q)) > 1e-6)


@given(_q)
def test_truth_rotation_kernel_is_quat_to_rot_bit_for_bit(q):
    assert np.array_equal(truth_rotation_kernel(q), quat_to_rot(q))
    assert np.array_equal(truth_rotation_kernel(q), S.truth_rotation(q))


def _python_tick(w, errors, saturated, phi_rate, gt, body_R, target_pos, R_des):
    """The vehicle's window work before the kernel (the oracle)."""
    w.add_control(errors, saturated)
    if phi_rate is not None:
        w.add_roll_rates(phi_rate)
    if gt is not None:
        q, cog, vel = gt
        R_true = S.truth_rotation(q) @ body_R.T
        e_pos = target_pos - cog
        e_att = attitude_error(R_true, R_des)
        tilt = math.acos(max(-1.0, min(1.0, float(R_true[2, 2]))))
        w.add_truth(e_pos, e_att, tilt)
        w.add_truth_height(float(cog[2]), float(vel[2]))


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(1, 60), st.sampled_from([0, 3, 4, 6, 8, 12, 16]),
       st.floats(0.0, 1.0))
def test_window_tick_is_the_python_window_bit_for_bit(seed, ticks, n_rotors, truth_share):
    """Random ticks (errors of all sizes and repeated maxima, saturation, roll rates of 0..16 rotors or none,
    truth present or not, tilts up to upside down, markers and resets): the same accumulator, bit for bit."""
    rng = np.random.default_rng(seed)
    fast, ref = S.WindowStats(), S.WindowStats()
    for k in range(ticks):
        errors = rng.normal(0.0, 10.0 ** rng.uniform(-4, 1), 6)
        if rng.random() < 0.1:
            errors[:] = errors[0]                      # ties of the max
        sat = bool(rng.random() < 0.2)
        rates = rng.normal(0.0, 1.0, n_rotors) if rng.random() < 0.8 else None
        truth = rng.random() < truth_share
        body_R = rot_from_rpy(*rng.uniform(-0.5, 0.5, 3))
        R_des = rot_from_rpy(*rng.uniform(-0.3, 0.3, 3))
        target = rng.normal(0.0, 2.0, 3)
        q = rng.normal(0.0, 1.0, 4) if rng.random() < 0.5 else np.array([1.0, *rng.normal(0.0, 0.05, 3)])
        gt = (q, target + rng.normal(0.0, 0.05, 3), rng.normal(0.0, 1.0, 3)) if truth else None
        _python_tick(ref, errors, sat, rates, gt, body_R, target, R_des)
        phi_dot, n_phi = (float(np.dot(rates, rates)), len(rates)) if rates is not None else (0.0, 0)
        if truth:
            R_true = truth_rotation_kernel(q) @ body_R.T
            window_tick(fast.acc, errors, sat, phi_dot, n_phi, True, R_true, target, R_des, gt[1], gt[2])
        else:
            window_tick(fast.acc, errors, sat, phi_dot, n_phi, False, np.eye(3), np.zeros(3), np.eye(3), np.zeros(3),
                        np.zeros(3))
        assert np.array_equal(fast.acc, ref.acc, equal_nan=True), k
        if k % 9 == 8:
            assert np.array_equal(fast.data, ref.data, equal_nan=True)
            fast.reset()
            ref.reset()


def test_window_tick_clips_the_tilt_like_python():
    """R_true[2, 2] a rounding beyond +-1 or NaN: the tilt is acos of the clipped value (0, pi; NaN -> 0)."""
    for c, tilt in ((1.0 + 1e-15, 0.0), (-1.0 - 1e-15, math.pi), (math.nan, 0.0)):
        w = S.WindowStats()
        R = np.eye(3)
        R[2, 2] = c
        window_tick(w.acc, np.zeros(6), False, 0.0, 0, True, R, np.zeros(3), np.eye(3), np.zeros(3),
                    np.zeros(3))
        ref = S.WindowStats()
        ref.add_truth(np.zeros(3), attitude_error(R, np.eye(3)), math.acos(max(-1.0, min(1.0, c))))
        assert w.acc[S.W_GT_TILT_MAX] == ref.acc[S.W_GT_TILT_MAX] == tilt
