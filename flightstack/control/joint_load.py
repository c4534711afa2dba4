"""Joint loads of a stage-2 force increment, and the increment that keeps them small (issue 12; beyond the paper,
docs/gyro_bands.md sec. 7).

The paper's model is rigid and quasi-static (eqs 19-21): a wrench change dw accelerates the whole chain as one body,
a = df / M, alpha = I^-1 dtau (about the CoG, the angular velocity's terms left out as eq 20 does). A rotor-force
increment dF realising dw loads joint j by what its forces do to the sub-chain S_j beyond the joint minus what S_j
needs to follow that rigid-body acceleration:

    tau_int_j = a_j . [ sum_{rotors i in S_j} (p_i - o_j) x dF_i  -  sum_{segments s in S_j} M_s(a, alpha) ]
    M_s = I_s alpha + (c_s - o_j) x m_s (a + alpha x (c_s - c))

(a_j, o_j the joint's axis and a point on it; segment s of mass m_s, CoM c_s, inertia I_s about c_s). Forces that
are internal (Q~' dF = 0) load the joints by their static moments alone (the J_r^T f of eq 90); a dF that gives
every sub-chain exactly its share loads none. On the real robot tau_int deflects the compliant joint servos (the
XH430 position loop through the 2:1 pulley: 62.6 Nm/rad in sim_bridge/profiles/realistic.yaml); the q2-yaw mode at
2.0-2.5 Hz is the 1-3 Hz gyro excess of docs/gyro_bands.md.

Stage 2's fixed-roll map Q~' (eq 69, 6 x 2N) leaves a null space of dimension 2N - 6 (2 for the quad, 6 for the
hex, 0 for the tri). The paper's increment is its minimum-norm solution Q~'^# dw (eq 65). The joint-load-aware
increment is the weighted minimum norm

    dF = argmin ||dF||^2 + mu ||J_int dF||^2   s.t.  Q~' dF = dw,      J_int = J_rot - D Q~'

(J_rot: the rotor forces' moments about the joint axes; D: the rigid-body share per unit wrench). With
H = E + mu J_int^T J_int = L L^T (Cholesky), dF = L^-T (Q~' L^-T)^# dw: a 2N x 2N Cholesky and eq 65's 6 x 6 solve.
mu = 0 is eq 65 exactly. mu has the unit 1/m^2 (N^2 of force against (N m)^2 of joint torque).

Layout of the per-tick joint rows (joint_load_rows, root coordinates except the D row, which acts on the {CoG}
wrench as Q~' gives it): [axis 3 | point 3 | D 6], joints in the order of q (pitch, yaw of joint 1, ...).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from flightstack.model.arrays import G_PITCH_MASS, G_ROLL_MASS

from .linalg import floored_whitened_solve, inverse_sqrt_psd, min_norm_solve

JR_AXIS, JR_POINT, JR_RIGID = 0, 3, 6
N_JR = 12


@njit(cache=True)
def _inv3(A):
    """Inverse of a 3 x 3 (the composite inertia: symmetric positive definite)."""
    a, b, c = A[0, 0], A[0, 1], A[0, 2]
    d, e, f = A[1, 0], A[1, 1], A[1, 2]
    g, h, k = A[2, 0], A[2, 1], A[2, 2]
    det = a * (e * k - f * h) - b * (d * k - f * g) + c * (d * h - e * g)
    out = np.empty((3, 3))
    out[0, 0], out[0, 1], out[0, 2] = (e * k - f * h) / det, (c * h - b * k) / det, (b * f - c * e) / det
    out[1, 0], out[1, 1], out[1, 2] = (f * g - d * k) / det, (a * k - c * g) / det, (c * d - a * f) / det
    out[2, 0], out[2, 1], out[2, 2] = (d * h - e * g) / det, (b * g - a * h) / det, (a * e - b * d) / det
    return out


@njit(cache=True)
def _mm_into(A, B, out):
    """out = A B (3 x 3), kinematics.mm's formula without its allocation."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit(cache=True)
def _rotated_inertia_into(R, inertia, RI, out):
    """out = R I R^T (kinematics.mm twice, R^T read in place; RI a 3 x 3 scratch)."""
    _mm_into(R, inertia, RI)
    for i in range(3):
        for j in range(3):
            out[i, j] = RI[i, 0] * R[j, 0] + RI[i, 1] * R[j, 1] + RI[i, 2] * R[j, 2]


@njit(cache=True)
def _rot_into(axis, a, out):
    """kinematics.rot_x (axis 0) / rot_y (axis 1) of angle a into out."""
    c, s = np.cos(a), np.sin(a)
    if axis == 0:
        out[0, 0], out[0, 1], out[0, 2] = 1.0, 0.0, 0.0
        out[1, 0], out[1, 1], out[1, 2] = 0.0, c, -s
        out[2, 0], out[2, 1], out[2, 2] = 0.0, s, c
    else:
        out[0, 0], out[0, 1], out[0, 2] = c, 0.0, s
        out[1, 0], out[1, 1], out[1, 2] = 0.0, 1.0, 0.0
        out[2, 0], out[2, 1], out[2, 2] = -s, 0.0, c


@njit(cache=True)
def _add_segment(coef_a, coef_alpha, ax, o, cog, m, c, I_root):
    """One segment's share of the moment about the axis ax through o that following (a, alpha) needs:
    ax . M_s = a . (m h) + alpha . (I_s ax + m r x h), h = ax x (c - o), r = c - cog (root coordinates; I_root the
    segment's inertia about its CoM in root coordinates). Scalars only (kinematics.cross3 / mv's formulas): this
    runs ~60 times per tick on the quad."""
    if m == 0.0:
        return
    d0, d1, d2 = c[0] - o[0], c[1] - o[1], c[2] - o[2]
    h0 = ax[1] * d2 - ax[2] * d1
    h1 = ax[2] * d0 - ax[0] * d2
    h2 = ax[0] * d1 - ax[1] * d0
    r0, r1, r2 = c[0] - cog[0], c[1] - cog[1], c[2] - cog[2]
    rh0 = r1 * h2 - r2 * h1
    rh1 = r2 * h0 - r0 * h2
    rh2 = r0 * h1 - r1 * h0
    coef_a[0] += m * h0
    coef_a[1] += m * h1
    coef_a[2] += m * h2
    coef_alpha[0] += (I_root[0, 0] * ax[0] + I_root[0, 1] * ax[1] + I_root[0, 2] * ax[2]) + m * rh0
    coef_alpha[1] += (I_root[1, 0] * ax[0] + I_root[1, 1] * ax[1] + I_root[1, 2] * ax[2]) + m * rh1
    coef_alpha[2] += (I_root[2, 0] * ax[0] + I_root[2, 1] * ax[1] + I_root[2, 2] * ax[2]) + m * rh2


@njit(cache=True)
def _mv_at(A, v0, v1, v2, r):
    """Row r of A v (kinematics.mv's formula)."""
    return A[r, 0] * v0 + A[r, 1] * v1 + A[r, 2] * v2


@njit(cache=True)
def joint_load_rows_kernel(joint_offset, link_mass, link_com, link_inertia, joint_mass, joint_com, joint_inertia,
                           extra_link, extra_mass, extra_com, extra_inertia, gimbal, roll_inertia, pitch_inertia,
                           total_mass, phi, theta, R_des, link_R, link_o, joint_R, joint_o, roll_c, pitch_c,
                           inertia_cog, cog, rows):
    """Per joint (rows [2(N-1), N_JR]): axis, axis point and the rigid-body share D (module docstring), from one
    model snapshot (the segments as kinematics.inertia_about_cog lumps them; the gimbal modules at (phi, theta)).
    The inter-joint segment j moves with joint j's pitch but not its yaw (jacobians.point_jacobian). Every
    segment's CoM and rotated inertia are formed once, then summed per joint. The small products are written
    into scratch buffers (kinematics' formulas, the same operations in the same order: bit for bit the
    allocating form, tests/test_joint_load_rows_fast.py)."""
    n = link_R.shape[0]
    nx, nij = extra_mass.shape[0], joint_mass.shape[0]
    I_inv = _inv3(inertia_cog)
    seg_c = np.zeros((3 * n + nx + nij, 3))
    seg_I = np.zeros((3 * n + nx + nij, 3, 3))
    scratch = np.empty((4, 3, 3))
    RI, Rx, RG, RF = scratch[0], scratch[1], scratch[2], scratch[3]
    for i in range(n):
        for r in range(3):
            seg_c[3 * i, r] = link_o[i, r] + _mv_at(link_R[i], link_com[i, 0], link_com[i, 1], link_com[i, 2], r)
        _rotated_inertia_into(link_R[i], link_inertia[i], RI, seg_I[3 * i])
        _rot_into(0, phi[i], Rx)
        _mm_into(link_R[i], Rx, RG)
        seg_c[3 * i + 1] = roll_c[i]
        _rotated_inertia_into(RG, roll_inertia[i], RI, seg_I[3 * i + 1])
        seg_c[3 * i + 2] = pitch_c[i]
        _rot_into(1, theta[i], Rx)
        _mm_into(RG, Rx, RF)
        _rotated_inertia_into(RF, pitch_inertia[i], RI, seg_I[3 * i + 2])
    for k in range(nx):
        li = extra_link[k]
        for r in range(3):
            seg_c[3 * n + k, r] = link_o[li, r] + _mv_at(link_R[li], extra_com[k, 0], extra_com[k, 1],
                                                          extra_com[k, 2], r)
        _rotated_inertia_into(link_R[li], extra_inertia[k], RI, seg_I[3 * n + k])
    for k in range(nij):
        for r in range(3):
            seg_c[3 * n + nx + k, r] = joint_o[k, r] + _mv_at(joint_R[k], joint_com[k, 0], joint_com[k, 1],
                                                               joint_com[k, 2], r)
        _rotated_inertia_into(joint_R[k], joint_inertia[k], RI, seg_I[3 * n + nx + k])
    ax, o, ca, cw = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    for jj in range(2 * (n - 1)):
        j, is_yaw = jj // 2, jj % 2 == 1
        Rj = joint_R[j]
        for r in range(3):
            if is_yaw:
                ax[r] = Rj[r, 2]
                o[r] = joint_o[j, r] + Rj[r, 0] * joint_offset[j]
            else:
                ax[r] = Rj[r, 1]
                o[r] = joint_o[j, r]
            ca[r] = 0.0
            cw[r] = 0.0
        for i in range(j + 1, n):       # links beyond joint j (with their gimbal modules and extras)
            _add_segment(ca, cw, ax, o, cog, link_mass[i], seg_c[3 * i], seg_I[3 * i])
            _add_segment(ca, cw, ax, o, cog, gimbal[i, G_ROLL_MASS], seg_c[3 * i + 1], seg_I[3 * i + 1])
            _add_segment(ca, cw, ax, o, cog, gimbal[i, G_PITCH_MASS], seg_c[3 * i + 2], seg_I[3 * i + 2])
        for k in range(nx):
            if extra_link[k] > j:
                _add_segment(ca, cw, ax, o, cog, extra_mass[k], seg_c[3 * n + k], seg_I[3 * n + k])
        for k in range(nij):
            if k > j or (k == j and not is_yaw):
                _add_segment(ca, cw, ax, o, cog, joint_mass[k], seg_c[3 * n + nx + k], seg_I[3 * n + nx + k])
        # a = R_des^T df / M, alpha = R_des^T I_cog^-1 dtau ({CoG} wrench, I_cog symmetric)
        w0, w1, w2 = _mv_at(R_des, cw[0], cw[1], cw[2], 0), _mv_at(R_des, cw[0], cw[1], cw[2], 1), \
            _mv_at(R_des, cw[0], cw[1], cw[2], 2)
        for r in range(3):
            rows[jj, JR_AXIS + r] = ax[r]
            rows[jj, JR_POINT + r] = o[r]
            rows[jj, JR_RIGID + r] = _mv_at(R_des, ca[0], ca[1], ca[2], r) / total_mass
            rows[jj, JR_RIGID + 3 + r] = _mv_at(I_inv, w0, w1, w2, r)


def joint_load_rows(model, out=None) -> np.ndarray:
    """joint_load_rows_kernel on a RobotModel snapshot (flightstack.model.robot_model): [2(N-1), N_JR]."""
    a = model.arrays
    rows = np.zeros((max(2 * (model.n - 1), 0), N_JR)) if out is None else out
    joint_load_rows_kernel(a.joint_offset, a.link_mass, a.link_com, a.link_inertia, a.joint_mass, a.joint_com,
                           a.joint_inertia, a.extra_link, a.extra_mass, a.extra_com, a.extra_inertia, a.gimbal,
                           a.roll_inertia, a.pitch_inertia, a.total_mass, model.phi, model.theta, model.R_des,
                           model.link_R_root, model.link_o_root, model.joint_R_root, model.joint_o_root,
                           model.roll_c_root, model.pitch_c_root, model.inertia, model.cog_root, rows)
    return rows


NO_JOINT_ROWS = np.zeros((0, N_JR))


def tick_joint_rows(model, cfg, cfg_index) -> np.ndarray:
    """The joint rows for the tick's allocation when the joint-load-aware increment is on (cfg[cfg_index] > 0),
    else an empty table (two_stage.allocate then takes the paper's increment without computing anything)."""
    if cfg[cfg_index] <= 0.0 or model.n < 2:
        return NO_JOINT_ROWS
    return joint_load_rows(model)


@njit(cache=True)
def rotor_joint_moments(rows, R_des, rotor_p, Qmap, cols_per_rotor):
    """J_rot [2(N-1), K N]: moment about joint j's axis of a unit force along column c of a force map Qmap
    (Q~' of eq 69 with 2 columns per rotor, or Q~ of eq 49 with 3), applied at rotor c // cols_per_rotor, when that
    rotor is beyond joint j. The column's direction is Qmap's force rows ({CoG}) rotated back to root
    coordinates; rotor_p in root coordinates."""
    nj = rows.shape[0]
    nc = Qmap.shape[1]
    J = np.zeros((nj, nc))
    D = np.empty((nc, 3))       # each column's direction, once (kinematics.mtv's formula)
    for c in range(nc):
        for r in range(3):
            D[c, r] = R_des[0, r] * Qmap[0, c] + R_des[1, r] * Qmap[1, c] + R_des[2, r] * Qmap[2, c]
    for jj in range(nj):
        j = jj // 2
        a0, a1, a2 = rows[jj, JR_AXIS], rows[jj, JR_AXIS + 1], rows[jj, JR_AXIS + 2]
        o0, o1, o2 = rows[jj, JR_POINT], rows[jj, JR_POINT + 1], rows[jj, JR_POINT + 2]
        for c in range(nc):
            i = c // cols_per_rotor
            if i <= j:
                continue
            p0, p1, p2 = rotor_p[i, 0] - o0, rotor_p[i, 1] - o1, rotor_p[i, 2] - o2
            # a . ((p - o) x d) = d . (a x (p - o)), kinematics.cross3's formula
            h0, h1, h2 = a1 * p2 - a2 * p1, a2 * p0 - a0 * p2, a0 * p1 - a1 * p0
            J[jj, c] = D[c, 0] * h0 + D[c, 1] * h1 + D[c, 2] * h2
    return J


@njit(cache=True)
def internal_joint_torque_map(rows, R_des, rotor_p, Qmap, cols_per_rotor):
    """J_int = J_rot - D Qmap [2(N-1), K N]: the joint torques beyond the rigid-body share per unit force along each
    column of Qmap (module docstring)."""
    J = rotor_joint_moments(rows, R_des, rotor_p, Qmap, cols_per_rotor)
    nj, nc = J.shape
    for jj in range(nj):
        for c in range(nc):
            s = 0.0
            for r in range(6):
                s += rows[jj, JR_RIGID + r] * Qmap[r, c]
            J[jj, c] -= s
    return J


@njit(cache=True)
def _cholesky(H):
    """Lower L with L L^T = H (H = E + mu J^T J: symmetric, eigenvalues >= 1, so no pivoting or guard needed)."""
    n = H.shape[0]
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = H[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = np.sqrt(s) if i == j else s / L[j, j]
    return L


@njit(cache=True)
def _forward_solve(L, M):
    """X with L X = M (L lower triangular, M n x k)."""
    n, k = M.shape
    X = np.zeros((n, k))
    for c in range(k):
        for i in range(n):
            s = M[i, c]
            for j in range(i):
                s -= L[i, j] * X[j, c]
            X[i, c] = s / L[i, i]
    return X


@njit(cache=True)
def _back_solve_t(L, y):
    """x with L^T x = y (L lower triangular)."""
    n = y.shape[0]
    x = np.zeros(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@njit(cache=True)
def _metric_factor(J_int, mu, nc):
    """L with L L^T = E + mu J_int^T J_int (nc x nc)."""
    H = mu * (J_int.T @ J_int)
    for c in range(nc):
        H[c, c] += 1.0
    return _cholesky(H)


@njit(cache=True)
def joint_aware_increment(Qmap, J_int, dw, mu):
    """argmin ||dF||^2 + mu ||J_int dF||^2 s.t. Qmap dF = dw (module docstring). mu <= 0 or no joints: the
    minimum-norm Qmap^# dw of eq 65, the same call as today's stage 2 (bit for bit). Else H = E + mu J_int^T J_int
    = L L^T and dF = L^-T (Qmap L^-T)^# dw (the minimum norm in the metric H)."""
    if mu <= 0.0 or J_int.shape[0] == 0:
        return min_norm_solve(Qmap, dw)
    L = _metric_factor(J_int, mu, Qmap.shape[1])
    Bt = _forward_solve(L, Qmap.T.copy())           # L^-1 Qmap^T: Qmap L^-T = Bt^T
    return _back_solve_t(L, min_norm_solve(Bt.T.copy(), dw))


@njit(cache=True)
def joint_aware_conditioned_increment(Qt, Qt2, J_free, J_fixed, dw, gain_max, mu):
    """The bounded stage 2 (allocation.conditioned_increment) with the cost ||dF||^2 + mu ||tau_int||^2 in place of
    ||dF||^2 (beyond the paper; ALLOC_S2_JBOUND = 1). The free map Q~ (eq 49, every gimbal angle free; J_free its
    internal joint torques) realises dw at the least cost dw^T (Q~ H_f^-1 Q~^T)^-1 dw, H_f = E + mu J_free^T J_free;
    with W = (Q~ H_f^-1 Q~^T)^-1/2 and H = E + mu J_fixed^T J_fixed = L L^T, the whitened fixed-roll map
    A = W Q~' L^-T has singular values s_k in [0, 1] (Q~' = Q~ B and J_fixed = J_free B with B isometric: the
    fixed-roll forces are free ones), 1/s_k the square root of how many times the free map's cost stage 2 needs
    along direction k. As in conditioned_increment, directions with 1/s_k <= gain_max are realised in full and the
    others by s_k gain_max; the increment is the least-cost one for the share it realises. mu = 0: the bound and
    increment of conditioned_increment (the same numbers up to rounding; allocate calls that one then)."""
    n3 = Qt.shape[1]
    n2 = Qt2.shape[1]
    Lf = _metric_factor(J_free, mu, n3)
    C = _forward_solve(Lf, Qt.T.copy())             # Lf^-1 Q~^T: G = C^T C = Q~ H_f^-1 Q~^T
    W = inverse_sqrt_psd(C.T @ C)
    L = _metric_factor(J_fixed, mu, n2)
    Bt = _forward_solve(L, Qt2.T.copy())            # (Q~' L^-T)^T
    return _back_solve_t(L, floored_whitened_solve(W @ Bt.T, W, dw, gain_max))
