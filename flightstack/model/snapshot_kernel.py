"""The per-tick model snapshot (eqs 1, 4, 19-21, 48) as one numba kernel without temporaries.

The same products and sums as the composition of `kinematics`' kernels it replaces (link_frames, fixed_mass_moment,
gimbal_points, cog_root, inertia_about_cog, wrench_matrix, vectored_force_matrix), in the same order, so the
snapshot is bit for bit theirs (tests/test_model_snapshot_kernel.py); only the ~200 small arrays those allocate per
call (3 x 3 rotations, products, columns) are gone: the rotations go to one scratch matrix, the {CoG} rotor
positions and directions are computed once and reused for Q and Q~ (the composition computed them three times, to
the same bits).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .arrays import G_PITCH_MASS, G_ROLL_MASS
from .kinematics import gimbal_points


@njit(cache=True)
def _set_rot_x(a, B):
    c, s = np.cos(a), np.sin(a)
    B[0, 0], B[0, 1], B[0, 2] = 1.0, 0.0, 0.0
    B[1, 0], B[1, 1], B[1, 2] = 0.0, c, -s
    B[2, 0], B[2, 1], B[2, 2] = 0.0, s, c


@njit(cache=True)
def _set_rot_y(a, B):
    c, s = np.cos(a), np.sin(a)
    B[0, 0], B[0, 1], B[0, 2] = c, 0.0, s
    B[1, 0], B[1, 1], B[1, 2] = 0.0, 1.0, 0.0
    B[2, 0], B[2, 1], B[2, 2] = -s, 0.0, c


@njit(cache=True)
def _set_rot_z(a, B):
    c, s = np.cos(a), np.sin(a)
    B[0, 0], B[0, 1], B[0, 2] = c, -s, 0.0
    B[1, 0], B[1, 1], B[1, 2] = s, c, 0.0
    B[2, 0], B[2, 1], B[2, 2] = 0.0, 0.0, 1.0


@njit(cache=True)
def _mm_to(A, B, C):
    """C = A B (kinematics.mm's sums); C must not be A or B."""
    for i in range(3):
        for j in range(3):
            C[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit(cache=True)
def _add_segment_inertia(acc, m, R, inertia, p0, p1, p2, c, RI):
    """kinematics._add_segment_inertia with the segment's CoM given as (p0, p1, p2) and RI a scratch matrix."""
    d0, d1, d2 = p0 - c[0], p1 - c[1], p2 - c[2]
    _mm_to(R, inertia, RI)
    dd = d0 * d0 + d1 * d1 + d2 * d2
    for i in range(3):
        di = d0 if i == 0 else (d1 if i == 1 else d2)
        for j in range(3):
            dj = d0 if j == 0 else (d1 if j == 1 else d2)
            acc[i, j] += RI[i, 0] * R[j, 0] + RI[i, 1] * R[j, 1] + RI[i, 2] * R[j, 2] - m * di * dj
        acc[i, i] += m * dd


@njit(cache=True)
def _add_point_inertia(acc, m, R, inertia, o, com, c, RI):
    """A segment whose CoM is o + R com (root coordinates), as inertia_about_cog forms it."""
    p0 = o[0] + (R[0, 0] * com[0] + R[0, 1] * com[1] + R[0, 2] * com[2])
    p1 = o[1] + (R[1, 0] * com[0] + R[1, 1] * com[1] + R[1, 2] * com[2])
    p2 = o[2] + (R[2, 0] * com[0] + R[2, 1] * com[1] + R[2, 2] * com[2])
    _add_segment_inertia(acc, m, R, inertia, p0, p1, p2, c, RI)


@njit(cache=True)
def _add_moment(s, m, o, R, com):
    """s += m (o + R com) (fixed_mass_moment's term)."""
    for r in range(3):
        s[r] += m * (o[r] + (R[r, 0] * com[0] + R[r, 1] * com[1] + R[r, 2] * com[2]))


@njit(cache=True)
def model_snapshot(link_length, joint_offset, link_mass, link_com, link_inertia, joint_mass, joint_com,
                   joint_inertia, extra_link, extra_mass, extra_com, extra_inertia, gimbal, roll_inertia,
                   pitch_inertia, total_mass, q, phi, theta, R_des,
                   link_R, link_o, joint_R, joint_o, rotor_p, rotor_u, roll_c, pitch_c,
                   link_R_cog, rotor_p_cog, rotor_u_cog, Q, Qt, inertia_cog, cog, s_fixed):
    """The whole per-tick model update in one call: frames, CoG, inertia about the CoG, and (in {CoG}) the link
    rotations, rotor positions/directions, Q (eq 4) and Q~ (eq 48). Root-coordinate results go to the first
    buffers, {CoG} results to the *_cog ones; cog and s_fixed (3-vectors) are written in place."""
    n = link_length.shape[0]
    B = np.empty((3, 3))       # the one rotation of the moment
    RG = np.empty((3, 3))      # a gimbal's roll frame
    RF = np.empty((3, 3))      # its pitch frame
    RI = np.empty((3, 3))      # R I of a segment
    # frames (link_frames): joint i's pitch frame is joint_R[i], the next link's frame link_R[i + 1]
    for r in range(3):
        for c in range(3):
            link_R[0, r, c] = 1.0 if r == c else 0.0
        link_o[0, r] = 0.0
    for i in range(n - 1):
        _set_rot_y(q[2 * i], B)
        _mm_to(link_R[i], B, joint_R[i])
        for r in range(3):
            joint_o[i, r] = link_o[i, r] + link_R[i, r, 0] * link_length[i]
        _set_rot_z(q[2 * i + 1], B)
        _mm_to(joint_R[i], B, link_R[i + 1])
        for r in range(3):
            link_o[i + 1, r] = joint_o[i, r] + joint_R[i, r, 0] * joint_offset[i]
    # first mass moment of the segments that do not move with the gimbals (fixed_mass_moment)
    s_fixed[:] = 0.0
    for i in range(link_mass.shape[0]):
        _add_moment(s_fixed, link_mass[i], link_o[i], link_R[i], link_com[i])
    for i in range(joint_mass.shape[0]):
        _add_moment(s_fixed, joint_mass[i], joint_o[i], joint_R[i], joint_com[i])
    for k in range(extra_mass.shape[0]):
        li = extra_link[k]
        _add_moment(s_fixed, extra_mass[k], link_o[li], link_R[li], extra_com[k])
    gimbal_points(link_R, link_o, gimbal, phi, theta, rotor_p, rotor_u, roll_c, pitch_c)
    # CoG (cog_root)
    s0, s1, s2 = s_fixed[0], s_fixed[1], s_fixed[2]
    for i in range(gimbal.shape[0]):
        mr, mp = gimbal[i, G_ROLL_MASS], gimbal[i, G_PITCH_MASS]
        s0 += mr * roll_c[i, 0] + mp * pitch_c[i, 0]
        s1 += mr * roll_c[i, 1] + mp * pitch_c[i, 1]
        s2 += mr * roll_c[i, 2] + mp * pitch_c[i, 2]
    cog[0], cog[1], cog[2] = s0 / total_mass, s1 / total_mass, s2 / total_mass
    # inertia about the CoG, root coordinates (inertia_about_cog), into inertia_cog as the accumulator
    acc = np.zeros((3, 3))
    for i in range(link_mass.shape[0]):
        _add_point_inertia(acc, link_mass[i], link_R[i], link_inertia[i], link_o[i], link_com[i], cog, RI)
        _set_rot_x(phi[i], B)
        _mm_to(link_R[i], B, RG)
        _add_segment_inertia(acc, gimbal[i, G_ROLL_MASS], RG, roll_inertia[i], roll_c[i, 0], roll_c[i, 1],
                             roll_c[i, 2], cog, RI)
        _set_rot_y(theta[i], B)
        _mm_to(RG, B, RF)
        _add_segment_inertia(acc, gimbal[i, G_PITCH_MASS], RF, pitch_inertia[i], pitch_c[i, 0], pitch_c[i, 1],
                             pitch_c[i, 2], cog, RI)
    for i in range(joint_mass.shape[0]):
        _add_point_inertia(acc, joint_mass[i], joint_R[i], joint_inertia[i], joint_o[i], joint_com[i], cog, RI)
    for k in range(extra_mass.shape[0]):
        li = extra_link[k]
        _add_point_inertia(acc, extra_mass[k], link_R[li], extra_inertia[k], link_o[li], extra_com[k], cog, RI)
    # R_des I R_des^T
    _mm_to(R_des, acc, RI)
    for i in range(3):
        for j in range(3):
            inertia_cog[i, j] = RI[i, 0] * R_des[j, 0] + RI[i, 1] * R_des[j, 1] + RI[i, 2] * R_des[j, 2]
    # {CoG} link rotations, rotor positions and directions, then Q (wrench_matrix) and Q~ (vectored_force_matrix)
    for i in range(n):
        Rc = link_R_cog[i]
        _mm_to(R_des, link_R[i], Rc)
        d0, d1, d2 = rotor_p[i, 0] - cog[0], rotor_p[i, 1] - cog[1], rotor_p[i, 2] - cog[2]
        u0, u1, u2 = rotor_u[i, 0], rotor_u[i, 1], rotor_u[i, 2]
        for r in range(3):
            rotor_p_cog[i, r] = R_des[r, 0] * d0 + R_des[r, 1] * d1 + R_des[r, 2] * d2
            rotor_u_cog[i, r] = R_des[r, 0] * u0 + R_des[r, 1] * u1 + R_des[r, 2] * u2
        p0, p1, p2 = rotor_p_cog[i, 0], rotor_p_cog[i, 1], rotor_p_cog[i, 2]
        u0, u1, u2 = rotor_u_cog[i, 0], rotor_u_cog[i, 1], rotor_u_cog[i, 2]
        Q[0, i], Q[1, i], Q[2, i] = u0, u1, u2
        Q[3, i], Q[4, i], Q[5, i] = p1 * u2 - p2 * u1, p2 * u0 - p0 * u2, p0 * u1 - p1 * u0
        for c in range(3):
            k0, k1, k2 = Rc[0, c], Rc[1, c], Rc[2, c]
            Qt[0, 3 * i + c], Qt[1, 3 * i + c], Qt[2, 3 * i + c] = k0, k1, k2
            Qt[3, 3 * i + c] = p1 * k2 - p2 * k1
            Qt[4, 3 * i + c] = p2 * k0 - p0 * k2
            Qt[5, 3 * i + c] = p0 * k1 - p1 * k0


@njit(cache=True)
def cog_state_into(root_p, root_v, R_world_root, omega_root, cog_root, R_des, p, v, R_cog, omega):
    """kinematics.cog_state_from_root into preallocated p, v (world), R_cog = R_{W,CoG} and omega ({CoG} rate):
    r = r_L1 + R c, v = v_L1 + R (omega x c), R_{W,CoG} = R_{W,L1} R_des^T, omega_CoG = R_des omega (eqs 19-20)."""
    R, c, w = R_world_root, cog_root, omega_root
    x0 = w[1] * c[2] - w[2] * c[1]
    x1 = w[2] * c[0] - w[0] * c[2]
    x2 = w[0] * c[1] - w[1] * c[0]
    for r in range(3):
        p[r] = root_p[r] + (R[r, 0] * c[0] + R[r, 1] * c[1] + R[r, 2] * c[2])
        v[r] = root_v[r] + (R[r, 0] * x0 + R[r, 1] * x1 + R[r, 2] * x2)
        for j in range(3):
            R_cog[r, j] = R[r, 0] * R_des[j, 0] + R[r, 1] * R_des[j, 1] + R[r, 2] * R_des[j, 2]
        omega[r] = R_des[r, 0] * w[0] + R_des[r, 1] * w[1] + R_des[r, 2] * w[2]


@njit(cache=True)
def _same_bits(a, b):
    """a and b are the same float64 (NaN never is: it recomputes; +0 and -0 differ)."""
    return a == b and (a != 0.0 or math.copysign(1.0, a) == math.copysign(1.0, b))


@njit(cache=True)
def snapshot_update(q_in, phi_in, theta_in, R_in, last, last_valid, link_length, joint_offset, link_mass, link_com,
                    link_inertia, joint_mass, joint_com, joint_inertia, extra_link, extra_mass, extra_com,
                    extra_inertia, gimbal, roll_inertia, pitch_inertia, total_mass, q, phi, theta, R_des,
                    link_R, link_o, joint_R, joint_o, rotor_p, rotor_u, roll_c, pitch_c,
                    link_R_cog, rotor_p_cog, rotor_u_cog, Q, Qt, inertia_cog, cog, s_fixed):
    """RobotModel.update in one call: the inputs into the model's q, phi, theta, R_des, then model_snapshot,
    unless they are bit for bit those of the last snapshot (last = [q, phi, theta, R_des row-major], valid when
    last_valid[0]): then the snapshot is already theirs (a hover's quantised servo readings repeat on about a third of
    the ticks). Returns -1 (nothing done) when a shape differs from the model's (the caller's numpy path then
    broadcasts or raises as before), 0 when the snapshot was current, 1 when it was recomputed."""
    nq, nl = q.shape[0], phi.shape[0]
    if q_in.shape[0] != nq or phi_in.shape[0] != nl or theta_in.shape[0] != nl:
        return -1
    same = last_valid[0]
    k = 0
    for i in range(nq):
        x = q_in[i]
        same = same and _same_bits(x, last[k])
        q[i] = x
        last[k] = x
        k += 1
    for i in range(nl):
        x = phi_in[i]
        same = same and _same_bits(x, last[k])
        phi[i] = x
        last[k] = x
        k += 1
    for i in range(nl):
        x = theta_in[i]
        same = same and _same_bits(x, last[k])
        theta[i] = x
        last[k] = x
        k += 1
    for r in range(3):
        for c in range(3):
            x = R_in[r, c]
            same = same and _same_bits(x, last[k])
            R_des[r, c] = x
            last[k] = x
            k += 1
    if same:
        return 0
    model_snapshot(link_length, joint_offset, link_mass, link_com, link_inertia, joint_mass, joint_com,
                   joint_inertia, extra_link, extra_mass, extra_com, extra_inertia, gimbal, roll_inertia,
                   pitch_inertia, total_mass, q, phi, theta, R_des, link_R, link_o, joint_R, joint_o, rotor_p, rotor_u,
                   roll_c, pitch_c, link_R_cog, rotor_p_cog, rotor_u_cog, Q, Qt, inertia_cog, cog, s_fixed)
    last_valid[0] = True
    return 1


# snapshot_update_packed: the description's float arrays in one buffer (const), the snapshot's inputs and results in
# another (buf); `layout` holds, per array, its start in its buffer and its shape (LAYOUT_W ints a row, rows in
# CONST_ARRAYS order, then BUF_ARRAYS order)
CONST_ARRAYS = ("link_length", "joint_offset", "link_mass", "link_com", "link_inertia", "joint_mass", "joint_com",
                "joint_inertia", "extra_mass", "extra_com", "extra_inertia", "gimbal", "roll_inertia",
                "pitch_inertia")
BUF_ARRAYS = ("q", "phi", "theta", "R_des", "link_R_root", "link_o_root", "joint_R_root", "joint_o_root",
              "rotor_p_root", "rotor_u_root", "roll_c_root", "pitch_c_root", "link_R", "rotor_p", "rotor_u", "Q",
              "Qt", "inertia", "cog_root", "s_fixed", "_last_in")
LAYOUT_W = 4   # start, first dimension, second (0: 1-d), third (0: 1-d or 2-d)


@njit(cache=True)
def _v1(b, lay, i):
    s = lay[i, 0]
    return b[s:s + lay[i, 1]]


@njit(cache=True)
def _v2(b, lay, i):
    s, d0, d1 = lay[i, 0], lay[i, 1], lay[i, 2]
    return b[s:s + d0 * d1].reshape((d0, d1))


@njit(cache=True)
def _v3(b, lay, i):
    s, d0, d1, d2 = lay[i, 0], lay[i, 1], lay[i, 2], lay[i, 3]
    return b[s:s + d0 * d1 * d2].reshape((d0, d1, d2))


@njit(cache=True)
def snapshot_update_packed(q_in, phi_in, theta_in, R_in, last_valid, const, extra_link, total_mass, buf, layout):
    """snapshot_update with its 36 array arguments as views of two buffers (RobotModel's arrays are the same views):
    11 array arguments instead of 42 (each costs the call ~0.2 us); the same kernel on the same arrays, so the
    same bits."""
    c = 14   # the rows of BUF_ARRAYS in layout
    return snapshot_update(
        q_in, phi_in, theta_in, R_in, _v1(buf, layout, c + 20), last_valid,
        _v1(const, layout, 0), _v1(const, layout, 1), _v1(const, layout, 2), _v2(const, layout, 3),
        _v3(const, layout, 4), _v1(const, layout, 5), _v2(const, layout, 6), _v3(const, layout, 7), extra_link,
        _v1(const, layout, 8), _v2(const, layout, 9), _v3(const, layout, 10), _v2(const, layout, 11),
        _v3(const, layout, 12), _v3(const, layout, 13), total_mass,
        _v1(buf, layout, c), _v1(buf, layout, c + 1), _v1(buf, layout, c + 2), _v2(buf, layout, c + 3),
        _v3(buf, layout, c + 4), _v2(buf, layout, c + 5), _v3(buf, layout, c + 6), _v2(buf, layout, c + 7),
        _v2(buf, layout, c + 8), _v2(buf, layout, c + 9), _v2(buf, layout, c + 10), _v2(buf, layout, c + 11),
        _v3(buf, layout, c + 12), _v2(buf, layout, c + 13), _v2(buf, layout, c + 14), _v2(buf, layout, c + 15),
        _v2(buf, layout, c + 16), _v2(buf, layout, c + 17), _v1(buf, layout, c + 18), _v1(buf, layout, c + 19))


@njit(cache=True)
def cog_state_still(root_p, root_v, R_world_root, omega_root, cog_root, R_des, joint_rates, out):
    """Controller.cog_state's common tick in one call: cog_state_into with the joints taken as still, into out
    ([p, v, R_{W,CoG} row-major, omega], 18 values), and whether the joints move (the largest |q_dot| above
    5e-3 rad/s, Python's max(map(abs, rates)) taken in its order: a NaN counts only in the first place; no rates,
    none). When they move the caller adds the CoG's own motion and recomputes."""
    cog_state_into(root_p, root_v, R_world_root, omega_root, cog_root, R_des, out[0:3], out[3:6],
                   out[6:15].reshape((3, 3)), out[15:18])
    n = joint_rates.shape[0]
    if n == 0:
        return False
    m = abs(joint_rates[0])
    for i in range(1, n):
        x = abs(joint_rates[i])
        if x > m:
            m = x
    return m > 5e-3
