"""Sensor models: IMU (noise, constant bias), motion capture (noise, latency, dropout) and the ENU/FLU ->
NED/FRD conversion done once at this boundary (fast closed forms, tested against params/frames.py).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from sim_bridge.link_types import PoseSample, WireImuSample

_S = math.sqrt(0.5)


# Small-vector maths in plain floats: numpy's per-call overhead dominates for 3- and 4-vectors.
def quat_mul(a, b) -> tuple:
    """Hamilton product a (x) b of quaternions w, x, y, z."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)


def quat_exp(rotvec) -> tuple:
    """Unit quaternion of a rotation vector."""
    x, y, z = rotvec
    th = math.sqrt(x * x + y * y + z * z)
    if th < 1e-12:
        return (1.0, 0.5 * x, 0.5 * y, 0.5 * z)
    s = math.sin(0.5 * th) / th
    return (math.cos(0.5 * th), s * x, s * y, s * z)


def cross3(a, b) -> tuple:
    a0, a1, a2 = a
    b0, b1, b2 = b
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


def rotate(q, v) -> tuple:
    """Rotate vector v by unit quaternion q (w, x, y, z): v + 2w (u x v) + 2 u x (u x v)."""
    w, x, y, z = q
    u = (x, y, z)
    t = cross3(u, v)
    t = (2 * t[0], 2 * t[1], 2 * t[2])
    c = cross3(u, t)
    return (v[0] + w * t[0] + c[0], v[1] + w * t[1] + c[1], v[2] + w * t[2] + c[2])


def rotate_inverse(q, v) -> tuple:
    """R(q)^T v."""
    return rotate((q[0], -q[1], -q[2], -q[3]), v)


def ned_position(p_enu) -> tuple:
    return (float(p_enu[1]), float(p_enu[0]), -float(p_enu[2]))


def frd_vector(v_flu) -> tuple:
    return (float(v_flu[0]), -float(v_flu[1]), -float(v_flu[2]))


def ned_frd_quat(q_enu_flu) -> tuple:
    """Attitude FLU->ENU to FRD->NED: q_NED<-ENU (x) q (x) q_FLU<-FRD, normalised with w >= 0, where
    q_NED<-ENU = (0, 1/sqrt2, 1/sqrt2, 0) (180 deg about (1, 1, 0)) and q_FLU<-FRD = (0, 1, 0, 0)."""
    w, x, y, z = map(float, q_enu_flu)
    # closed form of the product above
    q = (_S * (w + z), _S * (x + y), _S * (x - y), _S * (w - z))  # (the product's overall sign flipped)
    q = (-q[0], -q[1], -q[2], -q[3]) if q[0] < 0 else q
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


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
        self.gyro_bias = rng.normal(0.0, cfg.gyro_bias, 3).tolist()
        self.accel_bias = rng.normal(0.0, cfg.accel_bias, 3).tolist()

    def sample(self, t: float, gyro_flu, accel_flu, noise_scale: float) -> WireImuSample:
        n0, n1, n2, n3, n4, n5 = self.rng.standard_normal(6).tolist()
        (gb0, gb1, gb2), (ab0, ab1, ab2) = self.gyro_bias, self.accel_bias
        sg, sa = self.cfg.gyro_noise, self.cfg.accel_noise
        g0, g1, g2 = gyro_flu
        a0, a1, a2 = accel_flu
        # written out per axis (runs twice per frame); FLU -> FRD negates y and z
        return WireImuSample(t, (g0 + noise_scale * (gb0 + sg * n0), -(g1 + noise_scale * (gb1 + sg * n1)),
                             -(g2 + noise_scale * (gb2 + sg * n2))),
                         (a0 + noise_scale * (ab0 + sa * n3), -(a1 + noise_scale * (ab1 + sa * n4)),
                          -(a2 + noise_scale * (ab2 + sa * n5))))


class MocapModel:
    """Motion capture of the root marker and scene objects: noisy samples at mocap_hz, delivered after the
    latency (plus any extra latency fault), lost during a dropout window or with the dropout probability."""

    LATENCY_WINDOW = 4096  # samples of realised latency kept (41 s at 100 Hz)

    def __init__(self, cfg: SensorConfig, rng: np.random.Generator, jitter_mean: float = 0.0,
                 stamp_on_arrival: bool = False):
        """jitter_mean > 0: each sample's latency is the configured one plus an exponential delay of that mean
        (network and relay), deliveries kept in order; stamp_on_arrival: the sample is stamped when it reaches
        the flight computer (a relay without time sync, as the lab's: jsk_dragon.md 3.3), not when taken."""
        self.cfg, self.rng = cfg, rng
        self.pending: deque = deque()  # (deliver_time, robot PoseSample, [(object_id, name, PoseSample)])
        self.extra_latency = 0.0
        self.dropout_until = -math.inf
        self.dropped = 0
        self.jitter_mean, self.stamp_on_arrival = float(jitter_mean), bool(stamp_on_arrival)
        # realised latency of the latest LATENCY_WINDOW samples (jitter models only): bounded, a long flight
        # must not grow it by one entry per sample
        self.latencies: deque = deque(maxlen=self.LATENCY_WINDOW)

    def _noisy(self, t: float, pos_enu, q_enu, noise_scale: float, n) -> PoseSample:
        """The pose with its noise from the 6 standard normals n (position x, y, z; attitude x, y, z)."""
        n0, n1, n2, n3, n4, n5 = n
        sp, sa = self.cfg.mocap_position_noise, self.cfg.mocap_attitude_noise
        x, y, z = pos_enu
        # attitude: a body-frame perturbation; position: ENU -> NED written out, (y, x, -z)
        q = quat_mul(q_enu, quat_exp((sa * (n3 * noise_scale), sa * (n4 * noise_scale), sa * (n5 * noise_scale))))
        return PoseSample(t, (float(y + sp * (n1 * noise_scale)), float(x + sp * (n0 * noise_scale)),
                              -float(z + sp * (n2 * noise_scale))), ned_frd_quat(q))

    def draw(self, t: float, n_objects: int):
        """The random part of the sample taken at t, in the stream's order: lost or not, its delivery time (the
        latency's jitter), then 6 standard normals per pose (robot, then each object). None if it is lost;
        else (deliver time, stamp, normals)."""
        lost = self.rng.random() < self.cfg.mocap_dropout_prob
        if t < self.dropout_until or lost:
            self.dropped += 1
            return None
        deliver = t + self.cfg.mocap_latency + self.extra_latency
        if self.jitter_mean > 0.0:
            deliver += self.rng.exponential(self.jitter_mean)
            if self.pending and deliver < self.pending[-1][0]:
                deliver = self.pending[-1][0]  # one stream: a sample never overtakes the one before it
            self.latencies.append(deliver - t)
        stamp = deliver if self.stamp_on_arrival else t
        return deliver, stamp, self.rng.standard_normal(6 * (1 + n_objects))

    def sample(self, t: float, robot_pose, object_poses, noise_scale: float) -> None:
        drawn = self.draw(t, len(object_poses))
        if drawn is None:
            return
        deliver, stamp, normals = drawn
        n = normals.tolist()
        robot = self._noisy(stamp, robot_pose[0], robot_pose[1], noise_scale, n[:6])
        objs = [(k, name, self._noisy(stamp, p, q, noise_scale, n[6 + 6 * k:12 + 6 * k]))
                for k, (name, p, q) in enumerate(object_poses)]
        self.pending.append((deliver, robot, objs))

    def deliver(self, now: float):
        """Samples that have become available by `now`, oldest first."""
        out = []
        while self.pending and self.pending[0][0] <= now + 1e-9:
            out.append(self.pending.popleft())
        return out


class BoardImu:
    """The flight-controller board's IMU as the flight stack receives it (realistic profile): the chip's digital
    low-pass (first order at its 3 dB bandwidth, run at the output rate), white noise of the datasheet density
    over the filter's noise bandwidth (pi/2 f_3dB), a turn-on bias plus a random walk, and the fans' imbalance
    vibration at each rotor's own frequency, attenuated by the low-pass at that frequency and then sampled at
    the output rate (so it aliases as on the board). Reported FRD; s = the noise-scale fault factor.

    Vibration (ISO 1940-1): a rotor of mass m_r balanced to grade G has e w = G, so it shakes the robot (mass M)
    with m_r G w / M at w = 2 pi f_max sqrt(F / F_max) (rotor speed ~ sqrt(thrust)).
    """

    def __init__(self, spec: dict, rng: np.random.Generator, gyro_bias, accel_bias, n_fans: int,
                 robot_mass: float, fan_max_thrust: float, max_speed_hz: float):
        self.rng = rng
        self.dt = 1.0 / spec["rate_hz"]
        self.alpha_g = 1.0 - math.exp(-2.0 * math.pi * spec["gyro_lpf_hz"] * self.dt)
        self.alpha_a = 1.0 - math.exp(-2.0 * math.pi * spec["accel_lpf_hz"] * self.dt)
        self.gyro_lpf_hz, self.accel_lpf_hz = spec["gyro_lpf_hz"], spec["accel_lpf_hz"]
        self.sigma_g = spec["gyro_noise_density"] * math.sqrt(0.5 * math.pi * spec["gyro_lpf_hz"])
        self.sigma_a = spec["accel_noise_density"] * math.sqrt(0.5 * math.pi * spec["accel_lpf_hz"])
        self.rw_g = spec["gyro_random_walk"] * math.sqrt(self.dt)
        self.rw_a = spec["accel_random_walk"] * math.sqrt(self.dt)
        self.bias = np.concatenate([np.asarray(gyro_bias, float), np.asarray(accel_bias, float)])
        self.vib_gain = spec["rotor_mass_kg"] * spec["balance_grade_mm_s"] * 1e-3 / robot_mass  # x w -> m/s^2
        self.gyro_vib_ratio = spec["gyro_vibration_ratio"]
        self.f_max, self.fan_fmax = max_speed_hz, fan_max_thrust
        self.phase = rng.uniform(0.0, 2.0 * math.pi, n_fans)
        d = rng.standard_normal((n_fans, 3))
        self.vib_dir = d / np.linalg.norm(d, axis=1, keepdims=True)  # each fan's shaking direction (board frame)
        self.filtered = None
        self.sign = np.array([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])  # FLU -> FRD
        # per-sample constants (gyro x3, accel x3)
        self._alpha = np.array([self.alpha_g] * 3 + [self.alpha_a] * 3)
        self._sigma = np.array([self.sigma_g] * 3 + [self.sigma_a] * 3)
        self._rw = np.array([self.rw_g] * 3 + [self.rw_a] * 3)
        self._two_pi_dt = 2.0 * math.pi * self.dt
        self._amp_per_hz = 2.0 * math.pi * self.vib_gain
        self._inv_fa2, self._inv_fg2 = self.accel_lpf_hz ** -2, self.gyro_lpf_hz ** -2
        self._alpha_t, self._sigma_t, self._rw_t = self._alpha.tolist(), self._sigma.tolist(), self._rw.tolist()

    def rotor_hz(self, fan_thrust) -> np.ndarray:
        return self.f_max * np.sqrt(np.maximum(np.asarray(fan_thrust, float), 0.0) * (1.0 / self.fan_fmax))

    def vibration(self, fan_thrust) -> tuple[np.ndarray, np.ndarray]:
        """Advance the rotor phases by one sample; board acceleration (3,) and rate (3,) vibration, FLU."""
        f = self.rotor_hz(fan_thrust)
        ph = self.phase
        ph += self._two_pi_dt * f
        np.mod(ph, 2.0 * math.pi, out=ph)
        amp = self._amp_per_hz * f  # m/s^2 before the low-pass
        ff = f * f
        acc = np.sin(ph) * amp / np.sqrt(1.0 + ff * self._inv_fa2)  # the low-pass at each rotor frequency
        gyr = np.cos(ph) * amp * self.gyro_vib_ratio / np.sqrt(1.0 + ff * self._inv_fg2)
        return acc @ self.vib_dir, gyr @ self.vib_dir

    def sample(self, t: float, gyro_flu, accel_flu, fan_thrust, noise_scale: float) -> WireImuSample:
        """One output sample. The 6-vector and per-fan arithmetic is written out in plain floats (numpy's call
        overhead dominates on 6 and 8 elements: this runs twice per frame); the operations and their order are
        those of `sample_reference` (tested bit for bit), only the fan sums stay numpy matmuls (BLAS order)."""
        if self.filtered is None:
            self.filtered = np.array((*gyro_flu, *accel_flu), dtype=float)
            fil = self.filtered.tolist()
        else:
            fil = self.filtered.tolist()
            al = self._alpha_t
            fil = [f + al[i] * (float(x) - f) for i, (f, x) in enumerate(zip(fil, (*gyro_flu, *accel_flu)))]
            self.filtered[:] = fil
        n = self.rng.standard_normal(12).tolist()
        rw, sig = self._rw_t, self._sigma_t
        bias = [b + rw[i] * n[6 + i] for i, b in enumerate(self.bias.tolist())]
        self.bias[:] = bias
        # the fans' vibration (as `vibration`)
        f_max, inv_fmax, c_ph, two_pi = self.f_max, 1.0 / self.fan_fmax, self._two_pi_dt, 2.0 * math.pi
        amp_hz, ratio, ia2, ig2 = self._amp_per_hz, self.gyro_vib_ratio, self._inv_fa2, self._inv_fg2
        sin, cos, sqrt = math.sin, math.cos, math.sqrt
        ph = self.phase.tolist()
        acc, gyr = [], []
        for i, F in enumerate(np.asarray(fan_thrust, dtype=float).tolist()):
            f = f_max * sqrt((F if F > 0.0 else 0.0) * inv_fmax)
            p = ph[i] = (ph[i] + c_ph * f) % two_pi
            amp = amp_hz * f
            ff = f * f
            acc.append(sin(p) * amp / sqrt(1.0 + ff * ia2))
            gyr.append(cos(p) * amp * ratio / sqrt(1.0 + ff * ig2))
        self.phase[:] = ph
        va = (np.array(acc) @ self.vib_dir).tolist()
        vg = (np.array(gyr) @ self.vib_dir).tolist()
        e = [bias[i] + sig[i] * n[i] for i in range(6)]
        s = noise_scale
        return WireImuSample(t, (fil[0] + s * (e[0] + vg[0]), -(fil[1] + s * (e[1] + vg[1])),
                             -(fil[2] + s * (e[2] + vg[2]))),
                         (fil[3] + s * (e[3] + va[0]), -(fil[4] + s * (e[4] + va[1])),
                          -(fil[5] + s * (e[5] + va[2]))))

    def sample_reference(self, t: float, gyro_flu, accel_flu, fan_thrust, noise_scale: float) -> WireImuSample:
        """`sample` in plain numpy (the straightforward form; the oracle of the fast path in the tests)."""
        truth = np.array((*gyro_flu, *accel_flu), dtype=float)
        fil = self.filtered
        if fil is None:
            fil = self.filtered = truth
        else:
            fil += self._alpha * (truth - fil)
        n = self.rng.standard_normal(12)
        self.bias += self._rw * n[6:]
        vib_a, vib_g = self.vibration(fan_thrust)
        err = self.bias + self._sigma * n[:6]
        err[:3] += vib_g
        err[3:] += vib_a
        g0, g1, g2, a0, a1, a2 = ((fil + noise_scale * err) * self.sign).tolist()
        return WireImuSample(t, (g0, g1, g2), (a0, a1, a2))
