"""Compiled per-tick forms of the wrench observer's chain (issue 11 item 4): the ESC model's produced thrust
(esc_model.produced_module_thrust), the rotors' lag and the velocity low-pass (runtime/grasp_sequence.py observe),
the update of eq 104 (observer.WrenchObserver.update).

Each kernel does the plain form's float operations in the plain form's order, so it gives the same bits (tests:
tests/test_grasp_kernels.py, the plain forms as oracles): Python's min/max are written out with their own
comparisons (max(a, b) is b only when b > a, min(a, b) b only when b < a: the same result for NaN), Python's sum()
starts at 0.0, and no kernel calls a transcendental function or a matrix product. Those stay with numpy in the
caller (np.exp of the low-pass coefficient, the voltage laws' ** 1.5); the matrix products (R f, I omega, Q lambda),
which numpy's BLAS sums in its own order with fused multiply-adds (a loop does not reproduce them), are numpy's own
cblas_dgemv called from the kernel (grasp.numpy_gemv), or numpy's `@` in the caller, the result passed in.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from flightstack.grasp.numpy_gemv import matvec


@njit(cache=True)
def _py_max(a, b):
    return b if b > a else a


@njit(cache=True)
def _py_min(a, b):
    return b if b < a else a


@njit(cache=True)
def _poly(c, n, x):
    """esc_model._poly over the first n coefficients of c: Horner from the leading one, starting at 0.0."""
    acc = 0.0
    for i in range(n - 1, -1, -1):
        acc = acc * x + c[i]
    return acc


@njit(cache=True)
def _dpoly(c, n, x):
    """esc_model._dpoly: the derivative by Horner, j c_j from the leading one."""
    acc = 0.0
    for j in range(n - 1, 0, -1):
        acc = acc * x + j * c[j]
    return acc


@njit(cache=True)
def table_fan_thrust(c, n, max_thrust, duty, x0):
    """esc_model.table_fan_thrust for the table of coefficients c[:n] and max thrust, Newton from x0 (N per fan)."""
    x_max = 0.1 * max_thrust
    target = 100.0 * duty
    if target <= _poly(c, n, 0.0):
        return 0.0
    if target >= _poly(c, n, x_max):
        return max_thrust
    x = _py_min(_py_max(x0, 0.0), x_max)
    for _ in range(30):
        step = (_poly(c, n, x) - target) / _dpoly(c, n, x)
        x = _py_min(_py_max(x - step, 0.0), x_max)
        if abs(step) < 1e-12:
            break
    return 10.0 * x


@njit(cache=True)
def produced_thrust(thrust, fans, polys, n_coef, max_thrust, near, vf, far, vf_far, w_far, pair_ref, pair_w, n_pairs,
                    duty_min, duty_max, out):
    """esc_model.produced_module_thrust for a known voltage, into out: per module the driver's clipped F_e and duty
    from the nearest table `near` (scaled by vf = (V_near / V)^1.5), blended by w_far with table `far`'s (scaled by
    vf_far; hal.esc.blend_references), then the thrust of the n_pairs tables pair_ref weighted by pair_w at that
    duty (linear in voltage; one table scaled beyond the end ones)."""
    for m in range(thrust.shape[0]):
        f_e = _py_min(_py_max(thrust[m] * vf / fans, 0.0), max_thrust[near])
        raw = 0.01 * _poly(polys[near], n_coef[near], 0.1 * f_e)
        if w_far != 0.0:
            f_far = _py_min(_py_max(thrust[m] * vf_far / fans, 0.0), max_thrust[far])
            raw = raw + w_far * (0.01 * _poly(polys[far], n_coef[far], 0.1 * f_far) - raw)
        duty = _py_min(_py_max(raw, duty_min), duty_max)
        total = 0.0
        for p in range(n_pairs):
            r = pair_ref[p]
            if r == near and duty == raw and w_far == 0.0:
                fan = f_e
            else:
                fan = table_fan_thrust(polys[r], n_coef[r], max_thrust[r], duty, 0.1 * f_e)
            total += pair_w[p] * fan
        out[m] = fans * total


@njit(cache=True)
def lag_and_filter(produced, lam, lag, lam_first, v_in, v_obs, om_in, om_obs, a_lp, lp_pass):
    """The observer's inputs of one tick, in place: the rotors' first-order lag lam += (produced - lam) lag (lam
    takes `produced` on the first tick) and the low-pass y = y + a (x - y) of the CoG velocity and rate
    (observer.low_pass_step; lp_pass: the filter's first sample or no filter, y = x)."""
    for i in range(lam.shape[0]):
        lam[i] = produced[i] if lam_first else lam[i] + (produced[i] - lam[i]) * lag
    for i in range(3):
        if lp_pass:
            v_obs[i] = v_in[i]
            om_obs[i] = om_in[i]
        else:
            v_obs[i] = v_obs[i] + a_lp * (v_in[i] - v_obs[i])
            om_obs[i] = om_obs[i] + a_lp * (om_in[i] - om_obs[i])


@njit(cache=True)
def observer_step(first, dt, mass, I_om, v, om, Rf_last, Rf_new, wrench_new, weight, K, P0, integral, w_hat, drive,
                  wrench):
    """WrenchObserver.update's arithmetic (eqs 103-104) in place, the BLAS products given: I_om = I omega,
    Rf_last = R f of the wrench commanded last tick (at this tick's attitude), Rf_new = R f of this tick's.
    P = [m v; I omega], N's gyroscopic part omega x I omega (linalg.cross3's order); on the first update P0 = P,
    after it integral += (mean of the two drives + w^) dt, w^ = K (P - P0 - integral); then the new wrench and its
    drive are kept for the next update."""
    g0 = om[1] * I_om[2] - om[2] * I_om[1]
    g1 = om[2] * I_om[0] - om[0] * I_om[2]
    g2 = om[0] * I_om[1] - om[1] * I_om[0]
    if first:
        for i in range(3):
            P0[i] = mass * v[i]
            P0[3 + i] = I_om[i]
    else:
        for i in range(6):
            if i < 3:
                P = mass * v[i]
                end = Rf_last[i] - weight if i == 2 else Rf_last[i]
            else:
                P = I_om[i - 3]
                end = wrench[i] - (g0 if i == 3 else g1 if i == 4 else g2)
            mean = 0.5 * (drive[i] + end)
            integral[i] = integral[i] + (mean + w_hat[i]) * dt
            w_hat[i] = K[i] * (P - P0[i] - integral[i])
    for i in range(6):
        wrench[i] = wrench_new[i]
    for i in range(3):
        drive[i] = Rf_new[i] - weight if i == 2 else Rf_new[i]
    drive[3] = wrench_new[3] - g0
    drive[4] = wrench_new[4] - g1
    drive[5] = wrench_new[5] - g2


@njit(cache=True)
def observer_inputs(thrust, use_esc, fans, polys, n_coef, max_thrust, near, vf, far, vf_far, w_far, pair_ref, pair_w,
                    n_pairs, duty_min, duty_max, produced, lam, lag, lam_first, v_in, v_obs, om_in, om_obs, a_lp, lp_pass, Q, wrench):
    """One tick of the observer's inputs in one call: produced_thrust (use_esc; else the command itself), then
    lag_and_filter, then wrench = Q lambda (model.wrench: numpy's product, Q C-contiguous)."""
    if use_esc:
        produced_thrust(thrust, fans, polys, n_coef, max_thrust, near, vf, far, vf_far, w_far, pair_ref, pair_w,
                        n_pairs, duty_min, duty_max, produced)
    else:
        for i in range(thrust.shape[0]):
            produced[i] = thrust[i]
    lag_and_filter(produced, lam, lag, lam_first, v_in, v_obs, om_in, om_obs, a_lp, lp_pass)
    matvec(Q, lam, wrench)


@njit(cache=True)
def observer_update(first, dt, mass, inertia, R, v, om, wrench_new, weight, K, P0, integral, w_hat, drive, wrench,
                    last_inertia, last_v, last_om):
    """WrenchObserver.step in one call: the products I omega, R f (this tick's wrench and, before it is replaced,
    the last one) as numpy's (inertia and R C-contiguous), then observer_step, then the update's mass-independent
    inputs kept for model_changed."""
    I_om = np.empty(3)
    matvec(inertia, om, I_om)
    Rf_new = np.empty(3)
    matvec(R, wrench_new[:3], Rf_new)
    Rf_last = np.empty(3)
    if first:
        Rf_last[:] = Rf_new
    else:
        matvec(R, wrench[:3], Rf_last)
    observer_step(first, dt, mass, I_om, v, om, Rf_last, Rf_new, wrench_new, weight, K, P0, integral, w_hat, drive,
                  wrench)
    last_inertia[:, :] = inertia
    last_v[:] = v
    last_om[:] = om


__all__ = ["table_fan_thrust", "produced_thrust", "lag_and_filter", "observer_step", "observer_inputs",
           "observer_update"]
