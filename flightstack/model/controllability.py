"""Feasible control force polygon / torque convex and their guaranteed minima (eqs 5-10), free and with the gimbal
rolls frozen (eqs 77-81).

The feasible sets are zonotopes sum_k gamma_k v_k, gamma_k in [-1, 1]: the distance from the origin to the face
with normal n is sum_k |n . v_k|, and the faces' normals are the (2D: perpendiculars of, 3D: cross products of
pairs of) generators. The guaranteed minimum is the smallest such distance: the radius of the inscribed circle or
sphere.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .kinematics import col, cross3, mm, rot_x, rot_y


@njit(cache=True)
def guaranteed_min_force(u_xy):
    """f_min of eqs 6-7: min_i sum_j |u_i x u_j| over the 2D generators u_xy [M,2] (normalised by |u_i|, the
    distance along the face normal; for the unit generators of eq 5 this is exactly eq 6)."""
    m = u_xy.shape[0]
    best = np.inf
    for i in range(m):
        ni = np.sqrt(u_xy[i, 0] ** 2 + u_xy[i, 1] ** 2)
        if ni < 1e-12:
            continue
        d = 0.0
        for j in range(m):
            d += abs(u_xy[i, 0] * u_xy[j, 1] - u_xy[i, 1] * u_xy[j, 0])
        d /= ni
        if d < best:
            best = d
    return 0.0 if best == np.inf else best


@njit(cache=True)
def guaranteed_min_torque(v):
    """tau_min of eqs 9-10: min over generator pairs (i, j) of sum_k |n_ij . v_k|, n_ij = (v_i x v_j)/|v_i x v_j|.
    Pairs of parallel generators define no face and are skipped; a flat zonotope gives 0."""
    m = v.shape[0]
    best = np.inf
    scale = 0.0
    for k in range(m):
        scale = max(scale, np.sqrt(v[k, 0] ** 2 + v[k, 1] ** 2 + v[k, 2] ** 2))
    tol = 1e-9 * max(scale * scale, 1e-30)
    for i in range(m):
        for j in range(i + 1, m):
            n = cross3(v[i], v[j])
            nn = np.sqrt(n[0] ** 2 + n[1] ** 2 + n[2] ** 2)
            if nn < tol:
                continue
            n = n / nn
            d = 0.0
            for k in range(m):
                d += abs(n[0] * v[k, 0] + n[1] * v[k, 1] + n[2] * v[k, 2])
            if d < best:
                best = d
    return 0.0 if best == np.inf else best


@njit(cache=True)
def free_force_generators(n_rotors):
    """u_xy of eq 5 for free vectoring angles: [1,0] and [0,1] for every rotor."""
    u = np.zeros((2 * n_rotors, 2))
    for i in range(n_rotors):
        u[2 * i, 0] = 1.0
        u[2 * i + 1, 1] = 1.0
    return u


@njit(cache=True)
def free_torque_generators(rotor_p):
    """v'_ij of eq 8: p_{F_i} x e_j, j = x, y, z (rotor positions in {CoG})."""
    n = rotor_p.shape[0]
    v = np.zeros((3 * n, 3))
    for i in range(n):
        for j in range(3):
            e = np.zeros(3)
            e[j] = 1.0
            v[3 * i + j] = cross3(rotor_p[i], e)
    return v


@njit(cache=True)
def fixed_roll_force_generators(link_R_cog, phi, theta):
    """u_theta_i of eq 79: with the roll phi_i frozen, the lateral force a rotor can add by its pitch, i.e. the
    horizontal part of d u_i / d theta_i = R_{CoG,L_i} R_x(phi_i) R_y(theta_i) e_x (unit when the thrust is vertical;
    for a level link of yaw psi this is eq 79's [cos(phi + psi), -sin(phi + psi)] up to the sign convention)."""
    n = link_R_cog.shape[0]
    u = np.zeros((n, 2))
    for i in range(n):
        t = mm(mm(link_R_cog[i], rot_x(phi[i])), rot_y(theta[i]))
        u[i, 0] = t[0, 0]
        u[i, 1] = t[1, 0]
    return u


@njit(cache=True)
def eq79_force_generators(link_R_cog, phi):
    """u_theta_i of eq 79 as the paper writes it: [cos(phi_i + psi_i), -sin(phi_i + psi_i)], psi_i the yaw of link i
    in {CoG} (atan2 of its x axis' horizontal components). It ignores theta_i and the link's own tilt, so it equals
    the exact horizontal part of d u_i / d theta_i (fixed_roll_force_generators) only in the geometry it was drawn
    for; tools.analyze_volume reports both."""
    n = link_R_cog.shape[0]
    u = np.zeros((n, 2))
    for i in range(n):
        psi = np.arctan2(link_R_cog[i][1, 0], link_R_cog[i][0, 0])
        u[i, 0] = np.cos(phi[i] + psi)
        u[i, 1] = -np.sin(phi[i] + psi)
    return u


@njit(cache=True)
def fixed_roll_torque_generators(link_R_cog, rotor_p, phi):
    """v''_i1, v''_i2 of eqs 80-81: p_{F_i} x (R_{CoG,L_i} R_x(phi_i) e_x) and ... e_z."""
    n = rotor_p.shape[0]
    v = np.zeros((2 * n, 3))
    for i in range(n):
        RG = mm(link_R_cog[i], rot_x(phi[i]))
        v[2 * i] = cross3(rotor_p[i], col(RG, 0))
        v[2 * i + 1] = cross3(rotor_p[i], col(RG, 2))
    return v


def controllability(model, fixed_roll: bool = False, phi=None, theta=None) -> tuple[float, float]:
    """(f_min, tau_min) of a RobotModel snapshot: free angles (eqs 5-10) or rolls frozen at phi (eqs 77-81)."""
    if not fixed_roll:
        return (float(guaranteed_min_force(free_force_generators(model.n))),
                float(guaranteed_min_torque(free_torque_generators(model.rotor_p))))
    phi = model.phi if phi is None else np.asarray(phi, dtype=float)
    theta = model.theta if theta is None else np.asarray(theta, dtype=float)
    return (float(guaranteed_min_force(fixed_roll_force_generators(model.link_R, phi, theta))),
            float(guaranteed_min_torque(fixed_roll_torque_generators(model.link_R, model.rotor_p, phi))))
