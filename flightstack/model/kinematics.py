"""Forward kinematics, CoG, inertia and the wrench matrices of the multilinked model (numba kernels).

Frames (paper Fig. 3): {L_1} is the root. Joint i: pitch (y) at x = length_i of {L_i}, then offset_i further along
the rotated x the yaw (z), giving {L_i+1}. Gimbal i: roll phi_i about {L_i} x at the gimbal position ({G_i}), then
the pitch axis at pitch_offset along the rolled z, pitch theta_i about its y, giving {F_i}; thrust along +z of {F_i}.

The CoG frame {CoG} sits at the whole-body centre of gravity with orientation R_{CoG,L1} = R_des, the pose's desired
body attitude (R_{W,CoG} = R_{W,L1} R_des^T), so the controller regulates a level {CoG} for any pose (as the lab's
stack does). All kernels work in root coordinates and rotate the results into {CoG} once.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .arrays import G_PITCH_MASS, G_PITCH_OFF, G_ROLL_MASS


@njit(cache=True)
def _mat3(a00, a01, a02, a10, a11, a12, a20, a21, a22):
    # element-wise fill: np.array of nested lists is slow in numba
    R = np.empty((3, 3))
    R[0, 0], R[0, 1], R[0, 2] = a00, a01, a02
    R[1, 0], R[1, 1], R[1, 2] = a10, a11, a12
    R[2, 0], R[2, 1], R[2, 2] = a20, a21, a22
    return R


@njit(cache=True)
def vec3(x, y, z):
    v = np.empty(3)
    v[0], v[1], v[2] = x, y, z
    return v


@njit(cache=True)
def rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return _mat3(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)


@njit(cache=True)
def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return _mat3(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)


@njit(cache=True)
def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return _mat3(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)


@njit(cache=True)
def drot_x(a):
    """d rot_x / d a."""
    c, s = np.cos(a), np.sin(a)
    return _mat3(0.0, 0.0, 0.0, 0.0, -s, -c, 0.0, c, -s)


@njit(cache=True)
def drot_y(a):
    c, s = np.cos(a), np.sin(a)
    return _mat3(-s, 0.0, c, 0.0, 0.0, 0.0, -c, 0.0, -s)


@njit(cache=True)
def mm(A, B):
    """3x3 product by hand: numba's @ dispatches to BLAS, whose call overhead dwarfs a 3x3 product."""
    C = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            C[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]
    return C


@njit(cache=True)
def mv(A, v):
    """3x3 matrix times 3-vector by hand."""
    return vec3(A[0, 0] * v[0] + A[0, 1] * v[1] + A[0, 2] * v[2],
                A[1, 0] * v[0] + A[1, 1] * v[1] + A[1, 2] * v[2],
                A[2, 0] * v[0] + A[2, 1] * v[1] + A[2, 2] * v[2])


@njit(cache=True)
def mtv(A, v):
    """A^T v by hand."""
    return vec3(A[0, 0] * v[0] + A[1, 0] * v[1] + A[2, 0] * v[2],
                A[0, 1] * v[0] + A[1, 1] * v[1] + A[2, 1] * v[2],
                A[0, 2] * v[0] + A[1, 2] * v[1] + A[2, 2] * v[2])


@njit(cache=True)
def col(A, j):
    return vec3(A[0, j], A[1, j], A[2, j])


@njit(cache=True)
def cross3(a, b):
    return vec3(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True)
def link_frames(link_length, joint_offset, q, link_R, link_o, joint_R, joint_o):
    """Root-frame rotation/origin of every link frame {L_i} and inter-joint frame (after the pitch hinge).

    q = [q1_pitch, q1_yaw, q2_pitch, ...]. Writes link_R[N,3,3], link_o[N,3], joint_R[N-1,3,3], joint_o[N-1,3];
    joint_o[i] is the pitch axis point of joint i (the yaw axis point is joint_o + joint_R[:,0] * offset)."""
    n = link_length.shape[0]
    link_R[0] = np.eye(3)
    link_o[0] = 0.0
    for i in range(n - 1):
        Rp = mm(link_R[i], rot_y(q[2 * i]))
        pj = link_o[i] + link_R[i][:, 0] * link_length[i]
        joint_R[i] = Rp
        joint_o[i] = pj
        link_R[i + 1] = mm(Rp, rot_z(q[2 * i + 1]))
        link_o[i + 1] = pj + Rp[:, 0] * joint_offset[i]


@njit(cache=True)
def fixed_mass_moment(link_R, link_o, joint_R, joint_o, link_mass, link_com, joint_mass, joint_com,
                      extra_link, extra_mass, extra_com):
    """First mass moment sum(m p) of every segment that does not move with the gimbals (root coordinates)."""
    s = np.zeros(3)
    for i in range(link_mass.shape[0]):
        s += link_mass[i] * (link_o[i] + mv(link_R[i], link_com[i]))
    for i in range(joint_mass.shape[0]):
        s += joint_mass[i] * (joint_o[i] + mv(joint_R[i], joint_com[i]))
    for k in range(extra_mass.shape[0]):
        li = extra_link[k]
        s += extra_mass[k] * (link_o[li] + mv(link_R[li], extra_com[k]))
    return s


@njit(cache=True)
def gimbal_points(link_R, link_o, gimbal, phi, theta, rotor_p, rotor_u, roll_c, pitch_c):
    """Rotor positions p_{F_i}, thrust directions u_i (eq 1), and gimbal module CoMs, in root coordinates.

    Scalar code on purpose (it runs in every allocation iteration): R_G = R_L R_x(phi) and R_F = R_G R_y(theta)
    are formed column by column without temporaries."""
    n = link_R.shape[0]
    for i in range(n):
        R = link_R[i]
        cp, sp = np.cos(phi[i]), np.sin(phi[i])
        ct, st = np.cos(theta[i]), np.sin(theta[i])
        d = gimbal[i, G_PITCH_OFF]
        for r in range(3):
            g0 = R[r, 0]                               # R_G column x (unchanged by the roll)
            g1 = cp * R[r, 1] + sp * R[r, 2]           # R_G column y
            g2 = -sp * R[r, 1] + cp * R[r, 2]          # R_G column z
            f0 = ct * g0 - st * g2                     # R_F column x
            f2 = st * g0 + ct * g2                     # R_F column z (thrust)
            gpt = link_o[i, r] + R[r, 0] * gimbal[i, 0] + R[r, 1] * gimbal[i, 1] + R[r, 2] * gimbal[i, 2]
            pf = gpt + g2 * d
            rotor_p[i, r] = pf
            rotor_u[i, r] = f2
            roll_c[i, r] = gpt + g0 * gimbal[i, 5] + g1 * gimbal[i, 6] + g2 * gimbal[i, 7]
            pitch_c[i, r] = pf + f0 * gimbal[i, 9] + g1 * gimbal[i, 10] + f2 * gimbal[i, 11]


@njit(cache=True)
def cog_root(s_fixed, total_mass, gimbal, roll_c, pitch_c):
    """Whole-body CoG in root coordinates."""
    s = s_fixed.copy()
    for i in range(gimbal.shape[0]):
        s += gimbal[i, G_ROLL_MASS] * roll_c[i] + gimbal[i, G_PITCH_MASS] * pitch_c[i]
    return s / total_mass


@njit(cache=True)
def _add_segment_inertia(acc, m, R, inertia, p, c):
    d = p - c
    RI = mm(R, inertia)
    dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    for i in range(3):
        for j in range(3):
            acc[i, j] += RI[i, 0] * R[j, 0] + RI[i, 1] * R[j, 1] + RI[i, 2] * R[j, 2] - m * d[i] * d[j]
        acc[i, i] += m * dd


@njit(cache=True)
def inertia_about_cog(link_R, link_o, joint_R, joint_o, arrays_link_mass, link_com, link_inertia, joint_mass,
                      joint_com, joint_inertia, extra_link, extra_mass, extra_com, extra_inertia, gimbal, roll_inertia,
                      pitch_inertia, phi, theta, roll_c, pitch_c, cog):
    """Composite inertia of all segments about the CoG, root coordinates (eq 127 of the paper's appendix)."""
    acc = np.zeros((3, 3))
    for i in range(arrays_link_mass.shape[0]):
        _add_segment_inertia(acc, arrays_link_mass[i], link_R[i], link_inertia[i],
                             link_o[i] + mv(link_R[i], link_com[i]), cog)
        RG = mm(link_R[i], rot_x(phi[i]))
        _add_segment_inertia(acc, gimbal[i, G_ROLL_MASS], RG, roll_inertia[i], roll_c[i], cog)
        _add_segment_inertia(acc, gimbal[i, G_PITCH_MASS], mm(RG, rot_y(theta[i])), pitch_inertia[i], pitch_c[i], cog)
    for i in range(joint_mass.shape[0]):
        _add_segment_inertia(acc, joint_mass[i], joint_R[i], joint_inertia[i],
                             joint_o[i] + mv(joint_R[i], joint_com[i]), cog)
    for k in range(extra_mass.shape[0]):
        li = extra_link[k]
        _add_segment_inertia(acc, extra_mass[k], link_R[li], extra_inertia[k],
                             link_o[li] + mv(link_R[li], extra_com[k]), cog)
    return acc


@njit(cache=True)
def wrench_matrix(R_des, rotor_p, rotor_u, cog, Q):
    """Q of eqs 3-4 in {CoG}: column i = [u_i; p_{F_i} x u_i], p relative to the CoG."""
    n = rotor_p.shape[0]
    for i in range(n):
        u = mv(R_des, rotor_u[i])
        p = mv(R_des, rotor_p[i] - cog)
        v = cross3(p, u)
        for r in range(3):
            Q[r, i] = u[r]
            Q[3 + r, i] = v[r]


@njit(cache=True)
def vectored_force_matrix(R_des, link_R, rotor_p, cog, Qt):
    """Q~ of eqs 48-49: block i = [E; [p_{F_i} x]] R_{CoG,L_i} (6 x 3N), maps link-frame forces to the CoG wrench."""
    n = rotor_p.shape[0]
    for i in range(n):
        Rc = mm(R_des, link_R[i])
        p = mv(R_des, rotor_p[i] - cog)
        for c in range(3):
            col = Rc[:, c]
            v = cross3(p, col)
            for r in range(3):
                Qt[r, 3 * i + c] = col[r]
                Qt[3 + r, 3 * i + c] = v[r]


@njit(cache=True)
def roll_fixed_force_matrix(R_des, link_R, rotor_p, cog, phi, Qt2):
    """Q~' of eq 69: block i = [E; [p x]] R_{CoG,L_i} R_x(phi_i) [[1,0],[0,0],[0,1]] (6 x 2N)."""
    n = rotor_p.shape[0]
    for i in range(n):
        RG = mm(mm(R_des, link_R[i]), rot_x(phi[i]))
        p = mv(R_des, rotor_p[i] - cog)
        for k in range(2):
            col = RG[:, 0] if k == 0 else RG[:, 2]
            v = cross3(p, col)
            for r in range(3):
                Qt2[r, 2 * i + k] = col[r]
                Qt2[3 + r, 2 * i + k] = v[r]


@njit(cache=True)
def wrench_gimbal_derivatives(R_des, link_R, gimbal, phi, theta, lam, rotor_p, rotor_u, cog, total_mass,
                              dW_dphi, dW_dtheta):
    """d(Q(theta, phi) lambda)/d phi_i and /d theta_i (6 x N each), including the CoG shift that rotating a gimbal
    causes (the p of every rotor is measured from the CoG): the partial derivatives of eqs 58-59.

    Also returns dc_dphi, dc_dtheta (3 x N, CoG displacement in {CoG}) for external-wrench terms (eq 29).
    Scalar code without temporaries (it runs in every allocation iteration); root coordinates first, then {CoG}."""
    n = rotor_p.shape[0]
    f = np.zeros(3)
    for i in range(n):
        for r in range(3):
            f[r] += lam[i] * (R_des[r, 0] * rotor_u[i, 0] + R_des[r, 1] * rotor_u[i, 1] + R_des[r, 2] * rotor_u[i, 2])
    dc_dphi = np.zeros((3, n))
    dc_dtheta = np.zeros((3, n))
    a = np.empty((7, 3))     # per rotor, root coordinates: dp/dphi, du/dphi, du/dtheta, dc/dphi, dc/dtheta, p-c, u
    b = np.empty((7, 3))     # the same in {CoG}
    for i in range(n):
        R = link_R[i]
        cp, sp = np.cos(phi[i]), np.sin(phi[i])
        ct, st = np.cos(theta[i]), np.sin(theta[i])
        d = gimbal[i, G_PITCH_OFF]
        m_r, m_p = gimbal[i, G_ROLL_MASS] / total_mass, gimbal[i, G_PITCH_MASS] / total_mass
        cr1, cr2 = gimbal[i, 6], gimbal[i, 7]                     # roll module CoM (y, z) in {G_i}
        pcx, pcy, pcz = gimbal[i, 9], gimbal[i, 10], gimbal[i, 11]  # pitch module CoM in {F_i}
        for r in range(3):
            g0 = R[r, 0]
            g2 = -sp * R[r, 1] + cp * R[r, 2]
            dg1 = -sp * R[r, 1] + cp * R[r, 2]        # d(R_G col y)/dphi
            dg2 = -cp * R[r, 1] - sp * R[r, 2]        # d(R_G col z)/dphi
            a[0, r] = dg2 * d                                           # dp_F/dphi
            a[1, r] = ct * dg2                                          # du/dphi = dR_G (s_t, 0, c_t)
            a[2, r] = ct * g0 - st * g2                                 # du/dtheta = R_G (c_t, 0, -s_t)
            # pitch module CoM c_p in {F}: R_F c = (c_t g0 - s_t g2) c_x + g1 c_y + (s_t g0 + c_t g2) c_z
            dpc_dphi = dg2 * d + (-st * dg2) * pcx + dg1 * pcy + (ct * dg2) * pcz
            dpc_dth = (-st * g0 - ct * g2) * pcx + (ct * g0 - st * g2) * pcz
            a[3, r] = m_r * (dg1 * cr1 + dg2 * cr2) + m_p * dpc_dphi  # dc/dphi
            a[4, r] = m_p * dpc_dth                                     # dc/dtheta
            a[5, r] = rotor_p[i, r] - cog[r]
            a[6, r] = rotor_u[i, r]
        for k in range(7):
            for r in range(3):
                b[k, r] = R_des[r, 0] * a[k, 0] + R_des[r, 1] * a[k, 1] + R_des[r, 2] * a[k, 2]
        li = lam[i]
        for r in range(3):
            dc_dphi[r, i] = b[3, r]
            dc_dtheta[r, i] = b[4, r]
            dW_dphi[r, i] = li * b[1, r]
            dW_dtheta[r, i] = li * b[2, r]
        # torque rows: lam (dp x u + p x du) - dc x f
        for r in range(3):
            r1, r2 = (r + 1) % 3, (r + 2) % 3
            dW_dphi[3 + r, i] = (li * (b[0, r1] * b[6, r2] - b[0, r2] * b[6, r1] + b[5, r1] * b[1, r2]
                                       - b[5, r2] * b[1, r1]) - (b[3, r1] * f[r2] - b[3, r2] * f[r1]))
            dW_dtheta[3 + r, i] = (li * (b[5, r1] * b[2, r2] - b[5, r2] * b[2, r1])
                                   - (b[4, r1] * f[r2] - b[4, r2] * f[r1]))
    return dc_dphi, dc_dtheta


@njit(cache=True)
def model_snapshot(link_length, joint_offset, link_mass, link_com, link_inertia, joint_mass, joint_com,
                   joint_inertia, extra_link, extra_mass, extra_com, extra_inertia, gimbal, roll_inertia,
                   pitch_inertia, total_mass, q, phi, theta, R_des,
                   link_R, link_o, joint_R, joint_o, rotor_p, rotor_u, roll_c, pitch_c,
                   link_R_cog, rotor_p_cog, rotor_u_cog, Q, Qt, inertia_cog, cog, s_fixed):
    """The whole per-tick model update in one call: frames, CoG, inertia about the CoG, and (in {CoG}) the link
    rotations, rotor positions/directions, Q (eq 4) and Q~ (eq 48). Root-coordinate results go to the first
    buffers, {CoG} results to the *_cog ones; cog and s_fixed (3-vectors) are written in place."""
    link_frames(link_length, joint_offset, q, link_R, link_o, joint_R, joint_o)
    s_fixed[:] = fixed_mass_moment(link_R, link_o, joint_R, joint_o, link_mass, link_com, joint_mass, joint_com,
                                   extra_link, extra_mass, extra_com)
    gimbal_points(link_R, link_o, gimbal, phi, theta, rotor_p, rotor_u, roll_c, pitch_c)
    cog[:] = cog_root(s_fixed, total_mass, gimbal, roll_c, pitch_c)
    inertia_root = inertia_about_cog(link_R, link_o, joint_R, joint_o, link_mass, link_com, link_inertia, joint_mass,
                                     joint_com, joint_inertia, extra_link, extra_mass, extra_com, extra_inertia,
                                     gimbal, roll_inertia, pitch_inertia, phi, theta, roll_c, pitch_c, cog)
    inertia_cog[:, :] = mm(mm(R_des, inertia_root), R_des.T.copy())
    for i in range(link_R.shape[0]):
        link_R_cog[i] = mm(R_des, link_R[i])
        rotor_p_cog[i] = mv(R_des, rotor_p[i] - cog)
        rotor_u_cog[i] = mv(R_des, rotor_u[i])
    wrench_matrix(R_des, rotor_p, rotor_u, cog, Q)
    vectored_force_matrix(R_des, link_R, rotor_p, cog, Qt)


@njit(cache=True)
def cog_state_from_root(root_p, root_v, R_world_root, omega_root, cog_root, R_des):
    """CoG position/velocity (world), R_{W,CoG} = R_{W,L1} R_des^T and the {CoG} rate from the root link state, joints
    quasi-static (eqs 19-20): r = r_L1 + R c, v = v_L1 + R (omega x c)."""
    p = root_p + mv(R_world_root, cog_root)
    v = root_v + mv(R_world_root, cross3(omega_root, cog_root))
    return p, v, mm(R_world_root, R_des.T.copy()), mv(R_des, omega_root)
