"""The controller's per-tick numeric chain in one numba call: torque observer update, pose control, allocation.

Controller.step decides in Python what happens this tick (the observer's mode, a rebase, the cog-offset tracker, a
degraded module's re-solve) and hands the common chain to `control_tick`: the observer's momentum update
(torque_observer.TorqueObserver.update, rotational part of the lab's external wrench observer), the splitted pose
control (pose_control.pose_control, eqs 40-44) and the allocation (two_stage.allocate, sec. 3.3), with no numpy
temporaries in between.

Bit for bit the numpy forms they replace: every product and sum is the one numpy computes, in its order. The one
place numpy does not compute left to right is `I @ omega` of a C-contiguous 3 x 3 float64 matrix, which numpy hands
to OpenBLAS's dgemv: on this machine's kernel (Haswell, the one every fixture was recorded on) row k is
0 + fma(I[k,2], w[2], fma(I[k,0], w[0], I[k,1] w[1])); `blas_mv3` makes exactly that with LLVM's correctly rounded fma
(tests/test_control_tick_kernel.py checks it against numpy on random matrices).
"""
from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core.extending import intrinsic

from . import pose_control as pc, two_stage as ts

OBS_NONE = 0      # the observer is not updated this tick (Python has held or reset it)
OBS_UPDATE = 1    # the observer's momentum update runs in the kernel


@intrinsic
def fma(typingctx, a, b, c):
    """a * b + c with one rounding (llvm.fma: the hardware instruction where there is one, exact otherwise)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)
    return sig, codegen


@njit(cache=True)
def blas_mv3(A, w, out):
    """out = A @ w as numpy computes it for a C-contiguous 3 x 3 float64 A (OpenBLAS dgemv, see the module doc)."""
    for k in range(3):
        # (dgemv adds the dot product to y = beta y = +0: a -0 product sum comes out +0)
        out[k] = 0.0 + fma(A[k, 2], w[2], fma(A[k, 0], w[0], A[k, 1] * w[1]))


@njit(cache=True)
def np_clip(x, lo, hi):
    """np.clip of one float64 (numpy's _NPY_MIN(_NPY_MAX(x, lo), hi): NaN propagates, ties keep the bound)."""
    if not math.isnan(x):
        x = x if x > lo else lo
    if not math.isnan(x):
        x = x if x < hi else hi
    return x


@njit(cache=True)
def observer_update(inertia, omega, tau_cmd, dt, gain, limit, h, use_h, anchored, tau_hat, p, l0):
    """TorqueObserver.update in place on its arrays (tau_hat, P, L_0): tau_hat = K (L - L_0 - P) clamped to
    +-limit, then P += (tau_cmd - omega x L + tau_hat) dt, L = I omega (+ h when use_h); L_0 = L when not
    `anchored` (the observer's first step)."""
    L = np.empty(3)
    blas_mv3(inertia, omega, L)
    if use_h:
        for k in range(3):
            L[k] = L[k] + h[k]
    if not anchored:
        for k in range(3):
            l0[k] = L[k]
    for k in range(3):
        tau_hat[k] = np_clip(gain * ((L[k] - l0[k]) - p[k]), -limit[k], limit[k])
    c0 = omega[1] * L[2] - omega[2] * L[1]
    c1 = omega[2] * L[0] - omega[0] * L[2]
    c2 = omega[0] * L[1] - omega[1] * L[0]
    p[0] = p[0] + ((tau_cmd[0] - c0) + tau_hat[0]) * dt
    p[1] = p[1] + ((tau_cmd[1] - c1) + tau_hat[1]) * dt
    p[2] = p[2] + ((tau_cmd[2] - c2) + tau_hat[2]) * dt


@njit(cache=True)
def observer_limit(gains, inertia, cog_torque, limit):
    """The observer's clamp (Controller.step): I_MAX_ATT times the inertia's diagonal, roll and pitch at least the
    torque of the largest CoG offset (Python's max(a, b): a unless b > a)."""
    for k in range(3):
        limit[k] = gains[pc.I_MAX_ATT] * inertia[k, k]
    for k in range(2):
        if cog_torque > limit[k]:
            limit[k] = cog_torque


@njit(cache=True)
def control_tick(obs_mode, k_obs, cog_torque, tau_cmd_prev, tau_ext, delta, h, use_h, anchored, tau_hat, obs_p,
                 obs_l0, gains, mass, inertia, gravity, r, v, R, omega, r_des, v_des, R_des_target, omega_des, f_ff,
                 tau_ff, int_pos, int_att, dt, integrate, w_des, w_tr, err, method, f_ex_cog, cog_root, link_R_root,
                 link_o_root, s_fixed, total_mass, gimbal, R_des, phi_guess, theta_guess, f_in, cfg, roll_lo, roll_hi,
                 pitch_lo, pitch_hi, sing_state, module_cap, lam, phi, theta, lam_tr, theta_tr, info, joint_rows,
                 tau_s2, use_tau_s2):
    """One tick of Controller.step's numeric chain; returns 1 when a module is degraded (module_cap below
    thrust_max: Python re-solves), 2 when a rotor was clipped at thrust_max (Python re-distributes), else 0.

    obs_mode OBS_UPDATE: the observer learns from the torque commanded on the previous tick less the modelled
    external torque plus the cog-offset change (tau_cmd_prev - tau_ext + delta), then its estimate is taken out of
    the feed-forward: tau_ff - tau_hat - delta. OBS_NONE: tau_ff as given. Then pose control (w_des, w_tr, err),
    the torque command into tau_cmd_prev, and the allocation (lam, phi, theta, lam_tr, theta_tr, info; joint_rows:
    stage 2's joint rows, joint_load.tick_joint_rows, empty when ALLOC_S2_JOINT is off).
    use_tau_s2: tau_s2, a part of tau_ff (the joint-reaction feed-forward, ATT_JOINT_FF_S2), is taken out of w_tr
    again, so that the proposed method's stage 2 realises it with the D terms (fast: pitch and thrust) and stage 1's
    rolls do not; w_des keeps it."""
    tau = np.empty(3)
    if obs_mode == OBS_UPDATE:
        limit = np.empty(3)
        observer_limit(gains, inertia, cog_torque, limit)
        tc = np.empty(3)
        for k in range(3):
            tc[k] = (tau_cmd_prev[k] - tau_ext[k]) + delta[k]
        observer_update(inertia, omega, tc, dt, k_obs, limit, h, use_h, anchored, tau_hat, obs_p, obs_l0)
        for k in range(3):
            tau[k] = (tau_ff[k] - tau_hat[k]) - delta[k]
    else:
        for k in range(3):
            tau[k] = tau_ff[k]
    pc.pose_control(gains, mass, inertia, gravity, r, v, R, omega, r_des, v_des, R_des_target, omega_des, f_ff, tau,
                    int_pos, int_att, dt, integrate, w_des, w_tr, err)
    if use_tau_s2:
        for k in range(3):
            w_tr[3 + k] = w_tr[3 + k] - tau_s2[k]
    for k in range(3):
        tau_cmd_prev[k] = w_des[3 + k]
    ts.allocate(method, w_des, w_tr, f_ex_cog, cog_root, link_R_root, link_o_root, s_fixed, total_mass, gimbal, R_des,
                phi_guess, theta_guess, f_in, cfg, roll_lo, roll_hi, pitch_lo, pitch_hi, sing_state, lam, phi, theta,
                lam_tr, theta_tr, info, joint_rows)
    cap = cfg[ts.CFG_THRUST_MAX]
    for i in range(module_cap.shape[0]):
        if module_cap[i] < cap:
            return 1
    if info[ts.INFO_SATURATED] > 0.5:
        # float(lam.max()) >= cap - 1e-9: np.max is NaN when any thrust is, and NaN >= x is false
        top = -math.inf
        for i in range(lam.shape[0]):
            if math.isnan(lam[i]):
                return 0
            top = max(top, lam[i])
        if top >= cap - 1e-9:
            return 2
    return 0


@njit(cache=True)
def joints_moved(q, q_ref, threshold):
    """Any |q - q_ref| not below threshold, NaN included (Controller._rescale_attitude_gains's test)."""
    for i in range(q.shape[0]):
        if not (abs(q[i] - q_ref[i]) < threshold):
            return True
    return False
