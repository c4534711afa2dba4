"""RobotModel: one snapshot of the multilinked model per control tick (quasi-static assumption, eqs 19-21).

A thin Python object over the numba kernels of `kinematics`; it owns preallocated buffers so updating it allocates
little. Everything downstream (pose control, allocation, controllability) reads one snapshot.
"""
from __future__ import annotations

import numpy as np

from params.frames import rot_from_rpy
from params.robot_description import RobotDescription

from . import kinematics as kin
from .arrays import ModelArrays, build_arrays
from .snapshot_kernel import BUF_ARRAYS, CONST_ARRAYS, LAYOUT_W, model_snapshot, snapshot_update_packed

_F64 = np.dtype(np.float64)


def _pack(shapes: list) -> tuple:
    """One float64 buffer holding arrays of the given shapes back to back: (buffer, C-contiguous views of it,
    layout rows [start, shape padded with 0] as snapshot_kernel's _v1/_v2/_v3 read them)."""
    layout = np.zeros((len(shapes), LAYOUT_W), dtype=np.int64)
    start = 0
    for i, shape in enumerate(shapes):
        layout[i, 0] = start
        layout[i, 1:1 + len(shape)] = shape
        start += int(np.prod(shape))
    buf = np.zeros(start)
    views = [buf[layout[i, 0]:layout[i, 0] + int(np.prod(shape))].reshape(shape) for i, shape in enumerate(shapes)]
    return buf, views, layout


class RobotModel:
    """Kinematic/inertial snapshot for joint angles q, gimbal rolls phi and pitches theta, and the pose's R_des.

    Attributes after update() (all in {CoG} unless named *_root):
      mass, cog_root [3], inertia [3,3] (about the CoG), link_R [N,3,3] (R_{CoG,L_i}), rotor_p [N,3] (p_{F_i} from
      the CoG), rotor_u [N,3] (u_i), Q [6,N] (eq 4), Qt [6,3N] (Q~, eq 48).
    """

    def __init__(self, desc: RobotDescription):
        self.desc = desc
        self.arrays: ModelArrays = build_arrays(desc)
        n = self.n = desc.n_links
        nj = max(n - 1, 0)
        shapes = {"q": (desc.n_joints,), "phi": (n,), "theta": (n,), "R_des": (3, 3), "link_R_root": (n, 3, 3),
                  "link_o_root": (n, 3), "joint_R_root": (nj, 3, 3), "joint_o_root": (nj, 3), "rotor_p_root": (n, 3),
                  "rotor_u_root": (n, 3), "roll_c_root": (n, 3), "pitch_c_root": (n, 3), "link_R": (n, 3, 3),
                  "rotor_p": (n, 3), "rotor_u": (n, 3), "Q": (6, n), "Qt": (6, 3 * n), "inertia": (3, 3),
                  "cog_root": (3,), "s_fixed": (3,),
                  "_last_in": (desc.n_joints + 2 * n + 9,)}   # inputs of the last snapshot (snapshot_update)
        # every input and result of the snapshot is a view of one buffer (snapshot_update_packed's `buf`)
        self._buf, views, self._buf_layout = _pack([shapes[k] for k in BUF_ARRAYS])
        for name, view in zip(BUF_ARRAYS, views):
            setattr(self, name, view)
        self.R_des[:, :] = np.eye(3)
        self._last_valid = np.zeros(1, dtype=np.bool_)
        self._bind()
        self.update(self.q, self.phi, self.theta)

    def _bind(self) -> None:
        self.mass = self.arrays.total_mass
        a = self.arrays
        # the description's float arrays copied into one buffer for snapshot_update_packed (rebuilt with them)
        self._const, consts, const_layout = _pack([getattr(a, k).shape for k in CONST_ARRAYS])
        for name, view in zip(CONST_ARRAYS, consts):
            view[...] = getattr(a, name)
        self._layout = np.concatenate([const_layout, self._buf_layout])
        self._extra_link = np.ascontiguousarray(a.extra_link, dtype=np.int64)
        # every buffer is preallocated and filled in place: one kernel call per update, arguments bound once
        self._snap_args = (a.link_length, a.joint_offset, a.link_mass, a.link_com, a.link_inertia, a.joint_mass,
                           a.joint_com, a.joint_inertia, a.extra_link, a.extra_mass, a.extra_com, a.extra_inertia,
                           a.gimbal, a.roll_inertia, a.pitch_inertia, a.total_mass, self.q, self.phi, self.theta,
                           self.R_des, self.link_R_root, self.link_o_root, self.joint_R_root, self.joint_o_root,
                           self.rotor_p_root, self.rotor_u_root, self.roll_c_root, self.pitch_c_root, self.link_R,
                           self.rotor_p, self.rotor_u, self.Q, self.Qt, self.inertia, self.cog_root, self.s_fixed)

    # ------------------------------------------------------------------ payloads (a grasped object, sec. 4.3)
    def attach_payload(self, payload) -> "RobotModel":
        """Add a payload module (a params.robot_description.Payload: mass, CoM and inertia fixed to a link) and
        rebuild the snapshot at the current angles: m_Sigma (eq 19), I_Sigma (eq 20) and the rotor positions from the
        new CoG in Q and Q~ (eqs 4, 49) all include it. Not for the tick's hot path (it rebuilds the arrays)."""
        return self._set_description(self.desc.with_payload(payload))

    def detach_payload(self, name: str) -> "RobotModel":
        """Remove the payload `name`; the snapshot is exactly what it was before attach_payload."""
        return self._set_description(self.desc.without_payload(name))

    def _set_description(self, desc: RobotDescription) -> "RobotModel":
        self.desc = desc
        self.arrays = build_arrays(desc)
        self._bind()
        self._last_valid[0] = False        # other arrays: the next update recomputes whatever its inputs
        model_snapshot(*self._snap_args)
        return self

    # ------------------------------------------------------------------ update
    def update(self, q, phi, theta, R_des=None) -> "RobotModel":
        """New snapshot for measured joints q and gimbal angles (phi, theta); one numba call (none when the inputs
        are bit for bit the last snapshot's)."""
        R = self.R_des if R_des is None else R_des
        # `is` _F64: numpy's float64 dtype, which every float array made in this process carries (== costs about a
        # microsecond per array; an equal dtype from elsewhere, e.g. an unpickled array, takes the numpy path)
        if (type(q) is np.ndarray and type(phi) is np.ndarray and type(theta) is np.ndarray and type(R) is np.ndarray
                and q.dtype is _F64 and phi.dtype is _F64 and theta.dtype is _F64 and R.dtype is _F64
                and q.ndim == 1 and phi.ndim == 1 and theta.ndim == 1 and R.shape == (3, 3)
                and snapshot_update_packed(q, phi, theta, R, self._last_valid, self._const, self._extra_link,
                                           self.mass, self._buf, self._layout) >= 0):
            return self
        self._last_valid[0] = False
        self.q[:] = q
        self.phi[:] = phi
        self.theta[:] = theta
        if R_des is not None:
            self.R_des[:, :] = R_des
        model_snapshot(*self._snap_args)
        return self

    def set_pose_attitude(self, rpy) -> None:
        """Use a pose's desired body attitude (roll, pitch, yaw of {L_1} relative to the level {CoG})."""
        self.R_des[:, :] = rot_from_rpy(*rpy)
        self._last_valid[0] = False
        model_snapshot(*self._snap_args)

    # ------------------------------------------------------------------ derived quantities
    def roll_fixed_force_matrix(self, phi=None) -> np.ndarray:
        """Q~' of eq 69 for the given (default: current) rolls."""
        out = np.zeros((6, 2 * self.n))
        kin.roll_fixed_force_matrix(self.R_des, self.link_R_root, self.rotor_p_root, self.cog_root,
                                    np.asarray(self.phi if phi is None else phi, dtype=float), out)
        return out

    def wrench(self, lam) -> np.ndarray:
        """Q(theta, phi) lambda (eq 3)."""
        return self.Q @ np.asarray(lam, dtype=float)

    def wrench_derivatives(self, lam):
        """(dW/dphi [6,N], dW/dtheta [6,N], dc/dphi [3,N], dc/dtheta [3,N]) at the current gimbal angles."""
        dphi = np.zeros((6, self.n))
        dtheta = np.zeros((6, self.n))
        dc_p, dc_t = kin.wrench_gimbal_derivatives(self.R_des, self.link_R_root, self.arrays.gimbal, self.phi,
                                                   self.theta, np.asarray(lam, dtype=float), self.rotor_p_root,
                                                   self.rotor_u_root, self.cog_root, self.arrays.total_mass,
                                                   dphi, dtheta)
        return dphi, dtheta, dc_p, dc_t

    def point_root(self, link: int, position) -> np.ndarray:
        """A point fixed to link `link` (given in {L_link}) in root coordinates."""
        return self.link_o_root[link] + self.link_R_root[link] @ np.asarray(position, dtype=float)

    def point_cog(self, link: int, position) -> np.ndarray:
        """The same point relative to the CoG, in {CoG}."""
        return self.R_des @ (self.point_root(link, position) - self.cog_root)

    def end_effector_points_cog(self) -> np.ndarray:
        return np.array([self.point_cog(e.link, e.position) for e in self.desc.end_effectors])

    # ------------------------------------------------------------------ world frame
    def cog_world(self, root_position, R_world_root):
        """CoG position and {CoG} orientation in the world: r = r_L1 + R_L1 c, R_{W,CoG} = R_{W,L1} R_des^T."""
        R = np.asarray(R_world_root, dtype=float)
        return np.asarray(root_position, dtype=float) + R @ self.cog_root, R @ self.R_des.T

    def hover_thrust_total(self) -> float:
        return self.mass * self.desc.gravity
