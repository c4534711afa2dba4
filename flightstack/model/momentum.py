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

from .arrays import G_PITCH_MASS, G_ROLL_MASS
from .jacobians import joint_axes


def segment_inertias(model) -> list[tuple[float, np.ndarray, np.ndarray, int, int | None]]:
    """Every mass segment of the snapshot as (mass, CoM [root], inertia about its CoM [root, 3x3], link,
    inter_joint index or None): an inter-joint j turns with the pitch of joint j, not with its yaw."""
    a = model.arrays
    out = []
    for i in range(model.n):
        R = model.link_R_root[i]
        out.append((a.link_mass[i], model.link_o_root[i] + R @ a.link_com[i], R @ a.link_inertia[i] @ R.T, i, None))
        out.append((a.gimbal[i, G_ROLL_MASS], model.roll_c_root[i], R @ a.roll_inertia[i] @ R.T, i, None))
        out.append((a.gimbal[i, G_PITCH_MASS], model.pitch_c_root[i], R @ a.pitch_inertia[i] @ R.T, i, None))
    for j in range(model.n - 1):
        R = model.joint_R_root[j]
        out.append((a.joint_mass[j], model.joint_o_root[j] + R @ a.joint_com[j], R @ a.joint_inertia[j] @ R.T,
                    j + 1, j))
    for k in range(a.extra_mass.shape[0]):
        li = int(a.extra_link[k]) % model.n
        R = model.link_R_root[li]
        out.append((a.extra_mass[k], model.link_o_root[li] + R @ a.extra_com[k], R @ a.extra_inertia[k] @ R.T,
                    li, None))
    return out


def joint_momentum_matrix(model) -> np.ndarray:
    """A(q) (3 x 2(N-1)): the angular momentum about the CoG of the joint motion, h = A q_dot, root held still
    (root coordinates). Column of joint axis u through point o, for a segment it moves:
    m (p - c) x (u x (p - o)) + I u."""
    axes, points = joint_axes(model)
    nj = axes.shape[0]
    A = np.zeros((3, nj))
    c = model.cog_root
    for mass, p, inertia, link, inter in segment_inertias(model):
        r = p - c
        for k in range(nj):
            j, is_yaw = divmod(k, 2)
            moves = (j < link) if inter is None else (j < inter or (j == inter and not is_yaw))
            if moves:
                u = axes[k]
                A[:, k] += mass * np.cross(r, np.cross(u, p - points[k])) + inertia @ u
    return A


def joint_angular_momentum(model, q_dot) -> np.ndarray:
    """h = A(q) q_dot (root coordinates, about the CoG)."""
    return joint_momentum_matrix(model) @ np.asarray(q_dot, float)


def joint_reaction_torque(model, shifted, q_dot, q_ddot, step: float = 1e-3) -> np.ndarray:
    """dh/dt = A(q) q_ddot + (dA/dt) q_dot (root coordinates): the torque about the CoG that holds the root link
    still while the joints follow (q_dot, q_ddot). dA/dt q_dot is the directional derivative of A along q_dot, by a
    forward difference on `shifted`, a second RobotModel of the same description that this call updates to
    q + step q_dot (same gimbal angles)."""
    qd = np.asarray(q_dot, float)
    A = joint_momentum_matrix(model)
    tau = A @ np.asarray(q_ddot, float)
    speed = float(np.max(np.abs(qd))) if qd.size else 0.0
    if speed > 0.0:
        h = step / speed                       # the largest joint moves by `step` rad
        shifted.update(model.q + h * qd, model.phi, model.theta, model.R_des)
        tau += (joint_momentum_matrix(shifted) - A) @ qd / h
    return tau
