"""The per-tick internal-wrench plan (eqs 90-97) as one numba kernel over the model snapshot's arrays.

The same algorithm as flightstack.grasp.statics (plan_internal_wrench over grasp_geometry), which stays the readable
per-equation reference and the tests' oracle; this one allocates little and makes one call, so the commander can
re-plan from the measured joint angles every tick (sec. 5.4.2). Scalar weights W_1 = w1 E, W_2 = w2 E (Table 2)."""
from __future__ import annotations

import numpy as np
from numba import njit

# singular values below this fraction of the largest count as zero in the 6 x 6 solve of eq 93 (a straight chain
# makes one row of eq 71 vanish); statics.internal_forces_min_joint_torque uses the same
LSTSQ_RCOND = 1e-12


@njit(cache=True)
def _point_jacobian(axes, origins, p, link, J):
    """J (3 x Nj) = d p / d q for a point p fixed to `link`: a_j x (p - o_j) for the joints before the link."""
    nj = axes.shape[0]
    for j in range(nj):
        if j // 2 < link:
            d0, d1, d2 = p[0] - origins[j, 0], p[1] - origins[j, 1], p[2] - origins[j, 2]
            J[0, j] = axes[j, 1] * d2 - axes[j, 2] * d1
            J[1, j] = axes[j, 2] * d0 - axes[j, 0] * d2
            J[2, j] = axes[j, 0] * d1 - axes[j, 1] * d0
        else:
            J[0, j] = 0.0
            J[1, j] = 0.0
            J[2, j] = 0.0


@njit(cache=True)
def grasp_plan_kernel(joint_R, joint_o, joint_offset, link_R, rotor_p_root, cog, p_contacts, contact_links,
                      f_c_ref, w1, w2, f_in_link, tau_planned, tau_joint_only, n_c):
    """Eqs 90-97 for one snapshot (root coordinates, positions from the CoG). Writes the internal forces in the
    link frames (N x 3, for the allocation's eqs 73-74), the planned and joint-only joint torques, and the contact
    normal; returns False (and writes zeros) when the two contact points coincide."""
    n = rotor_p_root.shape[0]
    nj = 2 * (n - 1)
    m = 3 * n
    axes = np.empty((nj, 3))
    origins = np.empty((nj, 3))
    for k in range(n - 1):
        for r in range(3):
            axes[2 * k, r] = joint_R[k, r, 1]
            axes[2 * k + 1, r] = joint_R[k, r, 2]
            origins[2 * k, r] = joint_o[k, r]
            origins[2 * k + 1, r] = joint_o[k, r] + joint_R[k, r, 0] * joint_offset[k]
    d = p_contacts[0] - p_contacts[1]
    norm = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    f_in_link[:, :] = 0.0
    tau_planned[:] = 0.0
    tau_joint_only[:] = 0.0
    if not norm > 1e-9:
        n_c[:] = 0.0
        return False
    n_c[:] = d / norm
    # b = J_c1^T f_c n_c - J_c2^T f_c n_c (eqs 91, 95)
    J = np.empty((3, nj))
    b = np.zeros(nj)
    for c in range(2):
        _point_jacobian(axes, origins, p_contacts[c], contact_links[c], J)
        s = f_c_ref if c == 0 else -f_c_ref
        for j in range(nj):
            b[j] += s * (J[0, j] * n_c[0] + J[1, j] * n_c[1] + J[2, j] * n_c[2])
    # A_1 (eq 96) and A_2 (eq 97)
    A1 = np.empty((nj, m))
    A2 = np.zeros((6, m))
    for i in range(n):
        _point_jacobian(axes, origins, rotor_p_root[i], i, J)
        for k in range(3):
            for j in range(nj):
                A1[j, 3 * i + k] = J[k, j]
            A2[k, 3 * i + k] = 1.0
        x, y, z = rotor_p_root[i, 0] - cog[0], rotor_p_root[i, 1] - cog[1], rotor_p_root[i, 2] - cog[2]
        A2[3, 3 * i + 1], A2[3, 3 * i + 2] = -z, y
        A2[4, 3 * i + 0], A2[4, 3 * i + 2] = z, -x
        A2[5, 3 * i + 0], A2[5, 3 * i + 1] = -y, x
    # eq 93 without forming Phi: [Phi A_2^T, Phi A_1^T W_2 b] from one solve with H = W_1 + A_1^T W_2 A_1 (eq 94)
    H = w2 * (A1.T @ A1)
    rhs = np.empty((m, 7))
    for i in range(m):
        H[i, i] += w1
        for r in range(6):
            rhs[i, r] = A2[r, i]
        acc = 0.0
        for j in range(nj):
            acc += A1[j, i] * b[j]
        rhs[i, 6] = w2 * acc
    X = np.linalg.solve(H, rhs)
    PA = np.ascontiguousarray(X[:, :6])
    r = np.ascontiguousarray(X[:, 6])
    mu = np.linalg.lstsq(A2 @ PA, A2 @ r, rcond=LSTSQ_RCOND)[0]
    F = -(r - PA @ mu)
    tau = A1 @ F
    for j in range(nj):
        tau_joint_only[j] = -b[j]
        tau_planned[j] = -(b[j] + tau[j])
    for i in range(n):
        for c in range(3):
            f_in_link[i, c] = (link_R[i, 0, c] * F[3 * i] + link_R[i, 1, c] * F[3 * i + 1]
                               + link_R[i, 2, c] * F[3 * i + 2])
    return True


class GraspPlanner:
    """Preallocated buffers and the bound kernel: plan(model, f_c_ref, w1, w2) every tick during a grasp."""

    def __init__(self, desc, contacts=(0, -1)):
        ees = desc.end_effectors
        if len(ees) < 2:
            raise ValueError(f"grasping needs two end effectors; the description has {len(ees)}")
        self.ee = (ees[contacts[0]], ees[contacts[1]])
        if self.ee[0] is self.ee[1]:
            raise ValueError("the two contacts must be different end effectors")
        n = desc.n_links
        self.contact_links = np.array([e.link % n for e in self.ee], dtype=np.int64)
        self.p_contacts = np.zeros((2, 3))
        self.f_in_link = np.zeros((n, 3))
        self.tau_planned = np.zeros(desc.n_joints)
        self.tau_joint_only = np.zeros(desc.n_joints)
        self.n_c = np.zeros(3)

    def plan(self, model, f_c_ref: float, w1: float, w2: float) -> bool:
        """Fill f_in_link (N x 3, for Controller.set_internal_forces), tau_planned, tau_joint_only and n_c from the
        snapshot; False when the contacts coincide (nothing to plan: zeros)."""
        for k, e in enumerate(self.ee):
            self.p_contacts[k] = model.point_root(e.link, e.position)
        return grasp_plan_kernel(model.joint_R_root, model.joint_o_root, model.arrays.joint_offset,
                                 model.link_R_root, model.rotor_p_root, model.cog_root, self.p_contacts,
                                 self.contact_links, float(f_c_ref), float(w1), float(w2), self.f_in_link,
                                 self.tau_planned, self.tau_joint_only, self.n_c)
