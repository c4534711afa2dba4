"""Control allocation: rough (eqs 45-61), refined with the rolls fixed (eqs 62-69), and the conventional full
allocation of Zhao et al. 2021 (eqs 31-32), as numba kernels over the model's link frames.

The iterations are Gauss-Newton steps on the wrench residual eps = w - Q(theta, phi) lambda with the minimum-norm
pseudo-inverse of the exact Jacobian d(Q lambda)/d(lambda, phi, theta) (eqs 56-59, CoG shift included), starting from
the closed-form vectored-force solution (eqs 50-53). (Eq. 60 writes the step as +J_w^# eps with J_w = d eps/dx = -that
Jacobian; the step that drives eps to zero is x <- x - J_w^# eps = x + (dQl/dx)^# eps, which is what is done here.)
"""
from __future__ import annotations

import numpy as np
from numba import njit

from flightstack.model import kinematics as kin

from .linalg import min_norm_solve


@njit(cache=True)
def model_at(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta, rotor_p, rotor_u, roll_c, pitch_c, Q):
    """Evaluate rotor points, CoG and Q (eq 4) for gimbal angles (phi, theta) at fixed joints; returns the CoG."""
    kin.gimbal_points(link_R, link_o, gimbal, phi, theta, rotor_p, rotor_u, roll_c, pitch_c)
    cog = kin.cog_root(s_fixed, total_mass, gimbal, roll_c, pitch_c)
    kin.wrench_matrix(R_des, rotor_p, rotor_u, cog, Q)
    return cog


@njit(cache=True)
def angles_from_vectored_force(f):
    """Eqs 51-53: thrust and gimbal angles that produce the link-frame force f = lambda R_x(phi) R_y(theta) e_z."""
    lam = np.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2)
    phi = np.arctan2(-f[1], f[2])
    theta = np.arctan2(f[0], -f[1] * np.sin(phi) + f[2] * np.cos(phi))
    return lam, phi, theta


@njit(cache=True)
def _residual(w, Q, lam, eps):
    nr = lam.shape[0]
    norm2 = 0.0
    for r in range(6):
        s = w[r]
        for i in range(nr):
            s -= Q[r, i] * lam[i]
        eps[r] = s
        norm2 += s * s
    return np.sqrt(norm2)


@njit(cache=True)
def rough_allocation(w, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi_guess, theta_guess, f_in, tol,
                     iter_max, lam, phi, theta):
    """Stage 1 (eqs 45-61, with the internal forces of eqs 73-74): min ||lambda||^2 s.t. w = Q(theta, phi) lambda.

    F = Q~^# w (eq 50) with Q~ evaluated at the guess angles, per rotor f' = f + f_in (link frame), angles from eqs
    51-53, then Gauss-Newton on (lambda, phi, theta) until ||eps|| <= tol or iter_max steps. Writes lam, phi, theta;
    returns (steps taken, final ||eps||)."""
    n = link_R.shape[0]
    rotor_p = np.zeros((n, 3))
    rotor_u = np.zeros((n, 3))
    roll_c = np.zeros((n, 3))
    pitch_c = np.zeros((n, 3))
    Q = np.zeros((6, n))
    Qt = np.zeros((6, 3 * n))
    cog = model_at(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi_guess, theta_guess, rotor_p, rotor_u,
                   roll_c, pitch_c, Q)
    kin.vectored_force_matrix(R_des, link_R, rotor_p, cog, Qt)
    F = min_norm_solve(Qt, w)
    for i in range(n):
        lam[i], phi[i], theta[i] = angles_from_vectored_force(F[3 * i:3 * i + 3] + f_in[i])
    return gauss_newton(w, link_R, link_o, s_fixed, total_mass, gimbal, R_des, lam, phi, theta, True, tol, iter_max)


@njit(cache=True)
def gauss_newton(w, link_R, link_o, s_fixed, total_mass, gimbal, R_des, lam, phi, theta, free_roll, tol, iter_max):
    """Iterate x <- x + J^# eps on x = (lambda, phi, theta) (free_roll) or (lambda, theta) (rolls fixed, eqs 62-64).
    Updates lam, phi, theta in place; returns (steps, final ||eps||)."""
    n = link_R.shape[0]
    rotor_p = np.zeros((n, 3))
    rotor_u = np.zeros((n, 3))
    roll_c = np.zeros((n, 3))
    pitch_c = np.zeros((n, 3))
    Q = np.zeros((6, n))
    dW_dphi = np.zeros((6, n))
    dW_dtheta = np.zeros((6, n))
    eps = np.zeros(6)
    nb = 3 if free_roll else 2
    J = np.zeros((6, nb * n))
    cog = model_at(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta, rotor_p, rotor_u, roll_c,
                   pitch_c, Q)
    err = _residual(w, Q, lam, eps)
    steps = 0
    while err > tol and steps < iter_max:
        kin.wrench_gimbal_derivatives(R_des, link_R, gimbal, phi, theta, lam, rotor_p, rotor_u, cog, total_mass,
                                      dW_dphi, dW_dtheta)
        for r in range(6):
            for i in range(n):
                J[r, i] = Q[r, i]
                if free_roll:
                    J[r, n + i] = dW_dphi[r, i]
                    J[r, 2 * n + i] = dW_dtheta[r, i]
                else:
                    J[r, n + i] = dW_dtheta[r, i]
        dx = min_norm_solve(J, eps)
        for i in range(n):
            lam[i] += dx[i]
            if free_roll:
                phi[i] += dx[n + i]
                theta[i] += dx[2 * n + i]
            else:
                theta[i] += dx[n + i]
        steps += 1
        cog = model_at(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta, rotor_p, rotor_u, roll_c,
                       pitch_c, Q)
        err = _residual(w, Q, lam, eps)
    return steps, err


@njit(cache=True)
def refined_initial_guess(w, w_tr, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, lam_tr, theta_tr, lam,
                          theta):
    """Initial (lambda_0, theta_0) of stage 2, eqs 65-67, written in the increment form of eq 75 (with eps_sr = 0):
    F~ = F~_tr + Q~'^# (w_des - w_tr), where F~_tr holds the stage-1 forces in the rolled frames {G_i} (2D: x, z)
    and Q~' is eq 69 at the fixed rolls. Since the stage-1 forces already satisfy w_tr (internal forces of eq 74
    included), this equals eq 65's solution up to the null space, and it returns the stage-1 command unchanged when
    w_des = w_tr (the ideal hover of sec. 3.2), keeping the command continuous. lambda_0 = ||f~_i||,
    theta_0 = atan2(f~_x, f~_z)."""
    n = link_R.shape[0]
    rotor_p = np.zeros((n, 3))
    rotor_u = np.zeros((n, 3))
    roll_c = np.zeros((n, 3))
    pitch_c = np.zeros((n, 3))
    Q = np.zeros((6, n))
    Qt2 = np.zeros((6, 2 * n))
    cog = model_at(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta_tr, rotor_p, rotor_u, roll_c,
                   pitch_c, Q)
    kin.roll_fixed_force_matrix(R_des, link_R, rotor_p, cog, phi, Qt2)
    dF = min_norm_solve(Qt2, w - w_tr)
    for i in range(n):
        fx = lam_tr[i] * np.sin(theta_tr[i]) + dF[2 * i]
        fz = lam_tr[i] * np.cos(theta_tr[i]) + dF[2 * i + 1]
        lam[i] = np.sqrt(fx * fx + fz * fz)
        theta[i] = np.arctan2(fx, fz)


@njit(cache=True)
def refined_allocation(w, w_tr, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, lam_tr, theta_tr, tol,
                       iter_max, lam, theta):
    """Stage 2 (eqs 62-69): lambda and theta for the full w_des with the rolls fixed at phi (= phi_tr)."""
    refined_initial_guess(w, w_tr, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, lam_tr, theta_tr, lam,
                          theta)
    return gauss_newton(w, link_R, link_o, s_fixed, total_mass, gimbal, R_des, lam, phi, theta, False, tol, iter_max)


@njit(cache=True)
def wrench_residual(w, link_R, link_o, s_fixed, total_mass, gimbal, R_des, lam, phi, theta):
    """||w - Q(theta, phi) lambda|| for a command."""
    n = link_R.shape[0]
    Q = np.zeros((6, n))
    model_at(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta, np.zeros((n, 3)), np.zeros((n, 3)),
             np.zeros((n, 3)), np.zeros((n, 3)), Q)
    return _residual(w, Q, lam, np.zeros(6))


@njit(cache=True)
def wrap_angle(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True)
def apply_limits(lam, phi, theta, thrust_min, thrust_max, roll_lo, roll_hi, pitch_lo, pitch_hi):
    """Clip a command into the actuator ranges (angles wrapped first); returns True when anything was clipped.
    The caller reports the flag and the residual of the clipped command: nothing is clipped silently."""
    clipped = False
    for i in range(lam.shape[0]):
        phi[i] = wrap_angle(phi[i])
        theta[i] = wrap_angle(theta[i])
        if lam[i] < thrust_min:
            lam[i] = thrust_min
            clipped = True
        elif lam[i] > thrust_max:
            lam[i] = thrust_max
            clipped = True
        if phi[i] < roll_lo[i] or phi[i] > roll_hi[i]:
            phi[i] = min(max(phi[i], roll_lo[i]), roll_hi[i])
            clipped = True
        if theta[i] < pitch_lo[i] or theta[i] > pitch_hi[i]:
            theta[i] = min(max(theta[i], pitch_lo[i]), pitch_hi[i])
            clipped = True
    return clipped
