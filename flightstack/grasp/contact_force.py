"""Maximum contact normal force of a grasp (paper eqs 98-102).

With the joint angles and contact points fixed the statics of eq 98, f_c J_c^T n_c = -tau_q - A_1 F_in, is linear
in (f_c, F_in); with tau_q eliminated by it, eq 100 becomes: maximise f_c subject to A_2 F_in = 0 (eqs 70-71), the
lateral-force discs of eq 101 and the joint-torque box 0 <= tau_q <= tau_max of eq 102. The paper's objective f_c^2
has the same maximiser for f_c >= 0; maximising f_c itself keeps the SQP well scaled.

Solved with scipy's SLSQP from the joint-only optimum (always feasible), with analytic constraint Jacobians. This
is an analysis tool (`dragon analyze grasp-force`), not a per-tick computation.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from .statics import GraspGeometry, contact_normal, internal_wrench_constraint, rotor_jacobian_stack


def contact_jacobian_difference(J_c1, J_c2) -> np.ndarray:
    """J_c = J_{c_1} - J_{c_2} (eq 99)."""
    return np.asarray(J_c1, dtype=float) - np.asarray(J_c2, dtype=float)


def contact_torque_direction(J_c, n_c) -> np.ndarray:
    """J_c^T n_c of eq 98: joint torques per newton of contact force (constant for fixed joints and contacts)."""
    return np.asarray(J_c, dtype=float).T @ np.asarray(n_c, dtype=float)


def joint_torques_for_contact(f_c: float, g, A1, F_in) -> np.ndarray:
    """tau_q = -f_c J_c^T n_c - A_1 F_in (eq 98 solved for the joint torques)."""
    return -float(f_c) * np.asarray(g, dtype=float) - A1 @ np.asarray(F_in, dtype=float).reshape(-1)


def lateral_forces(F_in, R_cog_root) -> np.ndarray:
    """[f_in_x, f_in_y] of every rotor (eq 101) in the level {CoG} frame, N x 2, from stacked root forces."""
    F = np.asarray(F_in, dtype=float).reshape(-1, 3)
    return (F @ np.asarray(R_cog_root, dtype=float).T)[:, :2]


def max_contact_force_joint_only(g, tau_max: float) -> float:
    """Closed form of eqs 100-102 with F_in = 0: tau_q = -f_c g must lie in [0, tau_max] on every joint, so
    f_c = min over joints with g_i < 0 of tau_max / (-g_i); 0 when some joint would need a negative torque."""
    g = np.asarray(g, dtype=float)
    tol = 1e-12            # g is a lever arm (Nm per N, i.e. m): below a picometre it is rounding, not a load
    if np.any(g > tol):          # that joint would have to pull against the grasp: no f_c > 0 is allowed
        return 0.0
    loaded = g < -tol
    if not np.any(loaded):
        return float("inf")      # the contacts load no joint (degenerate geometry)
    return float(np.min(tau_max / -g[loaded]))


@dataclass(frozen=True)
class ContactForceResult:
    f_c: float                   # maximised contact normal force (N)
    F_in: np.ndarray             # [3N] internal forces, root coordinates
    tau_q: np.ndarray            # [Nj] joint torques at the optimum (eq 98)
    success: bool
    message: str
    iterations: int


def max_contact_force(g, A1, A2, R_cog_root, f_bar: float, tau_max: float, maxiter: int = 500,
                      ftol: float = 1e-10) -> ContactForceResult:
    """Eqs 100-102 by SLSQP. g = J_c^T n_c (eq 98), A1 and A2 of eqs 96-97, R_cog_root rotates root vectors into the
    level {CoG} frame in which the lateral bound f_in_x^2 + f_in_y^2 <= f_bar^2 (eq 101) is taken."""
    if not (np.isfinite(f_bar) and f_bar >= 0):
        raise ValueError(f"f_bar must be a finite number >= 0 (N), got {f_bar!r}")
    if not (np.isfinite(tau_max) and tau_max > 0):
        raise ValueError(f"tau_max must be a finite number > 0 (Nm), got {tau_max!r}")
    g = np.asarray(g, dtype=float)
    nj, m = A1.shape
    n = m // 3
    R = np.asarray(R_cog_root, dtype=float)
    P = R[:2, :]                                   # lateral rows of the rotation into {CoG}

    def tau(x):
        return -x[0] * g - A1 @ x[1:]

    d_tau = np.hstack([-g[:, None], -A1])          # d tau / d x

    def lateral_margin(x):
        F = x[1:].reshape(n, 3)
        L = F @ P.T
        return f_bar ** 2 - np.sum(L * L, axis=1)

    def lateral_margin_jac(x):
        F = x[1:].reshape(n, 3)
        L = F @ P.T
        J = np.zeros((n, 1 + m))
        for i in range(n):
            J[i, 1 + 3 * i:4 + 3 * i] = -2.0 * L[i] @ P
        return J

    eq_jac = np.hstack([np.zeros((A2.shape[0], 1)), A2])
    cons = [
        {"type": "eq", "fun": lambda x: A2 @ x[1:], "jac": lambda x: eq_jac},
        {"type": "ineq", "fun": tau, "jac": lambda x: d_tau},
        {"type": "ineq", "fun": lambda x: tau_max - tau(x), "jac": lambda x: -d_tau},
        {"type": "ineq", "fun": lateral_margin, "jac": lateral_margin_jac},
    ]
    f0 = max_contact_force_joint_only(g, tau_max)
    x0 = np.zeros(1 + m)
    x0[0] = f0 if np.isfinite(f0) else 0.0
    objective_grad = np.zeros(1 + m)
    objective_grad[0] = -1.0
    res = minimize(lambda x: -x[0], x0, jac=lambda x: objective_grad, method="SLSQP", constraints=cons,
                   options={"maxiter": maxiter, "ftol": ftol})
    x = res.x
    return ContactForceResult(f_c=float(x[0]), F_in=x[1:].copy(), tau_q=tau(x), success=bool(res.success),
                              message=str(res.message), iterations=int(res.nit))


def max_contact_force_for(geometry: GraspGeometry, f_bar: float, tau_max: float):
    """(thrust-assisted ContactForceResult, joint-only f_c) for one model snapshot (eqs 98-102)."""
    n_c = contact_normal(geometry.p_contact[0], geometry.p_contact[1])
    g = contact_torque_direction(contact_jacobian_difference(*geometry.J_c), n_c)
    A1 = rotor_jacobian_stack(geometry.J_r)
    A2 = internal_wrench_constraint(geometry.p_rotor)
    return max_contact_force(g, A1, A2, geometry.R_cog_root, f_bar, tau_max), max_contact_force_joint_only(g, tau_max)
