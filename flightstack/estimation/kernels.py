"""njit kernels of the root-state estimator: quaternion helpers, IMU propagation, mocap update, replay buffer.

State x (NX = 16): q (w, x, y, z; root FLU -> ENU), gyro bias b_g (FLU), IMU-point position p and velocity v
(ENU), accelerometer bias b_a (FLU). Covariance P (9 x 9) over the translational error [p, v, b_a].

* Attitude: explicit complementary filter on SO(3) with gyro-bias estimation (Mahony, Hamel, Pflimlin,
  "Nonlinear complementary filters on the special orthogonal group", IEEE TAC 2008): R' = R [w - b_g]x, and per
  mocap sample with e = log(R^T R_m): R <- R exp(alpha e), b_g <- b_g - beta e (alpha = 1 - exp(-k_P dt),
  beta = k_I dt: a PI loop s^2 + k_P s + k_I on the attitude error).
* Translation: linear time-varying Kalman filter (Kalman 1960) of the IMU point, driven by the accelerometer:
  p' = v, v' = R (f - b_a) - g e_z, b_a' = 0 + w_ba. The accelerometer measures the specific force *of its own
  point*, so filtering the IMU point needs no lever-arm term (no angular acceleration); the root origin is
  p - R r_imu and its velocity v - R (w x r_imu). Mocap measures z = p_m + R_m (r_imu - r_mocap), H = [I 0 0].
  Discretisation (trapezoid in w and R f over one IMU interval): F = [[I, dt I, -dt^2/2 R], [0, I, -dt R],
  [0, 0, I]], Q from white acceleration noise q_a (pp dt^3/3, pv dt^2/2, vv dt) and bias random walk q_ba dt.
  Update in Joseph form.
* Accelerometer filter: the board configures the chip's accelerometer DLPF (the lab's ICM-20948 setAccelLpf(6):
  5.7 Hz), a first-order lag of 1 / (2 pi f_c) = 28 ms, so each sample is f_k = f_k-1 + alpha (a_k - f_k-1),
  alpha = 1 - exp(-2 pi f_c dt). `accel_dlpf_inverse` recovers a_k from two filtered samples before the filter
  integrates them (the mocap correction's ~1 Hz bandwidth leaves the velocity above it to the accelerometer).
* Latency: IMU samples and the state after each are kept in a ring; a mocap sample taken at t_m is fused into
  the state at t_m (propagated from the newest snapshot before it with the IMU interpolated linearly) and the
  later samples are replayed, like the lab's KF delay buffer (reference/jsk_dragon.md section 3.3).

Hand-written small-matrix loops: numba's @ dispatches to BLAS, whose call overhead dominates at 9 x 9.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from params import rotation

NX = 16
X_Q, X_BG, X_P, X_V, X_BA = 0, 4, 7, 10, 13
SNAP_W = 1 + NX + 81          # snapshot row: [t, x, P.ravel()]
IMU_ROW_W = 7                 # IMU input row: [t, gyro, accel as the board reports it]
HIST_W = 13                   # IMU history row: [t, gyro, accel through accel_dlpf_inverse, accel as reported,
H_RATE = 10                   #   gyro through the output rate's low-pass (rate_lowpass; = gyro when it is off)]

# prm layout
P_G, P_QA, P_QBA, P_RM, P_KP, P_KI, P_GATE, P_ATT_GATE, P_RIMU, P_RMOC, P_V0, P_BA0, P_MAXDT, P_MAXREJ = (
    0, 1, 2, 3, 4, 5, 6, 7, 8, 11, 14, 15, 16, 17)
P_COMPENSATE, P_DELAY = 18, 19
P_ACC_LPF = 20                # Hz, the board's accelerometer DLPF 3 dB cutoff (0: no filter)
P_RP_LPF, P_YAW_LPF = 21, 22  # Hz, cutoffs of the output angular velocity's low-pass: x and y, z (0: none)
N_PRM = 23
# meta (int64) layout
M_HEAD, M_COUNT, M_INIT, M_REJECT_RUN = 0, 1, 2, 3
N_META = 4
# fmeta (float64) layout
F_LAST_MOCAP, F_LAST_ATT_DT = 0, 1
N_FMETA = 2

# statuses
IMU_OK, IMU_OUT_OF_ORDER, IMU_NON_FINITE = 0, 1, 2
MOCAP_FUSED, MOCAP_INIT, MOCAP_RESET, MOCAP_REJECTED, MOCAP_OUT_OF_ORDER, MOCAP_TOO_OLD, MOCAP_NO_IMU, \
    MOCAP_NON_FINITE = 0, 1, 2, 3, 4, 5, 6, 7


# ------------------------------------------------------------------------------------------- quaternions
# The one implementation is params/rotation.py (plain floats, tuples); compiled here, with array-returning
# wrappers where the filter writes the result into its state.
_quat_mul = njit(cache=True)(rotation.quat_mul)
_quat_exp = njit(cache=True)(rotation.quat_exp)
_quat_log = njit(cache=True)(rotation.quat_log)
quat_to_rot = njit(cache=True)(rotation.quat_to_rot_into)  # quat_to_rot(q, R) fills R


@njit(cache=True)
def _array4(q):
    out = np.empty(4)
    out[0], out[1], out[2], out[3] = q[0], q[1], q[2], q[3]
    return out


@njit(cache=True)
def quat_mul(a, b):
    """Hamilton product a (x) b, (w, x, y, z), as an array."""
    return _array4(_quat_mul(a, b))


@njit(cache=True)
def quat_exp(v0, v1, v2):
    """Unit quaternion of the rotation vector v (angle |v| about v / |v|), as an array."""
    return _array4(_quat_exp(v0, v1, v2))


@njit(cache=True)
def quat_log(q):
    """Rotation vector of a unit quaternion (the shorter of q and -q), |result| <= pi, as an array."""
    e = _quat_log(q)
    out = np.empty(3)
    out[0], out[1], out[2] = e[0], e[1], e[2]
    return out


@njit(cache=True)
def _normalise(q):
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    for i in range(4):
        q[i] /= n


# ------------------------------------------------------------------------------------------ filter steps
@njit(cache=True)
def accel_dlpf_inverse(f, f_prev, dt, cutoff_hz, out):
    """The specific force before the board's accelerometer DLPF, from the filtered sample f and the one before it,
    f_prev, dt earlier, into out (3,). The DLPF is a first-order low-pass of 3 dB cutoff cutoff_hz, discretised with
    its input held over the sample interval: f = f_prev + alpha (a - f_prev), alpha = 1 - exp(-2 pi f_c dt), hence
    a = f_prev + (f - f_prev) / alpha (exact for that filter; for the chip's filter run at its 1.1 kHz internal
    rate and decimated, the interval's mean input). The output's white noise is that of f times
    sqrt(1 + (1 - alpha)^2) / alpha (7.9 at 5.7 Hz and 200 Hz), but integrated into a velocity it adds only
    ~tau f_noise: the inverse's gain falls off where the integration's rises. cutoff_hz <= 0 or dt <= 0, or a
    cutoff so low that alpha underflows (the filter would not move): out = f."""
    alpha = -math.expm1(-2.0 * math.pi * cutoff_hz * dt) if cutoff_hz > 0.0 and dt > 0.0 else 0.0
    if not alpha > 0.0:
        for i in range(3):
            out[i] = f[i]
        return
    for i in range(3):
        out[i] = f_prev[i] + (f[i] - f_prev[i]) / alpha


@njit(cache=True)
def rate_lowpass(x0, x1, x2, y1, y2, dt, cutoff_hz):
    """One step of the second-order Butterworth low-pass (bilinear transform with the cutoff pre-warped) of one
    gyro rate: y0 from the input x0 and the two inputs x1, x2 and outputs y1, y2 before it, at the sample
    interval dt. With K = tan(pi f_c dt), n = 1 / (1 + sqrt 2 K + K^2): b0 = b2 = K^2 n, b1 = 2 b0,
    a1 = 2 (K^2 - 1) n, a2 = (1 - sqrt 2 K + K^2) n, y0 = b0 x0 + b1 x1 + b2 x2 - a1 y1 - a2 y2 (unit gain at
    0 Hz; scipy.signal.butter(2, f_c, fs=1/dt) is the same filter). The lab's Dragon IMU plugin low-passes the yaw
    gyro the same way (a 2nd-order IIR, sample 200 Hz, cutoff 10 Hz) and keeps roll and pitch raw. A cutoff <= 0,
    or at or past 0.45 / dt (the filter would pass everything, its tangent near the pole), returns x0."""
    if not (cutoff_hz > 0.0 and dt > 0.0) or cutoff_hz * dt >= 0.45:
        return x0
    k = math.tan(math.pi * cutoff_hz * dt)
    k2 = k * k
    n = 1.0 / (1.0 + math.sqrt(2.0) * k + k2)
    b0 = k2 * n
    a1 = 2.0 * (k2 - 1.0) * n
    a2 = (1.0 - math.sqrt(2.0) * k + k2) * n
    return b0 * x0 + 2.0 * b0 * x1 + b0 * x2 - a1 * y1 - a2 * y2


@njit(cache=True)
def propagate(x, P, dt, w0, f0, w1, f1, prm):
    """Advance x, P (in place) by dt with gyro/accel w0, f0 at the start and w1, f1 at the end (trapezoid)."""
    if dt <= 0.0:
        return
    Ra = np.empty((3, 3))
    Rb = np.empty((3, 3))
    quat_to_rot(x[X_Q:X_Q + 4], Ra)
    dq = quat_exp((0.5 * (w0[0] + w1[0]) - x[X_BG]) * dt, (0.5 * (w0[1] + w1[1]) - x[X_BG + 1]) * dt,
                  (0.5 * (w0[2] + w1[2]) - x[X_BG + 2]) * dt)
    q = quat_mul(x[X_Q:X_Q + 4], dq)
    _normalise(q)
    x[X_Q:X_Q + 4] = q
    quat_to_rot(q, Rb)
    acc = np.zeros(3)
    for i in range(3):
        for j in range(3):
            acc[i] += 0.5 * (Ra[i, j] * (f0[j] - x[X_BA + j]) + Rb[i, j] * (f1[j] - x[X_BA + j]))
    acc[2] -= prm[P_G]
    for i in range(3):
        x[X_P + i] += x[X_V + i] * dt + 0.5 * acc[i] * dt * dt
        x[X_V + i] += acc[i] * dt
    # P <- F P F^T with F = [[I, dt I, A], [0, I, B], [0, 0, I]], A = -dt^2/2 Rm, B = -dt Rm, Rm = (Ra + Rb)/2,
    # by blocks (a third of the dense product's work)
    A = np.empty((3, 3))
    B = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            rm = 0.5 * (Ra[i, j] + Rb[i, j])
            A[i, j] = -0.5 * dt * dt * rm
            B[i, j] = -dt * rm
    FP = np.empty((9, 9))  # F P: row blocks
    for c in range(9):
        for i in range(3):
            sa = 0.0
            sb = 0.0
            for k in range(3):
                sa += A[i, k] * P[6 + k, c]
                sb += B[i, k] * P[6 + k, c]
            FP[i, c] = P[i, c] + dt * P[3 + i, c] + sa
            FP[3 + i, c] = P[3 + i, c] + sb
            FP[6 + i, c] = P[6 + i, c]
    for r in range(9):  # (F P) F^T: column blocks
        for j in range(3):
            sa = 0.0
            sb = 0.0
            for k in range(3):
                sa += FP[r, 6 + k] * A[j, k]
                sb += FP[r, 6 + k] * B[j, k]
            P[r, j] = FP[r, j] + dt * FP[r, 3 + j] + sa
            P[r, 3 + j] = FP[r, 3 + j] + sb
            P[r, 6 + j] = FP[r, 6 + j]
    qa, qba = prm[P_QA], prm[P_QBA]
    for i in range(3):
        P[i, i] += qa * dt * dt * dt / 3.0
        P[i, 3 + i] += qa * dt * dt / 2.0
        P[3 + i, i] += qa * dt * dt / 2.0
        P[3 + i, 3 + i] += qa * dt
        P[6 + i, 6 + i] += qba * dt


@njit(cache=True)
def _inv3(S, out):
    """Inverse of a symmetric positive definite 3 x 3 (cofactors); returns the determinant."""
    a, b, c = S[0, 0], S[0, 1], S[0, 2]
    d, e, f = S[1, 0], S[1, 1], S[1, 2]
    g, h, k = S[2, 0], S[2, 1], S[2, 2]
    A, B, C = e * k - f * h, -(d * k - f * g), d * h - e * g
    det = a * A + b * B + c * C
    out[0, 0], out[1, 0], out[2, 0] = A / det, B / det, C / det
    out[0, 1], out[1, 1], out[2, 1] = -(b * k - c * h) / det, (a * k - c * g) / det, -(a * h - b * g) / det
    out[0, 2], out[1, 2], out[2, 2] = (b * f - c * e) / det, -(a * f - c * d) / det, (a * e - b * d) / det
    return det


@njit(cache=True)
def position_update(x, P, z, r_var, gate):
    """Kalman update of [p, v, b_a] with a position measurement z (var r_var per axis), Joseph form.

    Returns the normalised innovation squared y^T S^-1 y; when it exceeds `gate` nothing is changed."""
    y = np.empty(3)
    for i in range(3):
        y[i] = z[i] - x[X_P + i]
    S = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            S[i, j] = P[i, j]
        S[i, i] += r_var
    Si = np.empty((3, 3))
    _inv3(S, Si)
    nis = 0.0
    for i in range(3):
        for j in range(3):
            nis += y[i] * Si[i, j] * y[j]
    if not nis <= gate:  # also catches NaN
        return nis
    K = np.zeros((9, 3))
    for i in range(9):
        for j in range(3):
            s = 0.0
            for k in range(3):
                s += P[i, k] * Si[k, j]
            K[i, j] = s
    for i in range(9):
        dx = K[i, 0] * y[0] + K[i, 1] * y[1] + K[i, 2] * y[2]
        x[X_P + i] += dx  # p, v, b_a are contiguous in x
    # Joseph: P = (I - K H) P (I - K H)^T + K R K^T, H = [I 0 0]
    A = np.zeros((9, 9))
    for i in range(9):
        A[i, i] = 1.0
        for j in range(3):
            A[i, j] -= K[i, j]
    AP = np.zeros((9, 9))
    for i in range(9):
        for k in range(9):
            aik = A[i, k]
            if aik != 0.0:
                for j in range(9):
                    AP[i, j] += aik * P[k, j]
    for i in range(9):
        for j in range(i + 1):
            s = 0.0
            for k in range(9):
                s += AP[i, k] * A[j, k]
            s += r_var * (K[i, 0] * K[j, 0] + K[i, 1] * K[j, 1] + K[i, 2] * K[j, 2])
            P[i, j] = s
            P[j, i] = s
    return nis


@njit(cache=True)
def attitude_log_error(q, qm):
    """e = log(R^T R_m) as a body-frame rotation vector (from the estimate to the measurement): the exact
    rotation, unlike the controller's eq (27) error (flightstack/control/pose_control.attitude_error), which is
    its sine-weighted vee part."""
    return quat_log(_quat_mul((q[0], -q[1], -q[2], -q[3]), qm))


@njit(cache=True)
def attitude_correct(x, e, alpha, beta):
    """R <- R exp(alpha e), b_g <- b_g - beta e (complementary filter correction with bias integration)."""
    dq = quat_exp(alpha * e[0], alpha * e[1], alpha * e[2])
    q = quat_mul(x[X_Q:X_Q + 4], dq)
    _normalise(q)
    x[X_Q:X_Q + 4] = q
    for i in range(3):
        x[X_BG + i] -= beta * e[i]
