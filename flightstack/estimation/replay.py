"""njit ring buffer of IMU samples and estimator snapshots: IMU propagation, delayed mocap fusion with replay.

hist[j] = [t_j, gyro_j, accel_j, reported_j, rate_j]: accel_j is the specific force before the board's accelerometer
DLPF (kernels.accel_dlpf_inverse of the reported sample and the one before it), what propagation and replay use;
rate_j is gyro_j through the output rate's low-pass (kernels.rate_lowpass), used only for the output rate;
snap[j] = [ts_j, x, P] is the state after sample j and any mocap update
before the next sample, so ts_j is t_j or the time of that update (t_j <= ts_j < t_j+1). The newest snapshot
(index meta[M_HEAD]) is the current estimate. Between samples the IMU is interpolated linearly; past the
newest sample it is held.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernels import (
    F_LAST_MOCAP,
    H_RATE,
    IMU_NON_FINITE,
    IMU_OK,
    IMU_OUT_OF_ORDER,
    IMU_ROW_W,
    M_COUNT,
    M_HEAD,
    M_INIT,
    M_REJECT_RUN,
    MOCAP_FUSED,
    MOCAP_INIT,
    MOCAP_NO_IMU,
    MOCAP_NON_FINITE,
    MOCAP_OUT_OF_ORDER,
    MOCAP_REJECTED,
    MOCAP_RESET,
    MOCAP_TOO_OLD,
    NX,
    P_ACC_LPF,
    P_ATT_GATE,
    P_BA0,
    P_COMPENSATE,
    P_DELAY,
    P_GATE,
    P_KI,
    P_KP,
    P_MAXDT,
    P_MAXREJ,
    P_RIMU,
    P_RM,
    P_RMOC,
    P_RP_LPF,
    P_V0,
    P_YAW_LPF,
    X_BA,
    X_BG,
    X_P,
    X_Q,
    X_V,
    accel_dlpf_inverse,
    attitude_correct,
    attitude_log_error,
    position_update,
    propagate,
    quat_to_rot,
    rate_lowpass,
)


@njit(cache=True)
def _lerp_imu(hist, a, b, t, w, f):
    """Gyro/accel at time t, linear between samples a and b (held at a when a == b)."""
    ta, tb = hist[a, 0], hist[b, 0]
    u = 0.0 if b == a or tb <= ta else min(1.0, max(0.0, (t - ta) / (tb - ta)))
    for i in range(3):
        w[i] = hist[a, 1 + i] + u * (hist[b, 1 + i] - hist[a, 1 + i])
        f[i] = hist[a, 4 + i] + u * (hist[b, 4 + i] - hist[a, 4 + i])


@njit(cache=True)
def _store(snap, j, t, x, P):
    snap[j, 0] = t
    snap[j, 1:1 + NX] = x
    k = 1 + NX
    for a in range(9):
        for b in range(9):
            snap[j, k] = P[a, b]
            k += 1


@njit(cache=True)
def _load(snap, j, x, P):
    x[:] = snap[j, 1:1 + NX]
    k = 1 + NX
    for a in range(9):
        for b in range(9):
            P[a, b] = snap[j, k]
            k += 1


@njit(cache=True)
def _rate_filtered(hist, head, new, count, prm, t, w):
    """The output rate's low-pass for a new sample w at t, into hist[new, H_RATE:H_RATE + 3], from the two samples
    before it in the ring (head, and the one before): x and y with the cutoff P_RP_LPF, z with P_YAW_LPF. The
    filter starts (output = input) on the first two samples and after a gap longer than P_MAXDT in either of the
    two intervals it spans (a dropout: its state is not the signal's)."""
    prev = (head - 1) % hist.shape[0]
    restart = count < 2 or t - hist[head, 0] > prm[P_MAXDT] or hist[head, 0] - hist[prev, 0] > prm[P_MAXDT]
    dt = t - hist[head, 0]
    for i in range(3):
        cutoff = prm[P_YAW_LPF] if i == 2 else prm[P_RP_LPF]
        if restart or cutoff <= 0.0:
            hist[new, H_RATE + i] = w[i]
        else:
            hist[new, H_RATE + i] = rate_lowpass(w[i], hist[head, 1 + i], hist[prev, 1 + i], hist[head, H_RATE + i],
                                                 hist[prev, H_RATE + i], dt, cutoff)


@njit(cache=True)
def add_imu(hist, snap, meta, prm, t, w, f):
    """Append an IMU sample and propagate the newest state to it. Returns an IMU_* status."""
    if not math.isfinite(t):
        return IMU_NON_FINITE
    for i in range(3):
        if not (math.isfinite(w[i]) and math.isfinite(f[i])):
            return IMU_NON_FINITE
    n = hist.shape[0]
    head, count = meta[M_HEAD], meta[M_COUNT]
    if count > 0 and t <= hist[head, 0]:
        return IMU_OUT_OF_ORDER
    new = (head + 1) % n
    hist[new, 0] = t
    hist[new, 1:4] = w
    if count > 0:  # the filter's input from this sample and the previous one as reported
        accel_dlpf_inverse(f, hist[head, 7:10], t - hist[head, 0], prm[P_ACC_LPF], hist[new, 4:7])
    else:
        hist[new, 4:7] = f
    hist[new, 7:10] = f
    _rate_filtered(hist, head, new, count, prm, t, w)
    if meta[M_INIT] == 1 and count > 0:
        x = np.empty(NX)
        P = np.empty((9, 9))
        _load(snap, head, x, P)
        ts = snap[head, 0]
        w0, f0 = np.empty(3), np.empty(3)
        _lerp_imu(hist, head, new, ts, w0, f0)
        propagate(x, P, t - ts, w0, f0, w, hist[new, 4:7], prm)
        _store(snap, new, max(t, ts), x, P)
    else:
        snap[new, 0] = t
    meta[M_HEAD] = new
    meta[M_COUNT] = min(count + 1, n)
    return IMU_OK


@njit(cache=True)
def _init_from(x, P, z, qm, prm, keep):
    """Initial (keep = False) or reset (keep = True: velocity and biases kept) state from a measurement."""
    x[X_Q:X_Q + 4] = qm
    x[X_P:X_P + 3] = z
    if not keep:
        x[X_BG:X_BG + 3] = 0.0
        x[X_V:X_V + 3] = 0.0
        x[X_BA:X_BA + 3] = 0.0
    ba_var = np.empty(3)
    for i in range(3):
        ba_var[i] = P[6 + i, 6 + i] if keep else prm[P_BA0]
    P[:, :] = 0.0
    for i in range(3):
        P[i, i] = prm[P_RM]
        P[3 + i, 3 + i] = prm[P_V0]
        P[6 + i, 6 + i] = ba_var[i]


@njit(cache=True)
def fuse_mocap(hist, snap, meta, fmeta, prm, t_stamp, pm, qm):
    """Fuse a mocap pose (root at mocap site: position pm ENU, attitude qm FLU -> ENU) taken at
    t_stamp - delay: at that time when compensating the latency (then the later samples are replayed), at the
    newest state's time when not. Returns a MOCAP_* status; rejected samples change nothing but the
    consecutive-reject count (max_rejects in a row reset position and attitude to the measurement)."""
    if not math.isfinite(t_stamp):
        return MOCAP_NON_FINITE
    for i in range(3):
        if not math.isfinite(pm[i]):
            return MOCAP_NON_FINITE
    for i in range(4):
        if not math.isfinite(qm[i]):
            return MOCAP_NON_FINITE
    n = hist.shape[0]
    head, count, init = meta[M_HEAD], meta[M_COUNT], meta[M_INIT]
    if count == 0:
        return MOCAP_NO_IMU
    t_m = t_stamp - prm[P_DELAY]
    if prm[P_COMPENSATE] == 0.0:  # baseline without latency compensation: treat the sample as current
        t_m = max(snap[head, 0], fmeta[F_LAST_MOCAP] + 1e-6)
    if init == 1 and t_m <= fmeta[F_LAST_MOCAP]:
        return MOCAP_OUT_OF_ORDER
    k = -1
    j = head
    for _ in range(count):
        if hist[j, 0] <= t_m:
            k = j
            break
        j = (j - 1 + n) % n
    if k < 0:
        return MOCAP_TOO_OLD
    if init == 1 and snap[k, 0] > t_m:
        return MOCAP_OUT_OF_ORDER
    # the measurement, moved from the mocap site to the IMU point with the measured attitude
    qn = qm / math.sqrt(qm[0] ** 2 + qm[1] ** 2 + qm[2] ** 2 + qm[3] ** 2)
    Rm = np.empty((3, 3))
    quat_to_rot(qn, Rm)
    z = np.empty(3)
    for i in range(3):
        z[i] = pm[i]
        for c in range(3):
            z[i] += Rm[i, c] * (prm[P_RIMU + c] - prm[P_RMOC + c])
    x = np.zeros(NX)
    P = np.zeros((9, 9))
    k1 = k if k == head else (k + 1) % n
    w_m, f_m = np.empty(3), np.empty(3)
    _lerp_imu(hist, k, k1, t_m, w_m, f_m)
    if init == 1:
        _load(snap, k, x, P)
        ts = snap[k, 0]
        w_s, f_s = np.empty(3), np.empty(3)
        _lerp_imu(hist, k, k1, ts, w_s, f_s)
        propagate(x, P, t_m - ts, w_s, f_s, w_m, f_m, prm)
        e = attitude_log_error(x[X_Q:X_Q + 4], qn)
        ok = math.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2) <= prm[P_ATT_GATE]
        x_try = x.copy()
        P_try = P.copy()
        if ok:
            ok = position_update(x_try, P_try, z, prm[P_RM], prm[P_GATE]) <= prm[P_GATE]
        if ok:
            x, P = x_try, P_try
            dt_m = min(max(t_m - fmeta[F_LAST_MOCAP], 0.0), prm[P_MAXDT])
            attitude_correct(x, e, 1.0 - math.exp(-prm[P_KP] * dt_m), prm[P_KI] * dt_m)
            status = MOCAP_FUSED
        else:
            meta[M_REJECT_RUN] += 1
            if meta[M_REJECT_RUN] < prm[P_MAXREJ]:
                return MOCAP_REJECTED
            _init_from(x, P, z, qn, prm, True)
            status = MOCAP_RESET
    else:
        _init_from(x, P, z, qn, prm, False)
        meta[M_INIT] = 1
        status = MOCAP_INIT
    meta[M_REJECT_RUN] = 0
    fmeta[F_LAST_MOCAP] = t_m
    _store(snap, k, t_m, x, P)
    # replay the samples after k from the fused state
    j, t_prev = k, t_m
    while j != head:
        j1 = (j + 1) % n
        propagate(x, P, hist[j1, 0] - t_prev, w_m, f_m, hist[j1, 1:4], hist[j1, 4:7], prm)
        _store(snap, j1, hist[j1, 0], x, P)
        t_prev = hist[j1, 0]
        w_m[:] = hist[j1, 1:4]
        f_m[:] = hist[j1, 4:7]
        j = j1
    return status


@njit(cache=True)
def process_batch(hist, snap, meta, fmeta, prm, imu, mocap, status):
    """All IMU rows [t, gyro, accel] first, then all mocap rows [t, p, q], in their order; statuses out."""
    for r in range(imu.shape[0]):
        status[r] = add_imu(hist, snap, meta, prm, imu[r, 0], imu[r, 1:4], imu[r, 4:7])
    for r in range(mocap.shape[0]):
        status[imu.shape[0] + r] = fuse_mocap(hist, snap, meta, fmeta, prm, mocap[r, 0], mocap[r, 1:4],
                                              mocap[r, 4:8])


OUT_T, OUT_P, OUT_V, OUT_Q, OUT_W, OUT_PSTD, OUT_VSTD, OUT_BG, OUT_BA = 0, 1, 4, 7, 11, 14, 17, 20, 23
N_OUT = 26


@njit(cache=True)
def root_output(hist, snap, meta, prm, out):
    """Root-link state from the newest snapshot: out = [t, p_root, v_root, q, w, p_std, v_std, b_g, b_a].

    p_root = p - R r_imu, v_root = v - R (w x r_imu), w = gyro - b_g (newest sample; through the output rate's
    low-pass where P_RP_LPF / P_YAW_LPF > 0: the lab's Dragon IMU plugin low-passes the yaw rate of its CoG rate
    and velocity)."""
    h = meta[M_HEAD]
    R = np.empty((3, 3))
    quat_to_rot(snap[h, 1 + X_Q:1 + X_Q + 4], R)
    w = np.empty(3)
    for i in range(3):
        w[i] = hist[h, H_RATE + i] - snap[h, 1 + X_BG + i]
    r = prm[P_RIMU:P_RIMU + 3]
    wxr = np.array([w[1] * r[2] - w[2] * r[1], w[2] * r[0] - w[0] * r[2], w[0] * r[1] - w[1] * r[0]])
    out[OUT_T] = snap[h, 0]
    for i in range(3):
        rr = R[i, 0] * r[0] + R[i, 1] * r[1] + R[i, 2] * r[2]
        rv = R[i, 0] * wxr[0] + R[i, 1] * wxr[1] + R[i, 2] * wxr[2]
        out[OUT_P + i] = snap[h, 1 + X_P + i] - rr
        out[OUT_V + i] = snap[h, 1 + X_V + i] - rv
        out[OUT_W + i] = w[i]
        out[OUT_PSTD + i] = math.sqrt(max(snap[h, 1 + NX + 10 * i], 0.0))
        out[OUT_VSTD + i] = math.sqrt(max(snap[h, 1 + NX + 10 * (3 + i)], 0.0))
        out[OUT_BG + i] = snap[h, 1 + X_BG + i]
        out[OUT_BA + i] = snap[h, 1 + X_BA + i]
    for i in range(4):
        out[OUT_Q + i] = snap[h, 1 + X_Q + i]


OUT_R, OUT_T_IMU, OUT_T_MOCAP = 26, 35, 36
N_OUT_STATE = 37  # root_output's fields, the rotation (row-major), newest IMU time, last fused mocap capture time
MOCAP_ROW_W = 8   # mocap input row: [t_taken, position, quaternion]
N_IMU_STATUS = 3  # IMU_OK, IMU_OUT_OF_ORDER, IMU_NON_FINITE: step_rows' counts hold the mocap statuses after them


@njit(cache=True)
def state_output(hist, snap, meta, fmeta, prm, out):
    """Everything a RootState needs, into out[:N_OUT_STATE]: once initialised root_output and the rotation matrix
    of its quaternion (row-major, at OUT_R); always the newest IMU sample's time (-inf without one) and the
    capture time of the last fused mocap sample."""
    if meta[M_INIT] == 1:
        root_output(hist, snap, meta, prm, out)
        R = np.empty((3, 3))
        quat_to_rot(out[OUT_Q:OUT_Q + 4], R)
        for i in range(3):
            for j in range(3):
                out[OUT_R + 3 * i + j] = R[i, j]
    out[OUT_T_IMU] = hist[meta[M_HEAD], 0] if meta[M_COUNT] > 0 else -math.inf
    out[OUT_T_MOCAP] = fmeta[F_LAST_MOCAP]


@njit(cache=True)
def step_batch(hist, snap, meta, fmeta, prm, imu, mocap, imu_counts, mocap_counts, out):
    """One tick in one call (each call from Python costs more than a filter step): the IMU rows, then the mocap
    rows, as process_batch, with each status counted (imu_counts[status] += 1, mocap_counts likewise), then
    state_output."""
    for r in range(imu.shape[0]):
        imu_counts[add_imu(hist, snap, meta, prm, imu[r, 0], imu[r, 1:4], imu[r, 4:7])] += 1
    for r in range(mocap.shape[0]):
        mocap_counts[fuse_mocap(hist, snap, meta, fmeta, prm, mocap[r, 0], mocap[r, 1:4], mocap[r, 4:8])] += 1
    state_output(hist, snap, meta, fmeta, prm, out)


@njit(cache=True)
def step_rows(hist, snap, meta, fmeta, prm, rows, n_imu, counts, out):
    """step_batch with the tick's samples in one flat row (n_imu IMU samples [t, gyro, accel] of IMU_ROW_W values,
    then the mocap samples [t_taken, position, quaternion] of MOCAP_ROW_W) and the status counts in one array
    (the IMU statuses, then the mocap ones at N_IMU_STATUS): the same filter steps on the same values in the same
    order, two array arguments fewer and one row array built per tick instead of two."""
    o = 0
    for _ in range(n_imu):
        counts[add_imu(hist, snap, meta, prm, rows[o], rows[o + 1:o + 4], rows[o + 4:o + 7])] += 1
        o += IMU_ROW_W
    while o < rows.shape[0]:
        counts[N_IMU_STATUS + fuse_mocap(hist, snap, meta, fmeta, prm, rows[o], rows[o + 1:o + 4],
                                         rows[o + 4:o + 8])] += 1
        o += MOCAP_ROW_W
    state_output(hist, snap, meta, fmeta, prm, out)
