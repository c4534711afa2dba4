"""Statics of the multilinked model for grasping and the closed-form internal-wrench plan (paper eqs 90-97).

Coordinates: everything is computed in root {L_1} coordinates with positions measured from the CoG. Eqs 70-71
(sum f = 0, sum p x f = 0) and the isotropic weights W_1 = w_1 E, W_2 = w_2 E are invariant under the constant
rotation R_{CoG,L1}, so the plan is the same as in {CoG}; only the result handed to the allocation is rotated into
the link frames (eqs 73-74), which is the form Controller.set_internal_forces takes.

Sign convention (as flightstack.model.jacobians.static_joint_torques): tau_q is the torque the joint servos apply,
f_{c_i} is the force the object exerts ON end effector i, and eq 90 reads tau_q + sum J_c^T f_c + sum J_r^T f_in = 0.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def weight_matrix(w, size: int) -> np.ndarray:
    """A diagonal weight of eq 92 from a scalar (w E, Table 2: W_1 = 4E, W_2 = E) or a vector of diagonal values."""
    w = np.asarray(w, dtype=float)
    if w.ndim == 0:
        return float(w) * np.eye(size)
    if w.shape == (size,):
        return np.diag(w)
    if w.shape == (size, size):
        return w.copy()
    raise ValueError(f"weight must be a scalar, {size} diagonal values or a {size}x{size} matrix, got shape {w.shape}")


# --------------------------------------------------------------------------------------------- model quantities
@dataclass(frozen=True)
class GraspGeometry:
    """What the grasp equations need from one model snapshot (root coordinates, positions from the CoG)."""
    J_c: np.ndarray          # [2, 3, Nj] contact point Jacobians J_{c_1}, J_{c_2} (eq 90)
    J_r: np.ndarray          # [N, 3, Nj] rotor point Jacobians J_{r_i} (eq 90)
    p_contact: np.ndarray    # [2, 3] contact reference points (end-effector centres) from the CoG
    p_rotor: np.ndarray      # [N, 3] rotor positions p_{F_i} from the CoG
    link_R: np.ndarray       # [N, 3, 3] R_{L1,L_i}: link frames in root coordinates
    R_cog_root: np.ndarray   # [3, 3] R_{CoG,L1} (the pose's R_des), for lateral components in {CoG}
    radii: np.ndarray        # [2] end-effector radii (the contact surface lies this far from each centre)


def grasp_geometry(model, contacts=(0, -1)) -> GraspGeometry:
    """Contact and rotor Jacobians of eq 90 for the snapshot `model` (a flightstack.model RobotModel).

    `contacts` picks the two end effectors of the description that touch the object (default: first and last).
    The contact force of a sphere on a surface acts along the normal through the sphere's centre, so the centre's
    Jacobian gives the same joint torques as the contact point's (their difference is parallel to the force)."""
    ees = model.desc.end_effectors
    if len(ees) < 2:
        raise ValueError(f"grasping needs two end effectors; the description has {len(ees)}")
    try:
        e = [ees[contacts[0]], ees[contacts[1]]]
    except IndexError:
        raise ValueError(f"contacts {tuple(contacts)}: the description has {len(ees)} end effectors") from None
    if e[0] is e[1]:
        raise ValueError("the two contacts must be different end effectors")
    pts = [model.point_root(x.link, x.position) for x in e]
    J = link_point_jacobians(model, np.vstack([np.array(pts), model.rotor_p_root]),
                             np.array([x.link for x in e] + list(range(model.n))))
    J_c, J_r = J[:2], J[2:]
    c = model.cog_root
    return GraspGeometry(J_c=J_c, J_r=J_r, p_contact=np.array(pts) - c, p_rotor=model.rotor_p_root - c,
                         link_R=model.link_R_root.copy(), R_cog_root=model.R_des.copy(),
                         radii=np.array([x.radius for x in e], dtype=float))


def link_point_jacobians(model, points_root, links) -> np.ndarray:
    """d p_k / d q (K x 3 x Nj, root coordinates) of points p_k fixed to links[k]: column j is a_j x (p - o_j) for
    the joints before the link, zero after it. The vectorised form of flightstack.model.jacobians.point_jacobian
    (which the tests use as its oracle), because the grasp plan runs every tick."""
    nj = 2 * (model.n - 1)
    a = model.arrays
    R = model.joint_R_root                                   # [N-1,3,3], after the pitch hinge
    axes = np.empty((nj, 3))
    origins = np.empty((nj, 3))
    axes[0::2] = R[:, :, 1]                                  # pitch about y
    axes[1::2] = R[:, :, 2]                                  # yaw about the rotated z
    origins[0::2] = model.joint_o_root
    origins[1::2] = model.joint_o_root + R[:, :, 0] * a.joint_offset[:, None]
    p = np.asarray(points_root, dtype=float)
    links = np.asarray(links) % model.n
    d = p[:, None, :] - origins[None, :, :]                                     # [K, Nj, 3]
    moves = (np.arange(nj)[None, :] // 2) < links[:, None]                      # joint j precedes the link
    J = np.empty((p.shape[0], 3, nj))
    # a x d by components (np.cross's axis handling costs more than the arithmetic here)
    J[:, 0, :] = axes[:, 1] * d[:, :, 2] - axes[:, 2] * d[:, :, 1]
    J[:, 1, :] = axes[:, 2] * d[:, :, 0] - axes[:, 0] * d[:, :, 2]
    J[:, 2, :] = axes[:, 0] * d[:, :, 1] - axes[:, 1] * d[:, :, 0]
    J *= moves[:, None, :]
    return J


# ------------------------------------------------------------------------------------------- one function per equation
def contact_normal(p_c1, p_c2) -> np.ndarray:
    """n_c of eq 91: unit vector from contact 2 to contact 1 (the object pushes end effector 1 along +n_c)."""
    d = np.asarray(p_c1, dtype=float) - np.asarray(p_c2, dtype=float)
    norm = np.linalg.norm(d)
    if not norm > 1e-9:
        raise ValueError("the two contact points coincide: no contact normal")
    return d / norm


def reference_contact_forces(n_c, f_c_ref: float) -> tuple[np.ndarray, np.ndarray]:
    """f_{c_1}^ref = -f_{c_2}^ref = f_c^ref n_c (eq 91 with the desired norm substituted into eq 90)."""
    f1 = float(f_c_ref) * np.asarray(n_c, dtype=float)
    return f1, -f1


def contact_joint_load(J_c, f_c) -> np.ndarray:
    """b = sum_i J_{c_i}^T f_{c_i}^ref (eq 95): the joint torques the contact forces exert."""
    return sum(np.asarray(J).T @ np.asarray(f, dtype=float) for J, f in zip(J_c, f_c))


def rotor_jacobian_stack(J_r) -> np.ndarray:
    """A_1 = [J_{r_1}^T J_{r_2}^T ... J_{r_N}^T] (eq 96), Nj x 3N: joint torques exerted by the rotor forces F_in."""
    return np.hstack([np.asarray(J).T for J in J_r])


def internal_wrench_constraint(p_rotor) -> np.ndarray:
    """A_2 = [J^_1 ... J^_N], J^_i = [E_3; [p_{F_i} x]] (eq 97), 6 x 3N: A_2 F_in = 0 is eqs 70-71."""
    p = np.asarray(p_rotor, dtype=float)
    n = p.shape[0]
    A2 = np.zeros((6, 3 * n))
    A2[:3] = np.tile(np.eye(3), n)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    A2[3, 1::3], A2[3, 2::3] = -z, y          # [p x] rows, block by block
    A2[4, 0::3], A2[4, 2::3] = z, -x
    A2[5, 0::3], A2[5, 1::3] = -y, x
    return A2


def weighted_hessian_inverse(W1, A1, W2) -> np.ndarray:
    """Phi = (W_1 + A_1^T W_2 A_1)^-1 (eq 94)."""
    return np.linalg.inv(W1 + A1.T @ W2 @ A1)


def internal_forces_min_joint_torque(A1, A2, W1, W2, b) -> np.ndarray:
    """F_in = -(E - Phi A_2^T (A_2 Phi A_2^T)^-1 A_2) Phi A_1^T W_2 b (eq 93): the closed-form minimiser of
    F^T W_1 F + tau_q^T W_2 tau_q (eq 92) subject to eqs 70-71 and the statics of eq 90 (tau_q = -(b + A_1 F))."""
    Phi = weighted_hessian_inverse(W1, A1, W2)
    PA = Phi @ A2.T
    # least squares rather than an inverse: with every rotor on one line through the CoG (a straight chain) a row of
    # eq 71 is identically zero and A_2 Phi A_2^T singular; the remaining rows are the same constraint (the rcond is
    # plan_kernel.LSTSQ_RCOND)
    P = np.eye(A1.shape[1]) - PA @ np.linalg.lstsq(A2 @ PA, A2, rcond=1e-12)[0]
    return -P @ (Phi @ (A1.T @ (W2 @ b)))


def joint_torques_from_statics(b, A1, F_in) -> np.ndarray:
    """tau_q = -(sum J_c^T f_c + sum J_r^T f_in) = -(b + A_1 F_in) (eq 90, third row)."""
    return -(np.asarray(b, dtype=float) + A1 @ np.asarray(F_in, dtype=float).reshape(-1))


def internal_forces_in_link_frames(F_in, link_R) -> np.ndarray:
    """{L_i} f_in_i (eq 74) from the stacked root-coordinate forces F_in: N x 3, as Controller.set_internal_forces
    takes them (the allocation adds them to the stage-1 forces, eqs 73-74)."""
    F = np.asarray(F_in, dtype=float).reshape(-1, 3)
    return np.einsum("nji,nj->ni", np.asarray(link_R, dtype=float), F)


# --------------------------------------------------------------------------------------------- the tick's plan
@dataclass(frozen=True)
class GraspPlan:
    f_in_link: np.ndarray            # [N, 3] internal forces in the link frames, for the allocation (eqs 73-74)
    F_in: np.ndarray                 # [3N] the same stacked in root coordinates (eq 93)
    tau_planned: np.ndarray          # [Nj] joint torques with the internal wrench (eq 90)
    tau_joint_only: np.ndarray       # [Nj] joint torques without it (F_in = 0): -b
    n_c: np.ndarray                  # [3] contact normal (root coordinates)
    f_c_ref: float


def plan_internal_wrench(geometry: GraspGeometry, f_c_ref: float, w1=4.0, w2=1.0) -> GraspPlan:
    """Eqs 90-97 for one snapshot: the reference contact forces along the measured contact normal, and the internal
    forces that minimise the weighted joint torques and thrust (W_1 = w1 E, W_2 = w2 E; Table 2: 4 and 1).
    Cheap (a few small dense solves): meant to run every tick on the measured joint angles."""
    g = geometry
    n_c = contact_normal(g.p_contact[0], g.p_contact[1])
    b = contact_joint_load(g.J_c, reference_contact_forces(n_c, f_c_ref))
    A1 = rotor_jacobian_stack(g.J_r)
    A2 = internal_wrench_constraint(g.p_rotor)
    W1 = weight_matrix(w1, A1.shape[1])
    W2 = weight_matrix(w2, A1.shape[0])
    F = internal_forces_min_joint_torque(A1, A2, W1, W2, b)
    return GraspPlan(f_in_link=internal_forces_in_link_frames(F, g.link_R), F_in=F,
                     tau_planned=joint_torques_from_statics(b, A1, F), tau_joint_only=-b, n_c=n_c,
                     f_c_ref=float(f_c_ref))
