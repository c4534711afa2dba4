"""Servo driver: joint and gimbal angles (rad) <-> servo counts, limits, torque enable, state decoding.

Counts (reference/jsk_dragon.md section 1.7, docs/sitl_protocol.md): count = count_zero + angle / count_scale,
rounded to the nearest integer, so a round trip is exact to within count_scale / 2. Servo order: the joints in
joint order [q1_pitch, q1_yaw, q2_pitch, ...], then (roll, pitch) of each link's gimbal. Load is reported in the
servo's torque units: torque = load * torque_scale.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from params.robot_description import RobotDescription

from .types import SensorError, ServoStates

INT16_MIN, INT16_MAX = -32768, 32767
SERVO_ERROR_STUCK, SERVO_ERROR_OVERLOAD = 1, 2


class ServoDriver:
    def __init__(self, desc: RobotDescription):
        self.n_joints = desc.n_joints
        self.n_gimbals = desc.n_links
        self.n_servo = self.n_joints + 2 * self.n_gimbals
        js, gs = desc.joint_servo, desc.gimbal_servo
        nj, ng = self.n_joints, 2 * self.n_gimbals
        self.count_scale = np.array([js.count_scale] * nj + [gs.count_scale] * ng)
        self.count_zero = np.array([js.count_zero] * nj + [gs.count_zero] * ng, dtype=float)
        self.torque_scale = np.array([js.torque_scale] * nj + [gs.torque_scale] * ng)
        lims = [lim for j in desc.joints for lim in (j.pitch_limit, j.yaw_limit)]
        lims += [lim for l in desc.links for lim in (l.gimbal.roll_limit, l.gimbal.pitch_limit)]
        self.lower = np.array([lo for lo, _ in lims])
        self.upper = np.array([hi for _, hi in lims])
        lo_c = self.count_zero + self.lower / self.count_scale
        hi_c = self.count_zero + self.upper / self.count_scale
        if lo_c.min() < INT16_MIN or hi_c.max() > INT16_MAX:
            raise ValueError("ServoDriver: the description's limits do not fit int16 servo counts")
        self.clamped = np.zeros(self.n_servo, dtype=bool)  # which targets the last command clamped
        self.all_enabled_mask = (1 << self.n_servo) - 1
        # servo order -> (q, phi, theta) as index arrays: one fancy-indexing copy per part
        self._split_index = (np.arange(nj), np.arange(nj, self.n_servo, 2), np.arange(nj + 1, self.n_servo, 2))
        self._counts = np.zeros(self.n_servo, dtype=np.int64)  # kernel outputs, copied out on success
        self._clamped = np.zeros(self.n_servo, dtype=bool)
        zeros, ones = np.zeros(self.n_servo), np.ones(self.n_servo)
        self._state_offset = np.concatenate([self.count_zero, zeros, zeros])  # decode_state's [angle, vel, torque]
        self._state_scale = np.concatenate([self.count_scale, ones, self.torque_scale])
        # compile (or load from the cache) the kernel now, not in the first control tick
        _counts_kernel(np.zeros(nj), np.zeros(self.n_gimbals), np.zeros(self.n_gimbals), self.lower, self.upper,
                       self.count_zero, self.count_scale, self._counts, self._clamped)

    # ------------------------------------------------------------------------------------------ commands
    def _checked(self, q, phi, theta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, phi, theta) as float arrays; ValueError unless their lengths are n_joints, n_gimbals, n_gimbals."""
        q, phi, theta = np.asarray(q, dtype=float), np.asarray(phi, dtype=float), np.asarray(theta, dtype=float)
        if q.shape != (self.n_joints,) or phi.shape != (self.n_gimbals,) or theta.shape != (self.n_gimbals,):
            raise ValueError(f"ServoDriver: angle shapes q{q.shape} phi{phi.shape} theta{theta.shape}; allowed: "
                             f"q ({self.n_joints},), phi and theta ({self.n_gimbals},)")
        return q, phi, theta

    def pack_angles(self, q, phi, theta) -> np.ndarray:
        """Servo-order vector [q..., phi1, theta1, phi2, theta2, ...]; ValueError on wrong length or NaN."""
        q, phi, theta = self._checked(q, phi, theta)
        out = np.empty(self.n_servo)
        out[:self.n_joints] = q
        out[self.n_joints::2] = phi
        out[self.n_joints + 1::2] = theta
        if not np.all(np.isfinite(out)):
            raise ValueError(f"ServoDriver: non-finite servo target {out.tolist()}")
        return out

    def split_angles(self, angles) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Servo-order vector -> (q, phi, theta) (fresh arrays)."""
        a = np.asarray(angles, dtype=float)
        iq, iphi, itheta = self._split_index
        return a[iq], a[iphi], a[itheta]

    def clamp_angles(self, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(angles clipped to the description's limits, mask of servos that were clipped)."""
        clipped = np.clip(angles, self.lower, self.upper)
        return clipped, clipped != angles

    def counts_from_angles(self, q, phi, theta) -> np.ndarray:
        """Servo targets in counts (int64 array, servo order), clamped to the limits; `self.clamped` says which.

        One kernel call doing what rint(count_zero + clamp_angles(pack_angles(...)) / count_scale) does (the
        tests compare): a dozen numpy calls on 14-element vectors cost several times the arithmetic."""
        self._convert(q, phi, theta)
        return self._counts.copy()

    def counts_list(self, q, phi, theta) -> list[int]:
        """`counts_from_angles` as a list of Python ints (what the wire packer takes; the SITL write's path)."""
        self._convert(q, phi, theta)
        return self._counts.tolist()

    def convert(self, q, phi, theta) -> None:
        """`counts_from_angles` into the driver's own count buffer `_counts` (the SITL write packs from there)."""
        self._convert(q, phi, theta)

    def _convert(self, q, phi, theta) -> None:
        q, phi, theta = self._checked(q, phi, theta)
        if not _counts_kernel(q, phi, theta, self.lower, self.upper, self.count_zero, self.count_scale,
                              self._counts, self._clamped):
            self.pack_angles(q, phi, theta)  # raises the non-finite error
        self.clamped = self._clamped.copy()

    def angles_from_counts(self, counts) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, phi, theta) in radians from servo-order counts."""
        c = np.asarray(counts, dtype=float)
        if c.shape != (self.n_servo,):
            raise ValueError(f"ServoDriver: counts shape {c.shape}; allowed: ({self.n_servo},)")
        return self.split_angles((c - self.count_zero) * self.count_scale)

    def torque_enable_mask(self, joints=True, gimbals=True) -> int:
        """Bitmask (bit i = servo i) from a bool or a per-servo bool sequence for the joints and the gimbals
        (gimbals in servo order: roll, pitch per link)."""
        jf = np.broadcast_to(np.asarray(joints, dtype=bool), (self.n_joints,))
        gf = np.broadcast_to(np.asarray(gimbals, dtype=bool), (2 * self.n_gimbals,))
        mask = 0
        for i, on in enumerate(np.concatenate([jf, gf])):
            if on:
                mask |= 1 << i
        return mask

    # ------------------------------------------------------------------------------------------- states
    def decode_state(self, msg) -> ServoStates:
        """DRAGON_SERVO_STATE -> ServoStates (angles rad, torque N m). SensorError on a wrong servo count or
        non-finite values."""
        return self.decode_state_fields(msg.time_usec, msg.n_servo, msg.position, msg.velocity, msg.load, msg.error)

    def decode_state_fields(self, time_usec, n_servo, position, velocity, load, error) -> ServoStates:
        """`decode_state` on the message's fields (sequences for the arrays; the SITL link's fast path passes
        them straight from the wire)."""
        if n_servo != self.n_servo:
            raise SensorError(f"DRAGON_SERVO_STATE: n_servo {n_servo}; allowed: {self.n_servo}")
        n = self.n_servo
        vel = velocity[:n]
        if not all(map(math.isfinite, vel)):
            raise SensorError(f"DRAGON_SERVO_STATE: non-finite velocity {[float(v) for v in vel]}")
        # one conversion and two in-place operations for all three: (counts - zero) * scale, velocity (- 0, * 1:
        # unchanged), load * torque_scale; the three are views of the sample's own buffer
        values = np.array([*position[:n], *vel, *load[:n]], dtype=float)
        values -= self._state_offset
        values *= self._state_scale
        angle, velocity, torque = values[:n], values[n:2 * n], values[2 * n:]
        return ServoStates(time_usec * 1e-6, angle, velocity, torque, np.array(error[:n], dtype=np.uint8))


@njit(cache=True)
def _counts_kernel(q, phi, theta, lower, upper, zero, scale, counts, clamped) -> bool:
    """Servo order [q..., phi_i, theta_i ...], clip to [lower, upper], counts = rint(zero + angle / scale), and
    which were clipped, into `counts` and `clamped`; False (outputs undefined) if any angle is not finite."""
    nj, n = q.shape[0], counts.shape[0]
    for i in range(n):
        k = i - nj
        a = q[i] if k < 0 else (phi[k // 2] if k % 2 == 0 else theta[k // 2])
        if not math.isfinite(a):
            return False
        c = min(max(a, lower[i]), upper[i])
        clamped[i] = c != a
        counts[i] = np.rint(zero[i] + c / scale[i])
    return True
