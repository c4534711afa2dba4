"""The thrust-loss monitor's per-tick sample (failsafe.ThrustLossMonitor.sample) as one compiled call (issue 11
item 4): the finite-difference accelerations, the four first-order low-passes, the measured wrench of
control.degraded.measured_wrench, the baseline and the single-module fit of control.degraded._identify_kernel.

Same bits as the numpy form (tests/test_failsafe_kernels.py, the previous monitor as oracle): the same float
operations in numpy's element order, and the matrix products through numpy's own BLAS call (grasp.numpy_gemv).

State layout (one float64 array, `STATE_*` offsets; the modules' filtered thrust from LAM on): the last velocity and
rate, the filtered commanded and measured wrenches, the baseline, whether a previous sample exists, whether the
filters have started, the baseline's learning time."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from flightstack.control.degraded import _identify_kernel
from flightstack.grasp.numpy_gemv import matvec, matvec_t

V_PREV, W_PREV, W_CMD, W_MEAS, BASE, HAS_PREV, STARTED, LEARNT, LAM = 0, 3, 6, 12, 18, 24, 25, 26, 27


def state_size(n_modules: int) -> int:
    return LAM + int(n_modules)


@njit(cache=True)
def _low_pass(y, x, off, n, k, started):
    """LowPass.update on y[off:off + n]: the first sample sets it, then y += (x - y) k."""
    for i in range(n):
        y[off + i] = x[i] if not started else y[off + i] + (x[i] - y[off + i]) * k


@njit(cache=True)
def thrust_loss_sample(Q, lam_eff, R, v, w, inertia, M, st, dt, mass, gravity, tau_filter, tau_base, learn_s):
    """One ThrustLossMonitor.sample; returns (module, deficit, explained, expected thrust) or module -2 when the
    tick only stored the motion (no previous sample, or dt <= 0: the suspect is unchanged)."""
    if st[HAS_PREV] == 0.0 or dt <= 0.0:
        for i in range(3):
            st[V_PREV + i] = v[i]
            st[W_PREV + i] = w[i]
        st[HAS_PREV] = 1.0
        return -2, 0.0, 0.0, 0.0
    acc = np.empty(3)
    alpha = np.empty(3)
    for i in range(3):
        acc[i] = (v[i] - st[V_PREV + i]) / dt
        alpha[i] = (w[i] - st[W_PREV + i]) / dt
        st[V_PREV + i] = v[i]
        st[W_PREV + i] = w[i]
    started = st[STARTED] != 0.0
    n = lam_eff.shape[0]
    k_f = dt / (tau_filter + dt)
    _low_pass(st, lam_eff, LAM, n, k_f, started)
    wc = np.empty(6)
    matvec(Q, lam_eff, wc)
    _low_pass(st, wc, W_CMD, 6, k_f, started)
    # measured_wrench: f = m R^T (a + g e_z), tau = I alpha + omega x I omega
    a_g = np.empty(3)
    a_g[0] = acc[0] + 0.0
    a_g[1] = acc[1] + 0.0
    a_g[2] = acc[2] + gravity
    f = np.empty(3)
    matvec_t(R, a_g, f)
    I_alpha = np.empty(3)
    matvec(inertia, alpha, I_alpha)
    I_w = np.empty(3)
    matvec(inertia, w, I_w)
    wm = np.empty(6)
    for i in range(3):
        wm[i] = mass * f[i]
    wm[3] = I_alpha[0] + (w[1] * I_w[2] - w[2] * I_w[1])
    wm[4] = I_alpha[1] + (w[2] * I_w[0] - w[0] * I_w[2])
    wm[5] = I_alpha[2] + (w[0] * I_w[1] - w[1] * I_w[0])
    _low_pass(st, wm, W_MEAS, 6, k_f, started)
    unexplained = np.empty(6)
    dw = np.empty(6)
    for i in range(6):
        unexplained[i] = st[W_CMD + i] - st[W_MEAS + i]
        base = st[BASE + i] if started else unexplained[i]   # the baseline before this sample
        dw[i] = unexplained[i] - base
    _low_pass(st, unexplained, BASE, 6, dt / (tau_base + dt), started)
    st[STARTED] = 1.0
    st[LEARNT] = st[LEARNT] + dt
    if st[LEARNT] < learn_s:             # the baseline is still learning
        return -1, 0.0, 0.0, 0.0
    k, d, explained = _identify_kernel(Q, dw, M)
    if k < 0:
        return -1, 0.0, 0.0, 0.0
    return k, d, explained, st[LAM + k]


@njit(cache=True)
def moved_beyond(a, b, rtol):
    """True when some |a_ij - b_ij| exceeds rtol times the largest |b_ij| (two arrays of one shape): the inertia
    has moved enough for the thrust-loss fit's metric to be rebuilt (encoder jitter does not)."""
    x, y = a.ravel(), b.ravel()
    scale = 0.0
    for i in range(y.size):
        scale = max(scale, abs(y[i]))
    for i in range(x.size):
        if abs(x[i] - y[i]) > rtol * scale:
            return True
    return False


@njit(cache=True)
def largest_abs_difference(a, b):
    """(j, |a_j - b_j|) of the largest difference, the first of equal ones (Python's max(range(n), key=...) over
    the plain floats: a later value replaces only when greater, so a NaN never does); a and b of one length >= 1."""
    best, best_v = 0, abs(a[0] - b[0])
    for j in range(1, a.shape[0]):
        v = abs(a[j] - b[j])
        if v > best_v:
            best, best_v = j, v
    return best, best_v


@njit(cache=True)
def largest_still_gap(meas, cmd, rate, still):
    """(j, |meas_j - cmd_j|) of the largest gap between a servo's measured and commanded angle among the servos
    not moving (|rate_j| < still: a stuck one reads 0; a lagging one moves toward its command), the first of
    equal ones; (-1, 0.0) when none is still. All three of one length."""
    best, best_v = -1, 0.0
    for j in range(meas.shape[0]):
        if abs(rate[j]) < still:
            v = abs(meas[j] - cmd[j])
            if best < 0 or v > best_v:
                best, best_v = j, v
    return best, best_v


@njit(cache=True)
def largest_abs(x):
    """(j, |x_j|) of the largest magnitude, the first of equal ones (as largest_abs_difference)."""
    best, best_v = 0, abs(x[0])
    for j in range(1, x.shape[0]):
        v = abs(x[j])
        if v > best_v:
            best, best_v = j, v
    return best, best_v


@njit(cache=True)
def motion_figures(p, home, has_home, R, omega, velocity):
    """Failsafes._motion in one call: (height above home, tilt of {CoG}, |omega|, |v|) with the Python form's
    operations: the height a float64 difference (0 without a home), tilt = acos of R[2, 2] clamped by Python's
    min/max (a NaN gives min's first argument, 1.0: tilt 0), and each norm sqrt(x . x) with numpy's 3-element dot
    (OpenBLAS ddot: (x0 x0 + x1 x1) + x2 x2, no fused multiply-add; tests/test_failsafe_motion_kernel.py)."""
    height = p[2] - home[2] if has_home else 0.0
    c = R[2, 2]
    c = c if c < 1.0 else 1.0
    c = c if c > -1.0 else -1.0
    ww = (omega[0] * omega[0] + omega[1] * omega[1]) + omega[2] * omega[2]
    vv = (velocity[0] * velocity[0] + velocity[1] * velocity[1]) + velocity[2] * velocity[2]
    return height, math.acos(c), math.sqrt(ww), math.sqrt(vv)


__all__ = ["thrust_loss_sample", "state_size", "largest_abs_difference", "largest_abs", "motion_figures"]
