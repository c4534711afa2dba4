"""Full pose control on SO(3): the conventional PID (eqs 23-29) and the paper's splitted form (eqs 40-44).

Both produce the full desired wrench w_des (eq 30) and the truncated wrench w_tr (eq 44: no D terms, and no
omega x I omega, which eq 42 adds only to the full torque); for the conventional method only w_des is used.
Gravity and the external wrenches enter as feed-forward (eqs 25, 29), so the integrators only carry model error.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from flightstack.model.kinematics import cross3, mm, mtv, mv, vec3

# layout of the gains vector (built from the parameter registry by controller.pose_gains)
KP_POS, KI_POS, KD_POS = 0, 3, 6
KP_ATT, KI_ATT, KD_ATT = 9, 12, 15
I_MAX_POS = 18       # [xy, z] per-component clamp of the position integral contribution, m/s^2
ACC_MAX_POS = 20     # [xy, z] clamp of the commanded acceleration, m/s^2
ERR_MAX_POS = 22     # clamp of |e_r|, m
I_MAX_ATT = 23       # clamp of the attitude integral contribution, rad/s^2
ACC_MAX_ATT = 24     # clamp of the commanded angular acceleration, rad/s^2
ERR_MAX_ATT = 25     # clamp of |e_R| components
N_GAINS = 26


@njit(cache=True)
def vee(S):
    """Inverse of the skew map: [a x]^vee = a."""
    return vec3(S[2, 1], S[0, 2], S[1, 0])


@njit(cache=True)
def attitude_error(R, R_des):
    """e_R = 1/2 [R^T R_des - R_des^T R]^vee (eq 27): the rotation from R towards R_des, body frame."""
    return 0.5 * vee(mm(R.T.copy(), R_des) - mm(R_des.T.copy(), R))


@njit(cache=True)
def rate_error(R, R_des, omega, omega_des):
    """e_omega = R^T R_des omega_des - omega (eq 28), body frame."""
    return mtv(R, mv(R_des, omega_des)) - omega


@njit(cache=True)
def _clamp3(v, lim_x, lim_y, lim_z):
    """Per-component clamp (the registry's limits are per component, like the lab's PID limits)."""
    return vec3(min(max(v[0], -lim_x), lim_x), min(max(v[1], -lim_y), lim_y), min(max(v[2], -lim_z), lim_z))


@njit(cache=True)
def pose_control(gains, mass, inertia, gravity, r, v, R, omega, r_des, v_des, R_des, omega_des, f_ex_world,
                 tau_ff, int_pos, int_att, dt, integrate, w_des, w_tr, e_out):
    """One step of the splitted full pose control (eqs 40-44), which also yields eq 23/26's w_des.

    r, v: CoG position/velocity (world); R: R_{W,CoG}; omega: CoG-frame rate; *_des: targets. f_ex_world: sum of the
    modelled external forces (world) and tau_ff the external-torque feed-forward of eq 29 (CoG frame; see
    flightstack.control.external). int_pos/int_att hold the integrals (world / CoG frame) and are updated in place
    when `integrate` (on the ground or while the allocation saturates, the commander passes False: anti-windup).
    Writes w_des, w_tr (CoG frame, [f; tau]) and e_out = [e_r (world), e_R (body)]."""
    em = gains[ERR_MAX_POS]
    e_r = _clamp3(r_des - r, em, em, em)
    de_r = v_des - v
    e_R = attitude_error(R, R_des)
    for k in range(3):
        e_R[k] = min(max(e_R[k], -gains[ERR_MAX_ATT]), gains[ERR_MAX_ATT])
    e_w = rate_error(R, R_des, omega, omega_des)
    if integrate:
        for k in range(3):
            int_pos[k] += e_r[k] * dt
            int_att[k] += e_R[k] * dt
    # integral contributions clamped (anti-windup by clamping the stored integral too)
    ip = np.zeros(3)
    ia = np.zeros(3)
    for k in range(3):
        ki = gains[KI_POS + k]
        lim = gains[I_MAX_POS + (1 if k == 2 else 0)]
        if ki > 0.0:
            int_pos[k] = min(max(int_pos[k], -lim / ki), lim / ki)
        ip[k] = ki * int_pos[k]
        ka = gains[KI_ATT + k]
        la = gains[I_MAX_ATT]
        if ka > 0.0:
            int_att[k] = min(max(int_att[k], -la / ka), la / ka)
        ia[k] = ka * int_att[k]
    acc_pi = np.zeros(3)
    acc_d = np.zeros(3)
    alpha_pi = np.zeros(3)
    alpha_d = np.zeros(3)
    for k in range(3):
        acc_pi[k] = gains[KP_POS + k] * e_r[k] + ip[k]
        acc_d[k] = gains[KD_POS + k] * de_r[k]
        alpha_pi[k] = gains[KP_ATT + k] * e_R[k] + ia[k]
        alpha_d[k] = gains[KD_ATT + k] * e_w[k]
    # output limits on the total commanded accelerations; the truncated part is limited the same way
    axy, az, aa = gains[ACC_MAX_POS], gains[ACC_MAX_POS + 1], gains[ACC_MAX_ATT]
    acc_full = _clamp3(acc_pi + acc_d, axy, axy, az)
    acc_tr = _clamp3(acc_pi, axy, axy, az)
    alpha_full = _clamp3(alpha_pi + alpha_d, aa, aa, aa)
    alpha_tr = _clamp3(alpha_pi, aa, aa, aa)
    f_ff = vec3(0.0, 0.0, mass * gravity) - f_ex_world          # eq 25, world frame
    f_tr = mtv(R, mass * acc_tr + f_ff)                                # eq 41
    f_full = mtv(R, mass * acc_full + f_ff)                            # eqs 23 / 40
    tau_tr = mv(inertia, alpha_tr) + tau_ff                               # eq 43
    tau_full = mv(inertia, alpha_full) + cross3(omega, mv(inertia, omega)) + tau_ff   # eqs 26 / 42
    for k in range(3):
        w_tr[k] = f_tr[k]
        w_tr[3 + k] = tau_tr[k]
        w_des[k] = f_full[k]
        w_des[3 + k] = tau_full[k]
        e_out[k] = e_r[k]
        e_out[3 + k] = e_R[k]
