"""How hard the allocation pushes the rotors to realise the D terms of eqs 40/42, with the rolls fixed (the proposed
method's stage 2, eqs 62-69) or with every gimbal angle free (the conventional method's eqs 31-32).

Both methods realise a small wrench change dw (the D terms are the fast part of w_des) by the minimum-norm change of
the vectored forces: the free map Q~ of eq 49 (6 x 3N, link-frame forces) for the conventional method, whose initial
guess eq 50 is, and the fixed-roll map Q~' of eq 69 (6 x 2N, rolled-frame x/z forces) for stage 2 of the proposed
method (eq 65 with eq 69's columns; the Gauss-Newton steps of eqs 62-63 only correct the nonlinearity). The norm of
column k of the pseudo-inverse is the force change (N) per unit of wrench component k (N or Nm).

Q~' = Q~ B with B = blockdiag(R_x(phi_i) [e_x e_z]), an isometric embedding (orthonormal columns), so every
fixed-roll force change is a free one of the same norm: the fixed-roll gain is never below the free one. Where it is
several times larger, the D terms of that wrench component are realised by large, partly opposing, rotor forces;
such forces load the joints (docs/gyro_bands.md: the q2-yaw compliance mode of the chain at 2-2.5 Hz).
"""
from __future__ import annotations

import numpy as np

from flightstack.control.allocation import roll_fixed_map, rotor_points_and_cog
from flightstack.model import kinematics as kin

WRENCH_AXES = ("fx", "fy", "fz", "tx", "ty", "tz")     # {CoG} frame


def vectored_force_map(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta) -> np.ndarray:
    """Q~ of eq 49 at the geometry (phi, theta): 6 x 3N, link-frame forces -> {CoG} wrench."""
    n = link_R.shape[0]
    rotor_p, cog = rotor_points_and_cog(link_R, link_o, s_fixed, total_mass, gimbal, np.asarray(phi, float),
                                        np.asarray(theta, float))
    Qt = np.zeros((6, 3 * n))
    kin.vectored_force_matrix(R_des, link_R, rotor_p, cog, Qt)
    return Qt


def min_norm_gains(Q: np.ndarray) -> np.ndarray:
    """[6]: norm of the minimum-norm x with Q x = e_k, per wrench component k (column norms of pinv(Q))."""
    return np.linalg.norm(np.linalg.pinv(np.asarray(Q, float)), axis=0)


def d_term_force_gains(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta) -> dict:
    """Force change per unit wrench change of each {CoG} wrench component (N/N for forces, N/Nm for torques) at the
    gimbal angles (phi, theta): {"fixed_roll": [6] (stage 2, Q~' of eq 69), "free": [6] (Q~ of eq 49),
    "ratio": fixed_roll / free (>= 1)}."""
    phi = np.asarray(phi, float)
    theta = np.asarray(theta, float)
    fixed = min_norm_gains(roll_fixed_map(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta))
    free = min_norm_gains(vectored_force_map(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta))
    return {"fixed_roll": fixed, "free": free, "ratio": fixed / free}


def model_d_term_force_gains(model, phi, theta) -> dict:
    """d_term_force_gains on a RobotModel snapshot (its joints and desired body attitude R_des)."""
    a = model.arrays
    return d_term_force_gains(model.link_R_root, model.link_o_root, model.s_fixed, a.total_mass, a.gimbal,
                              model.R_des, phi, theta)


def fixed_roll_conditioning(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta) -> np.ndarray:
    """[6], descending in [0, 1]: singular values s_k of the fixed-roll map whitened by the free one,
    (Q~ Q~^T)^-1/2 Q~' (numpy SVD). 1/s_k is how many times the free map's force change stage 2 needs for a wrench
    change along direction k; 1/s_min bounds every per-component ratio of d_term_force_gains. The bounded stage 2
    (ALLOC_S2_GAIN = c) realises the D terms exactly where 1/s_k <= c, and s_k c of them elsewhere."""
    Qt = vectored_force_map(link_R, link_o, s_fixed, total_mass, gimbal, R_des, phi, theta)
    Qt2 = roll_fixed_map(link_R, link_o, s_fixed, total_mass, gimbal, R_des, np.asarray(phi, float),
                         np.asarray(theta, float))
    U, S, _ = np.linalg.svd(Qt, full_matrices=False)
    return np.linalg.svd((U / S) @ U.T @ Qt2, compute_uv=False)
