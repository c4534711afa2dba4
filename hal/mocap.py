"""Motion-capture driver: ODOMETRY / ATT_POS_MOCAP (NED, FRD) -> MocapSample (ENU, FLU), with stream health.

Frames (reference/mavlink.md section 2.13, params/frames.py): position ENU = (y, x, -z) of NED; attitude
R_enu_flu = T_enu_ned R_ned_frd T_frd_flu. The stamp is the time the pose was taken (docs/sitl_protocol.md), so
the estimator can fuse it at that time. Health (after the lab's mocap plugin: health_timeout, jump rejection,
reference/jsk_dragon.md section 3.3): rate over a recent window, age of the newest sample, and a jump flag held
for a while after a position or attitude step larger than the motion allowed since the previous sample.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from params.rotation import quat_angle

from .types import MocapSample, ObjectPose, SensorError

MAV_FRAME_LOCAL_NED, MAV_FRAME_BODY_FRD, MAV_FRAME_LOCAL_FRD = 1, 12, 20
MAX_POSITION_M = 1e4  # farther than any mocap volume: garbage


def quat_ned_frd_to_enu_flu(w: float, x: float, y: float, z: float) -> np.ndarray:
    """Closed form of params.frames.quat_ned_frd_to_enu_flu (the tests check it against that, the convention's
    authority), at a tenth of its cost: q_enu_flu = q_a (x) q (x) q_b with q_a = (0, s, s, 0) (pi about the
    NE diagonal) and q_b = (0, 1, 0, 0) (pi about x), s = sqrt(1/2), gives s (w + z, x + y, x - y, w - z);
    sign chosen so that w >= 0 like frames.rot_to_quat."""
    return np.array(_quat_ned_frd_to_enu_flu(w, x, y, z))


def _quat_ned_frd_to_enu_flu(w: float, x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """`quat_ned_frd_to_enu_flu` as plain floats."""
    s = _SQRT_HALF if w + z >= 0.0 else -_SQRT_HALF
    return s * (w + z), s * (x + y), s * (x - y), s * (w - z)


_SQRT_HALF = math.sqrt(0.5)


def pose_from_ned(position_ned, q_ned_frd, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Validate and convert a NED position and FRD->NED quaternion to ENU and FLU->ENU (unit, w >= 0)."""
    pose = pose_floats(position_ned, q_ned_frd, what)
    return np.array(pose[:3]), np.array(pose[3:])


def pose_floats(position_ned, q_ned_frd, what: str) -> tuple[float, ...]:
    """`pose_from_ned` as 7 plain floats: ENU position, then the FLU->ENU quaternion (w, x, y, z)."""
    try:
        px, py, pz = map(float, position_ned)
        qw, qx, qy, qz = map(float, q_ned_frd)
    except (TypeError, ValueError):
        raise SensorError(f"{what}: malformed pose p={position_ned!r} q={q_ned_frd!r}") from None
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    # one test accepts exactly the good poses (a NaN or inf fails a comparison or makes n fail its own);
    # `_refuse_pose` finds the reason in the original order of the checks
    if not (-MAX_POSITION_M <= px <= MAX_POSITION_M and -MAX_POSITION_M <= py <= MAX_POSITION_M
            and -MAX_POSITION_M <= pz <= MAX_POSITION_M and 0.9 <= n <= 1.1):  # n far from 1: corrupted
        _refuse_pose((px, py, pz), (qw, qx, qy, qz), n, what)
    # NED -> ENU is (y, x, -z) (params.frames.vec_ned_to_enu)
    return (py, px, -pz) + _quat_ned_frd_to_enu_flu(qw / n, qx / n, qy / n, qz / n)


def _refuse_pose(p: tuple, q: tuple, n: float, what: str) -> None:
    """Raise the SensorError for a pose that failed the checks of `pose_floats`."""
    if not all(map(math.isfinite, p + q)):
        raise SensorError(f"{what}: non-finite pose p={list(p)} q={list(q)}")
    if max(map(abs, p)) > MAX_POSITION_M:
        raise SensorError(f"{what}: position {list(p)} m is out of range; allowed: |x|,|y|,|z| <= "
                          f"{MAX_POSITION_M}")
    raise SensorError(f"{what}: quaternion {list(q)} has norm {n:.3f}; allowed: 1 +- 0.1")


@dataclass(frozen=True, slots=True)
class MocapHealth:
    rate_hz: float
    age_s: float
    jump: bool
    healthy: bool


class MocapDriver:
    """Decodes the root link's mocap stream and tracks its health.

    max_age: newest sample older than this (s) -> unhealthy; min_rate: rate below this (Hz) -> unhealthy;
    jump_distance (m) / jump_angle (rad): a step larger than this plus max_speed (m/s) / max_rate (rad/s)
    times the time since the previous sample is a jump; a jump keeps `jump` set for jump_hold s.
    """

    def __init__(self, max_age: float = 0.1, min_rate: float = 50.0, jump_distance: float = 0.1,
                 jump_angle: float = 0.3, max_speed: float = 3.0, max_rate: float = 10.0,
                 jump_hold: float = 0.5, rate_window: float = 0.5):
        for name, v in (("max_age", max_age), ("min_rate", min_rate), ("jump_distance", jump_distance),
                        ("jump_angle", jump_angle), ("max_speed", max_speed), ("max_rate", max_rate),
                        ("jump_hold", jump_hold), ("rate_window", rate_window)):
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"MocapDriver: {name}={v!r}; allowed: a finite number >= 0")
        self.max_age, self.min_rate, self.jump_hold, self.rate_window = max_age, min_rate, jump_hold, rate_window
        self.jump_distance, self.jump_angle, self.max_speed, self.max_rate = jump_distance, jump_angle, max_speed, max_rate
        self.reset()

    def reset(self) -> None:
        """Forget the stream (a new run of the source): no samples, no jumps."""
        self._times: deque[float] = deque()
        self._last: tuple | None = None  # (t_taken, ENU position, quaternion) of the newest sample, floats
        self._last_jump_t = -math.inf
        self.jumps = 0

    def decode(self, msg) -> MocapSample:
        """ODOMETRY (frame LOCAL_NED or LOCAL_FRD, child BODY_FRD, quality >= 0) or ATT_POS_MOCAP -> MocapSample.

        SensorError (state unchanged) on a wrong frame, failed quality, garbage values or a stamp not newer
        than the previous sample's."""
        kind = msg.get_type()
        if kind == "ODOMETRY":
            return self.decode_odometry(msg.time_usec, msg.frame_id, msg.child_frame_id, msg.quality,
                                        (msg.x, msg.y, msg.z), msg.q)
        if kind == "ATT_POS_MOCAP":
            return self._decode_pose(kind, msg.time_usec, (msg.x, msg.y, msg.z), msg.q)
        raise SensorError(f"MocapDriver: cannot decode {kind}")

    def decode_odometry(self, time_usec, frame_id, child_frame_id, quality, p_ned, q) -> MocapSample:
        """`decode` of an ODOMETRY on its fields (the SITL link's fast path passes them straight from the wire)."""
        if frame_id not in (MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_FRD) or child_frame_id != MAV_FRAME_BODY_FRD:
            raise SensorError(f"ODOMETRY: frame_id {frame_id}, child_frame_id {child_frame_id}; allowed: "
                              f"frame_id {MAV_FRAME_LOCAL_NED} or {MAV_FRAME_LOCAL_FRD}, child {MAV_FRAME_BODY_FRD}")
        if quality < 0:
            raise SensorError(f"ODOMETRY: quality {quality} (tracking failed)")
        return self._decode_pose("ODOMETRY", time_usec, p_ned, q)

    def _decode_pose(self, kind: str, time_usec, p_ned, q) -> MocapSample:
        t = time_usec * 1e-6
        self._check_stamp(kind, t)
        pose = pose_floats(p_ned, q, kind)
        self._record(t, pose)
        return MocapSample(t, np.array(pose[:3]), np.array(pose[3:]))

    def accept(self, t: float, pose: tuple) -> None:
        """The driver's state for an ODOMETRY sample at `t` s whose frames and pose (`pose_floats`' 7 floats)
        passed the checks: SensorError (state unchanged) unless its stamp is newer than the previous sample's;
        else its health record (the SITL link's frame kernel checks and converts the pose, hal/sitl_frame.py)."""
        self._check_stamp("ODOMETRY", t)
        self._record(t, pose)

    def _check_stamp(self, kind: str, t: float) -> None:
        if self._last is not None and t <= self._last[0]:
            raise SensorError(f"{kind}: stamp {t:.6f} s is not newer than the previous {self._last[0]:.6f} s")

    def _record(self, t: float, pose: tuple) -> None:
        """Jump detection and the rate window for a new sample (time, `pose_floats` result).

        The step length is sqrt of the sum of squares in plain floats: it can differ from np.linalg.norm's
        (BLAS order) in the last bit, and only meets the jump threshold."""
        prev = self._last
        if prev is not None:
            dt = t - prev[0]
            dx, dy, dz = pose[0] - prev[1], pose[1] - prev[2], pose[2] - prev[3]
            step = math.sqrt(dx * dx + dy * dy + dz * dz)
            turn = quat_angle(pose[3:], prev[4:])
            if step > self.jump_distance + self.max_speed * dt or turn > self.jump_angle + self.max_rate * dt:
                self._last_jump_t = t
                self.jumps += 1
        self._last = (t,) + pose
        self._times.append(t)
        while self._times[0] < t - self.rate_window:
            self._times.popleft()

    def health(self, now: float) -> MocapHealth:
        """Stream health at time `now` (same clock as the stamps)."""
        if self._last is None:
            return MocapHealth(0.0, math.inf, False, False)
        n = len(self._times)
        rate = (n - 1) / (self._times[-1] - self._times[0]) if n >= 2 else 0.0
        age = now - self._last[0]
        jump = now - self._last_jump_t <= self.jump_hold
        return MocapHealth(rate, age, jump, age <= self.max_age and rate >= self.min_rate and not jump)


def decode_object_pose(msg) -> tuple[str, ObjectPose]:
    """DRAGON_OBJECT_POSE -> (name, ObjectPose in ENU/FLU); SensorError on an empty name or garbage pose."""
    name = msg.name if isinstance(msg.name, str) else bytes(msg.name).decode("ascii", errors="replace")
    name = name.strip("\x00")
    if not name or not name.isprintable():
        raise SensorError(f"DRAGON_OBJECT_POSE: invalid object name {name!r}")
    p, q = pose_from_ned(msg.position, msg.q, f"DRAGON_OBJECT_POSE '{name}'")
    return name, ObjectPose(msg.time_usec * 1e-6, p, q)
