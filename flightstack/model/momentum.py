"""Angular momentum of the joint motion and the torque its change needs (the internal-motion reaction).

The quasi-static model (eqs 19-21) treats the multilinked robot as one rigid body at every tick. While the joints
move, the links also carry angular momentum of their own motion relative to the root link. About the CoG, with the
root link held still (the attitude the controller keeps), that momentum is

    h = sum_k [ m_k (p_k - c) x dp_k/dt + I_k omega_k ] = A(q) q_dot,

over the mass segments k (link rods, gimbal modules, inter-joints, fixed extras), p_k their CoMs, c the CoG, I_k
their inertias about their own CoMs and omega_k their angular velocities, all relative to the root link (the
centroidal momentum matrix of the joints, angular rows; Orin & Goswami 2008). Euler's law about the CoG,
dL/dt = tau_ext, then says that holding the root still takes the external torque dh/dt = A q_ddot + (dA/dt) q_dot
from the rotors; without it the root turns against the links (a transform of the quad needs up to 0.4 Nm roll and
0.7 Nm yaw, tools/ analysis in the cogxf report). The gimbal angles are held: their modules ride on their link
(their own rotation about their axes carries ~1e-3 of the links' momentum).

Root coordinates throughout (rotate by R_des into {CoG}); joint vector q = [q1_pitch, q1_yaw, q2_pitch, ...].
"""
from __future__ import annotations

import numpy as np
from numba import njit

from .arrays import G_PITCH_MASS, G_ROLL_MASS
from .jacobians import joint_axes


def segment_arrays(model):
    """Every mass segment of the snapshot as arrays: mass [K], CoM [K,3] (root), inertia about its CoM [K,3,3]
    (root), rotation [K,3,3] (root), link [K], inter-joint index [K] (-1: none; an inter-joint j turns with the
    pitch of joint j, not with its yaw). Order: per link its rod, roll module, pitch module; the inter-joints;
    the fixed extras."""
    a = model.arrays
    n = model.n
    ne = a.extra_mass.shape[0]
    extra_link = (a.extra_link.astype(int) % n) if ne else np.zeros(0, int)
    R_link = model.link_R_root
    R = np.concatenate([np.repeat(R_link, 3, axis=0), model.joint_R_root, R_link[extra_link]])
    local = np.concatenate([np.stack([a.link_inertia, a.roll_inertia, a.pitch_inertia], axis=1).reshape(-1, 3, 3),
                            a.joint_inertia[:n - 1], a.extra_inertia[:ne]])
    inertia = np.einsum("kab,kbc,kdc->kad", R, local, R)
    rod = model.link_o_root + np.einsum("kab,kb->ka", R_link, a.link_com)
    com = np.concatenate([np.stack([rod, model.roll_c_root, model.pitch_c_root], axis=1).reshape(-1, 3),
                          model.joint_o_root + np.einsum("kab,kb->ka", model.joint_R_root, a.joint_com[:n - 1]),
                          model.link_o_root[extra_link] + np.einsum("kab,kb->ka", R_link[extra_link],
                                                                    a.extra_com[:ne])])
    mass = np.concatenate([np.stack([a.link_mass, a.gimbal[:, G_ROLL_MASS], a.gimbal[:, G_PITCH_MASS]],
                                    axis=1).reshape(-1), a.joint_mass[:n - 1], a.extra_mass[:ne]])
    link = np.concatenate([np.repeat(np.arange(n), 3), np.arange(1, n), extra_link])
    inter = np.concatenate([np.full(3 * n, -1), np.arange(n - 1), np.full(ne, -1)])
    return mass, com, inertia, R, link, inter


def segment_inertias(model) -> list[tuple[float, np.ndarray, np.ndarray, int, int | None]]:
    """`segment_arrays` as a list of (mass, CoM, inertia, link, inter_joint index or None)."""
    mass, com, inertia, _, link, inter = segment_arrays(model)
    return [(float(mass[k]), com[k], inertia[k], int(link[k]), None if inter[k] < 0 else int(inter[k]))
            for k in range(mass.size)]


def moved_by_joints(link, inter, n_joint_axes: int) -> np.ndarray:
    """[K, Nj] 1 where joint axis j (pitch, yaw of each joint) moves segment k relative to the root."""
    j = np.arange(n_joint_axes) // 2
    yaw = (np.arange(n_joint_axes) % 2) == 1
    own = np.where(inter < 0, link, inter)[:, None]
    return np.where(inter[:, None] < 0, j[None, :] < own, (j[None, :] < own) | ((j[None, :] == own) & ~yaw[None, :]))


def joint_momentum_matrix_numpy(model) -> np.ndarray:
    """A(q) (3 x 2(N-1)): the angular momentum about the CoG of the joint motion, h = A q_dot, root held still
    (root coordinates). Column of joint axis u through point o, for a segment it moves:
    m (p - c) x (u x (p - o)) + I u. Plain numpy over `segment_arrays` (the oracle of the compiled kernel)."""
    axes, points = joint_axes(model)
    mass, p, inertia, _, link, inter = segment_arrays(model)
    mask = moved_by_joints(link, inter, axes.shape[0])
    v = np.cross(axes[None, :, :], p[:, None, :] - points[None, :, :])              # [K, Nj, 3]
    orbit = mass[:, None, None] * np.cross((p - model.cog_root)[:, None, :], v)
    spin = np.einsum("kab,jb->kja", inertia, axes)
    return np.einsum("kj,kja->aj", mask, orbit + spin)


@njit(cache=True)
def _add_segment(A, mass, p, R, inertia_local, owner, inter, joint_R, joint_o, joint_offset, cog):
    """Add one segment's columns m (p - c) x (u x (p - o)) + R I R^T u for every joint axis that moves it."""
    I = R @ inertia_local @ R.T
    r = p - cog
    for k in range(A.shape[1]):
        j, yaw = k // 2, k % 2
        if inter < 0:
            moves = j < owner
        else:
            moves = j < inter or (j == inter and yaw == 0)
        if not moves:
            continue
        Rj = joint_R[j]
        if yaw == 0:
            u = Rj[:, 1].copy()
            o = joint_o[j].copy()
        else:
            u = Rj[:, 2].copy()
            o = joint_o[j] + Rj[:, 0] * joint_offset[j]
        d = p - o
        v0, v1, v2 = u[1] * d[2] - u[2] * d[1], u[2] * d[0] - u[0] * d[2], u[0] * d[1] - u[1] * d[0]
        A[0, k] += mass * (r[1] * v2 - r[2] * v1) + I[0, 0] * u[0] + I[0, 1] * u[1] + I[0, 2] * u[2]
        A[1, k] += mass * (r[2] * v0 - r[0] * v2) + I[1, 0] * u[0] + I[1, 1] * u[1] + I[1, 2] * u[2]
        A[2, k] += mass * (r[0] * v1 - r[1] * v0) + I[2, 0] * u[0] + I[2, 1] * u[1] + I[2, 2] * u[2]


@njit(cache=True)
def momentum_matrix_kernel(link_R, link_o, joint_R, joint_o, roll_c, pitch_c, link_mass, link_com, link_inertia,
                           roll_mass, roll_inertia, pitch_mass, pitch_inertia, joint_mass, joint_com, joint_inertia,
                           joint_offset, extra_link, extra_mass, extra_com, extra_inertia, cog, A):
    """A(q) into A (3 x 2(N-1)), the segments of `segment_arrays` (gimbal modules with their link's rotation)."""
    A[:, :] = 0.0
    n = link_R.shape[0]
    for i in range(n):
        R = link_R[i]
        _add_segment(A, link_mass[i], link_o[i] + R @ link_com[i], R, link_inertia[i], i, -1, joint_R, joint_o,
                     joint_offset, cog)
        _add_segment(A, roll_mass[i], roll_c[i], R, roll_inertia[i], i, -1, joint_R, joint_o, joint_offset, cog)
        _add_segment(A, pitch_mass[i], pitch_c[i], R, pitch_inertia[i], i, -1, joint_R, joint_o, joint_offset, cog)
    for j in range(n - 1):
        R = joint_R[j]
        _add_segment(A, joint_mass[j], joint_o[j] + R @ joint_com[j], R, joint_inertia[j], j + 1, j, joint_R,
                     joint_o, joint_offset, cog)
    for k in range(extra_mass.shape[0]):
        li = extra_link[k] % n
        R = link_R[li]
        _add_segment(A, extra_mass[k], link_o[li] + R @ extra_com[k], R, extra_inertia[k], li, -1, joint_R,
                     joint_o, joint_offset, cog)


def joint_momentum_matrix(model) -> np.ndarray:
    """A(q) (3 x 2(N-1)): the angular momentum about the CoG of the joint motion, h = A q_dot, root held still
    (root coordinates); the compiled kernel of `joint_momentum_matrix_numpy`."""
    a = model.arrays
    n = model.n
    A = np.zeros((3, 2 * (n - 1)))
    if n < 2:
        return A
    momentum_matrix_kernel(model.link_R_root, model.link_o_root, model.joint_R_root, model.joint_o_root,
                           model.roll_c_root, model.pitch_c_root, a.link_mass, a.link_com, a.link_inertia,
                           np.ascontiguousarray(a.gimbal[:, G_ROLL_MASS]), a.roll_inertia,
                           np.ascontiguousarray(a.gimbal[:, G_PITCH_MASS]), a.pitch_inertia, a.joint_mass,
                           a.joint_com, a.joint_inertia, a.joint_offset, a.extra_link.astype(np.int64),
                           a.extra_mass, a.extra_com.reshape(-1, 3), a.extra_inertia.reshape(-1, 3, 3),
                           model.cog_root, A)
    return A


def joint_angular_momentum(model, q_dot) -> np.ndarray:
    """h = A(q) q_dot (root coordinates, about the CoG)."""
    return joint_momentum_matrix(model) @ np.asarray(q_dot, float)


def joint_reaction_torque(model, shifted, q_dot, q_ddot, step: float = 1e-3, A=None) -> np.ndarray:
    """dh/dt = A(q) q_ddot + (dA/dt) q_dot (root coordinates): the torque about the CoG that holds the root link
    still while the joints follow (q_dot, q_ddot). dA/dt q_dot is the directional derivative of A along q_dot, by a
    forward difference on `shifted`, a second RobotModel of the same description that this call updates to
    q + step q_dot (same gimbal angles). A: joint_momentum_matrix(model) if the caller has it."""
    qd = np.asarray(q_dot, float)
    A = joint_momentum_matrix(model) if A is None else A
    tau = A @ np.asarray(q_ddot, float)
    speed = float(np.max(np.abs(qd))) if qd.size else 0.0
    if speed > 0.0:
        h = step / speed                       # the largest joint moves by `step` rad
        shifted.update(model.q + h * qd, model.phi, model.theta, model.R_des)
        tau += (joint_momentum_matrix(shifted) - A) @ qd / h
    return tau
