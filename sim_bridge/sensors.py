"""Sensor models: IMU (noise, constant bias), motion capture (noise, latency, dropout) and the ENU/FLU ->
NED/FRD conversion done once at this boundary (fast closed forms, tested against params/frames.py).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from sim_bridge.link_types import ImuSample, PoseSample

_S = math.sqrt(0.5)
_Q_ENU_TO_NED = np.array([0.0, _S, _S, 0.0])  # 180 deg about (1, 1, 0)/sqrt 2: (x, y, z) -> (y, x, -z)
_Q_FRD_TO_FLU = np.array([0.0, 1.0, 0.0, 0.0])  # 180 deg about x


def quat_mul(a, b) -> np.ndarray:
    """Hamilton product a (x) b of quaternions w, x, y, z."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def quat_exp(rotvec) -> np.ndarray:
    """Unit quaternion of a rotation vector."""
    th = math.sqrt(float(rotvec[0] ** 2 + rotvec[1] ** 2 + rotvec[2] ** 2))
    if th < 1e-12:
        return np.array([1.0, 0.5 * rotvec[0], 0.5 * rotvec[1], 0.5 * rotvec[2]])
    s = math.sin(0.5 * th) / th
    return np.array([math.cos(0.5 * th), s * rotvec[0], s * rotvec[1], s * rotvec[2]])


def cross3(a, b) -> np.ndarray:
    """a x b for 3-vectors (np.cross costs ~50 us per call for this size)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def ned_position(p_enu) -> np.ndarray:
    return np.array([p_enu[1], p_enu[0], -p_enu[2]])


def frd_vector(v_flu) -> np.ndarray:
    return np.array([v_flu[0], -v_flu[1], -v_flu[2]])


def ned_frd_quat(q_enu_flu) -> np.ndarray:
    """Attitude FLU->ENU to FRD->NED: q_NED<-ENU (x) q (x) q_FLU<-FRD, normalised with w >= 0."""
    q = quat_mul(quat_mul(_Q_ENU_TO_NED, q_enu_flu), _Q_FRD_TO_FLU)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def rotate(q, v) -> np.ndarray:
    """Rotate vector v by unit quaternion q."""
    w, x, y, z = q
    u = np.array([x, y, z])
    t = 2.0 * cross3(u, v)
    return v + w * t + cross3(u, t)


@dataclass(frozen=True)
class SensorConfig:
    """Sensor rates and error models (defaults: paper's mocap 100 Hz, 1 mm / 1 mrad; IMU as a MEMS board)."""
    imu_hz: float = 200.0
    gyro_noise: float = 2e-3  # rad/s, white, per sample
    gyro_bias: float = 5e-3  # rad/s, std dev of the constant per-run bias
    accel_noise: float = 2e-2  # m/s^2
    accel_bias: float = 5e-2  # m/s^2
    mocap_hz: float = 100.0
    mocap_position_noise: float = 1e-3  # m
    mocap_attitude_noise: float = 1e-3  # rad
    mocap_latency: float = 0.0  # s
    mocap_dropout_prob: float = 0.0  # probability that a sample is lost
    battery_hz: float = 10.0
    battery_voltage_noise: float = 0.005  # V

    def __post_init__(self):
        for name, lo, hi in [("imu_hz", 1.0, 20000.0), ("mocap_hz", 1.0, 2000.0), ("battery_hz", 0.1, 1000.0),
                             ("gyro_noise", 0, 10), ("gyro_bias", 0, 10), ("accel_noise", 0, 100),
                             ("accel_bias", 0, 100), ("mocap_position_noise", 0, 1), ("mocap_attitude_noise", 0, 1),
                             ("mocap_latency", 0, 1), ("mocap_dropout_prob", 0, 1), ("battery_voltage_noise", 0, 10)]:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"sensor option {name}={v!r} is invalid; allowed: a number in [{lo}, {hi}]")


class ImuModel:
    """gyro = w + s (b_g + n_g), accel = f + s (b_a + n_a) on the flight-controller site, reported FRD; s is the
    noise-scale fault factor (0 = perfect sensors)."""

    def __init__(self, cfg: SensorConfig, rng: np.random.Generator):
        self.cfg, self.rng = cfg, rng
        self.gyro_bias = rng.normal(0.0, cfg.gyro_bias, 3)
        self.accel_bias = rng.normal(0.0, cfg.accel_bias, 3)

    def sample(self, t: float, gyro_flu, accel_flu, noise_scale: float) -> ImuSample:
        n = self.rng.standard_normal(6)
        g = gyro_flu + noise_scale * (self.gyro_bias + self.cfg.gyro_noise * n[:3])
        a = accel_flu + noise_scale * (self.accel_bias + self.cfg.accel_noise * n[3:])
        return ImuSample(t, frd_vector(g), frd_vector(a))


class MocapModel:
    """Motion capture of the root marker and scene objects: noisy samples at mocap_hz, delivered after the
    latency (plus any extra latency fault), lost during a dropout window or with the dropout probability."""

    def __init__(self, cfg: SensorConfig, rng: np.random.Generator):
        self.cfg, self.rng = cfg, rng
        self.pending: deque = deque()  # (deliver_time, robot PoseSample, [(object_id, name, PoseSample)])
        self.extra_latency = 0.0
        self.dropout_until = -math.inf
        self.dropped = 0

    def _noisy(self, t: float, pos_enu, q_enu, noise_scale: float) -> PoseSample:
        n = self.rng.standard_normal(6) * noise_scale
        p = pos_enu + self.cfg.mocap_position_noise * n[:3]
        q = quat_mul(q_enu, quat_exp(self.cfg.mocap_attitude_noise * n[3:]))  # body-frame perturbation
        return PoseSample(t, ned_position(p), ned_frd_quat(q))

    def sample(self, t: float, robot_pose, object_poses, noise_scale: float) -> None:
        lost = self.rng.random() < self.cfg.mocap_dropout_prob
        if t < self.dropout_until or lost:
            self.dropped += 1
            return
        robot = self._noisy(t, robot_pose[0], robot_pose[1], noise_scale)
        objs = [(k, name, self._noisy(t, p, q, noise_scale)) for k, (name, p, q) in enumerate(object_poses)]
        self.pending.append((t + self.cfg.mocap_latency + self.extra_latency, robot, objs))

    def deliver(self, now: float):
        """Samples that have become available by `now`, oldest first."""
        out = []
        while self.pending and self.pending[0][0] <= now + 1e-9:
            out.append(self.pending.popleft())
        return out
