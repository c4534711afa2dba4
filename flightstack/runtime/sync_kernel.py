"""The sync window's per-tick accumulation as one compiled kernel (issue 11 item 4).

Every SITL tick with a scenario driver adds the controller's errors, the gimbal roll rates and the errors against
the simulator's truth to the window (runtime/sync.py, WindowStats). On Python floats that cost ~50 us a tick in the
flight process; `window_tick` does the same float64 operations in the same order as WindowStats.add_control,
add_roll_rates, add_truth and add_truth_height (and params.rotation.quat_to_rot / pose_control.attitude_error for
the truth errors), so the window's sums and maxima are the same bits (tests/test_sync_window_kernel.py compares).
Left to numpy are the products whose BLAS rounding a plain loop does not reproduce: R_true = R(q_truth) R_body^T
(OpenBLAS's 3x3 dgemm uses FMA) and the roll rates' dot (SIMD lanes from 16 elements on).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from flightstack.control.pose_control import attitude_error

from .sync import (
    W_EATT2,
    W_EATT_MAX,
    W_ER2,
    W_ER_MAX,
    W_GT_EATT2,
    W_GT_EATT_MAX,
    W_GT_ER2,
    W_GT_ER_MAX,
    W_GT_TICKS,
    W_GT_TILT_MAX,
    W_GT_VZ_MIN,
    W_GT_Z_MIN,
    W_PHI_RATE2,
    W_PHI_TICKS,
    W_SATURATED,
    W_TICKS,
)


@njit(cache=True)
def truth_rotation_kernel(q):
    """params.rotation.quat_to_rot(q) bit for bit (sync.truth_rotation's operations): q / sqrt(q.q) with the dot
    summed in order (what numpy's dot of 4 gives), then the nine entries."""
    n = math.sqrt(((q[0] * q[0] + q[1] * q[1]) + q[2] * q[2]) + q[3] * q[3])
    w, x, y, z = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    R = np.empty((3, 3))
    R[0, 0], R[0, 1], R[0, 2] = 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)
    R[1, 0], R[1, 1], R[1, 2] = 2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)
    R[2, 0], R[2, 1], R[2, 2] = 2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)
    return R


@njit(cache=True)
def window_tick(acc, errors, saturated, phi_dot, n_phi, truth, R_true, target_pos, R_des, gt_pos, gt_vel):
    """One tick into the window's accumulator `acc` (the marker layout of runtime/sync.py).

    add_control(errors, saturated); add_roll_rates of n_phi roll rates whose np.dot with themselves is phi_dot
    (nothing when n_phi is 0; the dot stays numpy's: OpenBLAS sums 16 and more in SIMD lanes); and, when `truth`,
    add_truth(target_pos - gt_pos, attitude_error(R_true, R_des) (eq 27), tilt = acos of R_true[2, 2] clipped
    to [-1, 1]) and add_truth_height(gt_pos[2], gt_vel[2])."""
    acc[W_TICKS] += 1.0
    for k in range(3):
        e = errors[k]
        acc[W_ER2 + k] += e * e
        a = abs(e)
        if a > acc[W_ER_MAX + k]:
            acc[W_ER_MAX + k] = a
        e = errors[3 + k]
        acc[W_EATT2 + k] += e * e
        a = abs(e)
        if a > acc[W_EATT_MAX]:
            acc[W_EATT_MAX] = a
    if saturated:
        acc[W_SATURATED] += 1.0
    if n_phi:
        acc[W_PHI_RATE2] += phi_dot / n_phi
        acc[W_PHI_TICKS] += 1.0
    if not truth:
        return
    acc[W_GT_TICKS] += 1.0
    e_att = attitude_error(R_true, R_des)
    for k in range(3):
        e = target_pos[k] - gt_pos[k]
        acc[W_GT_ER2 + k] += e * e
        a = abs(e)
        if a > acc[W_GT_ER_MAX + k]:
            acc[W_GT_ER_MAX + k] = a
        e = e_att[k]
        acc[W_GT_EATT2 + k] += e * e
        a = abs(e)
        if a > acc[W_GT_EATT_MAX]:
            acc[W_GT_EATT_MAX] = a
    c = R_true[2, 2]
    c = c if c < 1.0 else 1.0      # Python's max(-1.0, min(1.0, c)), NaN included (-> 1.0)
    c = c if c > -1.0 else -1.0
    tilt = math.acos(c)
    if tilt > acc[W_GT_TILT_MAX]:
        acc[W_GT_TILT_MAX] = tilt
    z, vz = gt_pos[2], gt_vel[2]
    if vz < acc[W_GT_VZ_MIN]:
        acc[W_GT_VZ_MIN] = vz
    if acc[W_GT_TICKS] <= 1.0 or z < acc[W_GT_Z_MIN]:
        acc[W_GT_Z_MIN] = z
