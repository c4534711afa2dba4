"""Compiled (numba) loops of the bridge's per-frame actuator and servo-state arithmetic.

Each replaces a dozen numpy calls on 8- to 24-element vectors, where numpy's per-call overhead, not the
arithmetic, was the cost. They do the same IEEE operations in the same order as the numpy/Python they replace
(no fastmath, so no reassociation or fused multiply-adds): the results are bit for bit those of the reference
implementations in the tests. `cache=True`: compiled once per machine (NUMBA_CACHE_DIR, else __pycache__).
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def esc_thrust(duty, armed, pwm_table, x_table, rpoly, rdpoly, idle, dmax, scale, fan_scale, out):
    """out[j] = thrust of fan j [N] (hardware.EscThrustMap.thrust times the rotor-loss scale); 0 if not armed.
    Inversion of pwm%(x): table look-up (bisect right), linear interpolation, two Newton steps."""
    c0 = rpoly[rpoly.shape[0] - 1]
    last = pwm_table.shape[0] - 2
    for j in range(duty.shape[0]):
        d = duty[j]
        target = 100.0 * (dmax if dmax < d else d)
        if not armed or d <= idle or target <= c0:
            out[j] = 0.0
            continue
        k = np.searchsorted(pwm_table, target, side="right") - 1
        k = 0 if k < 0 else (last if k > last else k)
        p0 = pwm_table[k]
        x = x_table[k] + (x_table[k + 1] - x_table[k]) * (target - p0) / (pwm_table[k + 1] - p0)
        for _ in range(2):
            f = 0.0
            for c in rpoly:
                f = f * x + c
            g = 0.0
            for c in rdpoly:
                g = g * x + c
            x -= (f - target) / g
        out[j] = scale * (0.0 if x < 0.0 else x) * fan_scale[j]


@njit(cache=True)
def add_noise_rows(thrust, noise, noise_std, out):
    """out[i, j] = thrust[j] + noise_std * noise[i, j]: fan thrust targets of each physics step."""
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            out[i, j] = thrust[j] + noise_std * noise[i, j]


@njit(cache=True)
def slew_period(setpoint, target, neg_slew, slew, enabled, angles, out):
    """A constant target approached at the speed limit over the period, step by step:
    out[i, s] = sp[s] + clip(target[s] - sp[s], neg_slew[i, s], slew[i, s]) from sp = the setpoint (a limp
    servo's: its measured angle); then setpoint[s] = out[-1, s] (limp: the angle), in place."""
    last = out.shape[0] - 1
    for s in range(out.shape[1]):
        sp = setpoint[s] if enabled[s] else angles[s]
        for i in range(out.shape[0]):
            d = target[s] - sp
            lo, hi = neg_slew[i, s], slew[i, s]
            d = lo if d < lo else d
            d = hi if d > hi else d
            out[i, s] = sp + d
        setpoint[s] = out[last, s] if enabled[s] else angles[s]


@njit(cache=True)
def servo_target_angles(counts, zero, scale, lo, hi):
    """Servo target counts -> angles [rad] within the joint range: clip((counts - zero) scale, lo, hi)."""
    out = np.empty(counts.shape[0])
    for s in range(counts.shape[0]):
        a = (float(counts[s]) - zero[s]) * scale[s]
        a = lo[s] if a < lo[s] else a
        out[s] = hi[s] if a > hi[s] else a
    return out


@njit(cache=True)
def servo_report(qpos, qvel, force, qadr, vadr, act, scale, zero, torque_scale, overload, stuck):
    """What the servos report, in wire units: position counts, velocity [rad/s], load counts (both saturated
    to int16), error codes (0 ok, 1 stuck, 2 load at the torque limit)."""
    n = qadr.shape[0]
    counts = np.empty(n, dtype=np.int16)
    vel = np.empty(n)
    load = np.empty(n, dtype=np.int16)
    error = np.empty(n, dtype=np.uint8)
    for s in range(n):
        c = np.rint(qpos[qadr[s]] / scale[s]) + zero[s]
        counts[s] = np.int16(-32768.0 if c < -32768.0 else (32767.0 if c > 32767.0 else c))
        vel[s] = qvel[vadr[s]]
        tau = force[act[s]]
        ld = np.rint(tau / torque_scale[s])
        load[s] = np.int16(-32768.0 if ld < -32768.0 else (32767.0 if ld > 32767.0 else ld))
        error[s] = 1 if stuck[s] else (2 if abs(tau) >= overload[s] else 0)
    return counts, vel, load, error


@njit(cache=True)
def _cross3(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True)
def imu_truth(qpos, qvel, qacc, qa, va, gravity, r):
    """(gyro, specific force) at the point r of the root body, root frame FLU (backend.MujocoBackend.imu_truth):
    f = R^T (a_0 - g) + alpha x r + w x (w x r), R^T v = v + 2w (u x v) + 2 u x (u x v) with u = -q_xyz."""
    wx, wy, wz = qvel[va + 3], qvel[va + 4], qvel[va + 5]
    v0, v1, v2 = qacc[va] - gravity[0], qacc[va + 1] - gravity[1], qacc[va + 2] - gravity[2]
    qw, u0, u1, u2 = qpos[qa + 3], -qpos[qa + 4], -qpos[qa + 5], -qpos[qa + 6]
    t0, t1, t2 = _cross3(u0, u1, u2, v0, v1, v2)
    t0, t1, t2 = 2 * t0, 2 * t1, 2 * t2
    c0, c1, c2 = _cross3(u0, u1, u2, t0, t1, t2)
    a0, a1, a2 = _cross3(qacc[va + 3], qacc[va + 4], qacc[va + 5], r[0], r[1], r[2])
    e0, e1, e2 = _cross3(wx, wy, wz, r[0], r[1], r[2])
    b0, b1, b2 = _cross3(wx, wy, wz, e0, e1, e2)
    return ((wx, wy, wz), (v0 + qw * t0 + c0 + a0 + b0, v1 + qw * t1 + c1 + a1 + b1,
                           v2 + qw * t2 + c2 + a2 + b2))
