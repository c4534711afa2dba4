"""Frame conventions shared by every MAVLink boundary (bridge encoders, HAL drivers, GCS link).

Internally: world ENU (z up), bodies FLU (x along the rod, z up); quaternions w, x, y, z, body -> world.
On the wire (MAVLink standard messages): world NED, bodies FRD. Convert exactly once, at the boundary, with these.
"""
from __future__ import annotations

import numpy as np

# ENU <-> NED is the same swap in both directions: (x, y, z) -> (y, x, -z); also FLU <-> FRD is diag(1, -1, -1).
_ENU_NED = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FLU_FRD = np.diag([1.0, -1.0, -1.0])


def vec_enu_to_ned(v):
    v = np.asarray(v, dtype=float)
    return np.array([v[1], v[0], -v[2]])


vec_ned_to_enu = vec_enu_to_ned  # the swap is its own inverse


def vec_flu_to_frd(v):
    v = np.asarray(v, dtype=float)
    return np.array([v[0], -v[1], -v[2]])


vec_frd_to_flu = vec_flu_to_frd


def quat_to_rot(q):
    """Rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def rot_to_quat(R):
    """Unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def rot_enu_flu_to_ned_frd(R):
    """Attitude body(FLU)->ENU  ->  body(FRD)->NED."""
    return _ENU_NED @ np.asarray(R, dtype=float) @ _FLU_FRD


rot_ned_frd_to_enu_flu = rot_enu_flu_to_ned_frd  # both factors are involutions


def quat_enu_flu_to_ned_frd(q):
    return rot_to_quat(rot_enu_flu_to_ned_frd(quat_to_rot(q)))


quat_ned_frd_to_enu_flu = quat_enu_flu_to_ned_frd


def rpy_from_rot(R):
    """Roll, pitch, yaw (ZYX: R = Rz(yaw) Ry(pitch) Rx(roll))."""
    R = np.asarray(R, dtype=float)
    pitch = np.arcsin(np.clip(-R[2, 0], -1.0, 1.0))
    return np.array([np.arctan2(R[2, 1], R[2, 2]), pitch, np.arctan2(R[1, 0], R[0, 0])])


def rot_from_rpy(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])
