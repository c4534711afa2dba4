"""Control allocation kernels: rough (eqs 45-61, internal forces eqs 73-74), rough with one roll fixed (eqs 86-89),
refined with the rolls fixed (eqs 62-69), the iterative SR-inverse of Alg. 1 (eqs 75-76), as numba kernels over the
model's link frames.

The iterations are Gauss-Newton steps on the wrench residual eps = w(x) - Q(theta, phi) lambda with the minimum-norm
pseudo-inverse of the exact Jacobian (eqs 56-59: CoG shift included, and d w / d(phi, theta) of the external-force
torque of eq 29, sec. 3.5.1), starting from the closed-form vectored-force solution (eqs 50-53). (Eq. 60 writes the
step as +J_w^# eps with J_w = d eps/dx; the step that drives eps to zero is x <- x - J_w^# eps, done here.)

External forces: w was computed by pose control with the CoG at `cog_ref` (root coordinates, the model snapshot);
when the gimbals move the CoG to c, the feed-forward torque of eq 29 becomes tau_ff + (c - c_ref) x F_ex, F_ex the sum
of the external forces in {CoG} (p_ex = point - c). The kernels evaluate w at the iterate accordingly.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from flightstack.model import controllability as ctl, kinematics as kin

from .linalg import damped_min_norm_solve, floored_whitened_solve, inverse_sqrt_psd, min_norm_solve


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
def wrench_at(w, f_ex_cog, R_des, cog, cog_ref):
    """w(x): the desired wrench with the external-force torque re-evaluated at the CoG c of the iterate."""
    out = w.copy()
    t = kin.cross3(kin.mv(R_des, cog - cog_ref), f_ex_cog)
    for r in range(3):
        out[3 + r] += t[r]
    return out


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
def gauss_newton(w, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des, lam, phi, theta,
                 roll_free, tol, iter_max):
    """x <- x + J^# eps on x = (lambda, the free phi (mask roll_free), theta) until ||eps|| <= tol or iter_max steps.
    All rolls free: eqs 60-61; none free: eqs 62-64; one fixed: the re-solve of eqs 87-89.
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
    n_free = 0
    for i in range(n):
        if roll_free[i]:
            n_free += 1
    J = np.zeros((6, 2 * n + n_free))
    cog = model_at(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta, rotor_p, rotor_u, roll_c,
                   pitch_c, Q)
    err = _residual(wrench_at(w, f_ex_cog, R_des, cog, cog_ref), Q, lam, eps)
    steps = 0
    while err > tol and steps < iter_max:
        dc_p, dc_t = kin.wrench_gimbal_derivatives(R_des, link_R, gimbal, phi, theta, lam, rotor_p, rotor_u, cog,
                                                   total_mass, dW_dphi, dW_dtheta)
        for i in range(n):
            # d w / d(phi, theta) of the external torque (eq 58-59's dw/dx): d/dx[(c - c_ref) x F] = dc/dx x F
            tp = kin.cross3(kin.col(dc_p, i), f_ex_cog)
            tt = kin.cross3(kin.col(dc_t, i), f_ex_cog)
            for r in range(3):
                dW_dphi[3 + r, i] -= tp[r]
                dW_dtheta[3 + r, i] -= tt[r]
        for r in range(6):
            k = n
            for i in range(n):
                J[r, i] = Q[r, i]
                if roll_free[i]:
                    J[r, k] = dW_dphi[r, i]
                    k += 1
            for i in range(n):
                J[r, n + n_free + i] = dW_dtheta[r, i]
        dx = min_norm_solve(J, eps)
        k = n
        for i in range(n):
            lam[i] += dx[i]
            if roll_free[i]:
                phi[i] += dx[k]
                k += 1
            theta[i] += dx[n + n_free + i]
        steps += 1
        cog = model_at(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta, rotor_p, rotor_u, roll_c,
                       pitch_c, Q)
        err = _residual(wrench_at(w, f_ex_cog, R_des, cog, cog_ref), Q, lam, eps)
    return steps, err


@njit(cache=True)
def rough_allocation(w, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi_guess,
                     theta_guess, f_in, fixed_idx, fixed_phi, tol, iter_max, lam, phi, theta):
    """Stage 1 (eqs 45-61, internal forces of eqs 73-74): min ||lambda||^2 s.t. w = Q(theta, phi) lambda.

    With fixed_idx >= 0 that rotor's roll is held at fixed_phi (eqs 87-89); see rough_allocation_fixed.
    Writes lam, phi, theta; returns (steps, final ||eps||)."""
    n = link_R.shape[0]
    roll_fixed = np.zeros(n, dtype=np.bool_)
    phi_fixed = np.zeros(n)
    if fixed_idx >= 0:
        roll_fixed[fixed_idx] = True
        phi_fixed[fixed_idx] = fixed_phi
    return rough_allocation_fixed(w, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des,
                                  phi_guess, theta_guess, f_in, roll_fixed, phi_fixed, tol, iter_max, lam, phi, theta)


@njit(cache=True)
def rough_allocation_fixed(w, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi_guess,
                           theta_guess, f_in, roll_fixed, phi_fixed, tol, iter_max, lam, phi, theta):
    """Stage 1 with the rolls of the rotors in the mask roll_fixed held at phi_fixed.

    F = Q~''^# w (eqs 50, 87): a free rotor contributes the 3 columns of Q~ (eq 49), a fixed one the 2 columns of
    Q~' (eq 69, its roll given); per rotor f' = f + f_in (link frame) and eqs 51-53 (fixed: lambda, theta from the
    rolled-frame x, z); then Gauss-Newton on (lambda, the free phi, theta). One fixed rotor is the singularity
    avoidance of eqs 86-89; the gimbal-locked rotors (eq 52 undefined) are fixed too, as the lab's stack does
    (reference/jsk_dragon.md sec. 1.3 step 1). Writes lam, phi, theta; returns (steps, final ||eps||)."""
    n = link_R.shape[0]
    rotor_p = np.zeros((n, 3))
    rotor_u = np.zeros((n, 3))
    roll_c = np.zeros((n, 3))
    pitch_c = np.zeros((n, 3))
    Q = np.zeros((6, n))
    pg = phi_guess.copy()
    n_fixed = 0
    for i in range(n):
        if roll_fixed[i]:
            pg[i] = phi_fixed[i]
            n_fixed += 1
    cog = model_at(link_R, link_o, s_fixed, total_mass, gimbal, R_des, pg, theta_guess, rotor_p, rotor_u,
                   roll_c, pitch_c, Q)
    wg = wrench_at(w, f_ex_cog, R_des, cog, cog_ref)
    Qt = np.zeros((6, 3 * n))
    kin.vectored_force_matrix(R_des, link_R, rotor_p, cog, Qt)
    roll_free = np.ones(n, dtype=np.bool_)
    if n_fixed == 0:
        F = min_norm_solve(Qt, wg)
        for i in range(n):
            lam[i], phi[i], theta[i] = angles_from_vectored_force(F[3 * i:3 * i + 3] + f_in[i])
    else:
        Qt2 = np.zeros((6, 2 * n))
        kin.roll_fixed_force_matrix(R_des, link_R, rotor_p, cog, pg, Qt2)
        Qm = np.zeros((6, 3 * n - n_fixed))   # Q~'' of eq 88: a fixed rotor contributes 2 columns
        k = 0
        for i in range(n):
            if roll_fixed[i]:
                roll_free[i] = False
                Qm[:, k] = Qt2[:, 2 * i]
                Qm[:, k + 1] = Qt2[:, 2 * i + 1]
                k += 2
            else:
                Qm[:, k:k + 3] = Qt[:, 3 * i:3 * i + 3]
                k += 3
        F = min_norm_solve(Qm, wg)
        k = 0
        for i in range(n):
            if roll_fixed[i]:
                fin = kin.mtv(kin.rot_x(phi_fixed[i]), f_in[i])
                fx, fz = F[k] + fin[0], F[k + 1] + fin[2]
                lam[i] = np.sqrt(fx * fx + fz * fz)
                phi[i] = phi_fixed[i]
                theta[i] = np.arctan2(fx, fz)
                k += 2
            else:
                lam[i], phi[i], theta[i] = angles_from_vectored_force(F[k:k + 3] + f_in[i])
                k += 3
    return gauss_newton(w, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des, lam, phi, theta,
                        roll_free, tol, iter_max)


@njit(cache=True)
def rotor_points_and_cog(link_R, link_o, s_fixed, total_mass, gimbal, phi, theta):
    """Rotor positions (root coordinates) and the CoG for gimbal angles (phi, theta)."""
    n = link_R.shape[0]
    rotor_p = np.zeros((n, 3))
    roll_c = np.zeros((n, 3))
    pitch_c = np.zeros((n, 3))
    kin.gimbal_points(link_R, link_o, gimbal, phi, theta, rotor_p, np.zeros((n, 3)), roll_c, pitch_c)
    return rotor_p, kin.cog_root(s_fixed, total_mass, gimbal, roll_c, pitch_c)


@njit(cache=True)
def roll_fixed_map(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta):
    """Q~' of eq 69 at the stage-1 geometry (rolls phi, pitches theta)."""
    n = link_R.shape[0]
    rotor_p, cog = rotor_points_and_cog(link_R, link_o, s_fixed, total_mass, gimbal, phi, theta)
    Qt2 = np.zeros((6, 2 * n))
    kin.roll_fixed_force_matrix(R_des, link_R, rotor_p, cog, phi, Qt2)
    return Qt2


@njit(cache=True)
def roll_fixed_map_and_points(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta):
    """(Q~' of eq 69, rotor positions in root coordinates) at the geometry (phi, theta)."""
    n = link_R.shape[0]
    rotor_p, cog = rotor_points_and_cog(link_R, link_o, s_fixed, total_mass, gimbal, phi, theta)
    Qt2 = np.zeros((6, 2 * n))
    kin.roll_fixed_force_matrix(R_des, link_R, rotor_p, cog, phi, Qt2)
    return Qt2, rotor_p


@njit(cache=True)
def free_map_at(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta):
    """Q~ of eq 49 at the geometry (phi, theta)."""
    n = link_R.shape[0]
    rotor_p, cog = rotor_points_and_cog(link_R, link_o, s_fixed, total_mass, gimbal, phi, theta)
    Qt = np.zeros((6, 3 * n))
    kin.vectored_force_matrix(R_des, link_R, rotor_p, cog, Qt)
    return Qt


@njit(cache=True)
def forces_from_increment(dF, lam_tr, theta_tr, lam, theta):
    """F~ = F~_tr + dF in the rolled frames (2D x, z per rotor) -> lambda (eq 66) and theta (eq 67)."""
    for i in range(lam_tr.shape[0]):
        fx = lam_tr[i] * np.sin(theta_tr[i]) + dF[2 * i]
        fz = lam_tr[i] * np.cos(theta_tr[i]) + dF[2 * i + 1]
        lam[i] = np.sqrt(fx * fx + fz * fz)
        theta[i] = np.arctan2(fx, fz)


@njit(cache=True)
def refined_allocation(w, w_tr, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, lam_tr,
                       theta_tr, tol, iter_max, lam, theta):
    """Stage 2 (eqs 62-69): lambda and theta for the full w_des with the rolls fixed at phi (= phi_tr).

    Initial guess (eqs 65-67) in the increment form of eq 75 with eps_sr = 0: F~ = F~_tr + Q~'^# (w_des - w_tr),
    F~_tr the stage-1 forces in the rolled frames. The stage-1 forces already satisfy w_tr (internal forces of eq 74
    included), so this is eq 65's solution up to the null space, and it returns the stage-1 command unchanged when
    w_des = w_tr (the ideal hover of sec. 3.2): the command stays continuous."""
    Qt2 = roll_fixed_map(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta_tr)
    forces_from_increment(min_norm_solve(Qt2, w - w_tr), lam_tr, theta_tr, lam, theta)
    roll_free = np.zeros(link_R.shape[0], dtype=np.bool_)
    return gauss_newton(w, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des, lam, phi, theta,
                        roll_free, tol, iter_max)


@njit(cache=True)
def refine_from_increment(w, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, lam_tr,
                          theta_tr, dF, tol, iter_max, lam, theta):
    """Stage 2 (eqs 62-69) from a given initial increment dF of the rolled-frame forces (refined_allocation with
    another solution of Q~' dF = w - w_tr than eq 65's minimum norm: joint_load.joint_aware_increment), then the
    same Gauss-Newton steps on (lambda, theta), rolls fixed. Writes lam, theta; returns (steps, final ||eps||)."""
    forces_from_increment(dF, lam_tr, theta_tr, lam, theta)
    roll_free = np.zeros(link_R.shape[0], dtype=np.bool_)
    return gauss_newton(w, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des, lam, phi, theta,
                        roll_free, tol, iter_max)


@njit(cache=True)
def conditioned_increment(Qt, Qt2, dw, gain_max):
    """Beyond the paper (issue 12, docs/gyro_bands.md sec. 6): the stage-2 force increment dF (rolled-frame x/z
    forces) for the wrench increment dw = w_des - w_tr, never more than gain_max times the force change the free
    map Q~ (eq 49, every gimbal angle free) needs for the same dw.

    Q~' = Q~ B with B isometric (flightstack/analysis/d_term_path.py), so in the metric of the free map,
    W = (Q~ Q~^T)^-1/2, the whitened fixed-roll map A = W Q~' has singular values s_k in [0, 1]: 1/s_k is how many
    times the free map's force stage 2 needs for a wrench along direction k (unit-free: N and Nm are not mixed).
    Along directions with s_k >= 1/gain_max, dF is eq 65's minimum-norm solution Q~'^# dw (the paper's); along the
    others the pseudo-inverse's 1/s_k is floored to gain_max, so that share of dw is realised only in part
    (s_k gain_max of it). Then ||dF|| <= gain_max ||Q~^# dw|| for every dw. Returns dF; Qt2 @ dF is the wrench
    increment that is realised. gain_max <= 0: the paper's Q~'^# dw."""
    if gain_max <= 0.0:
        return min_norm_solve(Qt2, dw)
    W = inverse_sqrt_psd(Qt @ Qt.T)
    return floored_whitened_solve(W @ Qt2, W, dw, gain_max)


@njit(cache=True)
def conditioned_stage2_wrench(w, w_tr, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta_tr, gain_max):
    """The wrench stage 2 realises when its force change is bounded (conditioned_increment; beyond the paper):
    w_tr + Q~' dF, the maps at the stage-1 geometry (phi, theta_tr) as eq 65's initial guess uses them. It equals
    w where the fixed-roll map needs at most gain_max times the free map's force. gain_max <= 0: w (the paper)."""
    if gain_max <= 0.0:
        return w.copy()
    n = link_R.shape[0]
    rotor_p, cog = rotor_points_and_cog(link_R, link_o, s_fixed, total_mass, gimbal, phi, theta_tr)
    Qt = np.zeros((6, 3 * n))
    kin.vectored_force_matrix(R_des, link_R, rotor_p, cog, Qt)
    Qt2 = np.zeros((6, 2 * n))
    kin.roll_fixed_force_matrix(R_des, link_R, rotor_p, cog, phi, Qt2)
    return w_tr + Qt2 @ conditioned_increment(Qt, Qt2, w - w_tr, gain_max)


@njit(cache=True)
def _sr_candidate(Qt2, dw, eps, lam_tr, theta_tr, cand_l, cand_t):
    """One candidate of Alg. 1: eq 75's command for eps_sr (written to cand_l, cand_t); returns (thrust gap
    ||lambda - lambda_tr||_inf, wrench error ||dw - Q~' dF||)."""
    dF = damped_min_norm_solve(Qt2, dw, eps)
    forces_from_increment(dF, lam_tr, theta_tr, cand_l, cand_t)
    gap = 0.0
    for i in range(lam_tr.shape[0]):
        gap = max(gap, abs(cand_l[i] - lam_tr[i]))
    achieved = Qt2 @ dF
    werr = 0.0
    for r in range(6):
        werr += (dw[r] - achieved[r]) ** 2
    return gap, np.sqrt(werr)


@njit(cache=True)
def sr_inverse_allocation(w, w_tr, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, lam_tr, theta_tr,
                          d_lambda, d_w, eps0, iter_max, lam, theta):
    """Large thrust force avoidance, Alg. 1 with eqs 75-76: F~ = Q~*(w_des - w_tr) + F~_tr, Q~* = Q~'^T (Q~' Q~'^T +
    eps_sr E)^-1, eps_sr starting at eps0 and halved.

    eps_sr -> inf gives lambda -> lambda_tr, eps_sr -> 0 the full w_des. The paper gives the wrench deviation the
    higher priority: eps_sr is halved while the wrench error ||(w_des - w_tr) - Q~'(F~ - F~_tr)|| (N and Nm, the
    paper's w; Q~' the linear map of eq 75) exceeds d_w. The thrust gap ||lambda - lambda_tr||_inf may pass
    d_lambda on the way; the search stops before it passes 2 d_lambda (the lab's exit, reference/jsk_dragon.md
    sec. 1.3 step 4) and keeps the last candidate within it. When even eps0 passes 2 d_lambda, eps_sr is doubled
    instead (eps0 * 2, * 4, ...) until a candidate fits: the most of w_des - w_tr the gap allows, never the
    truncated command without any D term. At most iter_max candidates in all. Writes lam, theta; returns (eps_sr
    used, thrust gap, wrench error, candidates tried); eps_sr = inf when no candidate fits (the truncated command
    is kept)."""
    n = lam_tr.shape[0]
    Qt2 = roll_fixed_map(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta_tr)
    dw = w - w_tr
    eps = eps0
    have = False
    best_eps, best_gap, best_werr = eps0, 0.0, 0.0
    cand_l = np.zeros(n)
    cand_t = np.zeros(n)
    tries = 0
    while tries < iter_max:
        tries += 1
        gap, werr = _sr_candidate(Qt2, dw, eps, lam_tr, theta_tr, cand_l, cand_t)
        if gap > 2.0 * d_lambda:
            break
        have = True
        lam[:] = cand_l
        theta[:] = cand_t
        best_eps, best_gap, best_werr = eps, gap, werr
        if werr <= d_w:
            break
        eps *= 0.5
    # even eps0 passes 2 d_lambda. The truncated command would drop every D term on this tick, exactly when they
    # are large (a fast disturbance), and take them back on the next tick whose gap fits: a damping that switches
    # on and off. Instead eps_sr is raised (doubled: the SR-inverse damps towards lambda_tr) with the remaining
    # candidates until the gap fits, so as much of w_des - w_tr as 2 d_lambda allows is given
    eps = 2.0 * eps0
    while not have and tries < iter_max:
        tries += 1
        gap, werr = _sr_candidate(Qt2, dw, eps, lam_tr, theta_tr, cand_l, cand_t)
        if gap <= 2.0 * d_lambda:
            have = True
            lam[:] = cand_l
            theta[:] = cand_t
            best_eps, best_gap, best_werr = eps, gap, werr
        eps *= 2.0
    if not have:   # no candidate fits: keep the truncated command
        lam[:] = lam_tr
        theta[:] = theta_tr
        best_eps, best_gap = np.inf, 0.0
        best_werr = np.sqrt(np.sum(dw * dw))
    return best_eps, best_gap, best_werr, tries


@njit(cache=True)
def vertical_rolls(R_des, link_R):
    """v_i of eq 84: the roll that makes rotor i entirely vertical (thrust along {CoG} z), from eq 52."""
    n = link_R.shape[0]
    v = np.zeros(n)
    for i in range(n):
        d = kin.mtv(kin.mm(R_des, link_R[i]), kin.vec3(0.0, 0.0, 1.0))
        v[i] = np.arctan2(-d[1], d[2])
    return v


@njit(cache=True)
def locked_rotors(R_des, link_R, lock_angle):
    """Gimbal lock: rotor i is locked when its vertical thrust direction lies within lock_angle of the link's x axis,
    i.e. eq 53's hover pitch |theta_i| is within lock_angle of pi/2, where eq 52's roll atan2(-f_y, f_z) of a
    vanishing (f_y, f_z) is undefined (the lab's gimbal_lock_threshold test, reference/jsk_dragon.md sec. 1.4).
    lock_angle <= 0 locks nothing."""
    n = link_R.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    if lock_angle <= 0.0:
        return out
    s = np.sin(lock_angle)
    for i in range(n):
        d = kin.mtv(kin.mm(R_des, link_R[i]), kin.vec3(0.0, 0.0, 1.0))
        out[i] = np.sqrt(d[1] * d[1] + d[2] * d[2]) < s
    return out


@njit(cache=True)
def fixed_roll_minima(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta):
    """(f'_min, tau'_min) of eqs 77-81 for the rolls phi frozen, at the geometry (phi, theta)."""
    n = link_R.shape[0]
    rotor_p, cog = rotor_points_and_cog(link_R, link_o, s_fixed, total_mass, gimbal, phi, theta)
    link_R_cog = np.zeros((n, 3, 3))
    p_cog = np.zeros((n, 3))
    for i in range(n):
        link_R_cog[i] = kin.mm(R_des, link_R[i])
        p_cog[i] = kin.mv(R_des, rotor_p[i] - cog)
    return (ctl.guaranteed_min_force(ctl.fixed_roll_force_generators(link_R_cog, phi, theta)),
            ctl.guaranteed_min_torque(ctl.fixed_roll_torque_generators(link_R_cog, p_cog, phi)))


@njit(cache=True)
def wrench_residual(w, f_ex_cog, cog_ref, link_R, link_o, s_fixed, total_mass, gimbal, R_des, lam, phi, theta):
    """||w(x) - Q(theta, phi) lambda|| for a command."""
    n = link_R.shape[0]
    Q = np.zeros((6, n))
    cog = model_at(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta, np.zeros((n, 3)),
                   np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3)), Q)
    return _residual(wrench_at(w, f_ex_cog, R_des, cog, cog_ref), Q, lam, np.zeros(6))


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
