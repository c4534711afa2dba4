"""The allocation entry point of one control tick: proposed two-stage (sections 3.3) or conventional (eqs 31-32).

One njit call per tick; both methods share every kernel, they differ only in which wrench sets the rolls.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .allocation import apply_limits, refined_allocation, rough_allocation, wrench_residual

METHOD_PROPOSED = 0
METHOD_CONVENTIONAL = 1

# info vector layout
INFO_ITER = 0          # stage-1 Gauss-Newton steps
INFO_ITER_REFINED = 1  # stage-2 steps
INFO_RESIDUAL = 2      # ||w_des - Q lambda|| of the final (limited) command
INFO_SATURATED = 3     # 1 when a limit clipped the command
INFO_RESIDUAL_TR = 4   # stage-1 ||w_tr - Q lambda_tr||
INFO_CONVERGED = 5     # 1 when stage 1 reached the tolerance
N_INFO = 6


@njit(cache=True)
def allocate(method, w_des, w_tr, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi_guess, theta_guess, f_in,
             tol, iter_max, thrust_min, thrust_max, roll_lo, roll_hi, pitch_lo, pitch_hi,
             lam, phi, theta, lam_tr, theta_tr, info):
    """Allocate (lambda, phi, theta) for the tick.

    proposed: stage 1 on w_tr gives phi (phi_des = phi_tr, eq 60 ff.) and (lambda_tr, theta_tr); stage 2 refines
    (lambda, theta) against the full w_des with phi fixed (eqs 62-69), so the D terms never move the rolls.
    conventional: all of (lambda, phi, theta) from w_des (eqs 31-32), lambda_tr/theta_tr = the same.
    The command is then limited (apply_limits) and the residual of what will actually be commanded reported."""
    if method == METHOD_CONVENTIONAL:
        steps, err = rough_allocation(w_des, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi_guess,
                                      theta_guess, f_in, tol, iter_max, lam, phi, theta)
        lam_tr[:] = lam
        theta_tr[:] = theta
        info[INFO_ITER] = steps
        info[INFO_ITER_REFINED] = 0
        info[INFO_RESIDUAL_TR] = err
    else:
        steps, err = rough_allocation(w_tr, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi_guess,
                                      theta_guess, f_in, tol, iter_max, lam_tr, phi, theta_tr)
        info[INFO_ITER] = steps
        info[INFO_RESIDUAL_TR] = err
        steps2, _ = refined_allocation(w_des, w_tr, link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, lam_tr,
                                       theta_tr, tol, iter_max, lam, theta)
        info[INFO_ITER_REFINED] = steps2
    info[INFO_CONVERGED] = 1.0 if err <= tol else 0.0
    clipped = apply_limits(lam, phi, theta, thrust_min, thrust_max, roll_lo, roll_hi, pitch_lo, pitch_hi)
    info[INFO_SATURATED] = 1.0 if clipped else 0.0
    info[INFO_RESIDUAL] = wrench_residual(w_des, link_R, link_o, s_fixed, total_mass, gimbal, R_des, lam, phi, theta)
