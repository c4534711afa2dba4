"""MAVLink codec of the SITL link (docs/sitl_protocol.md): SensorFrame -> bytes in protocol order, and
DRAGON_ACTUATOR_COMMAND -> ActuatorCommand. Uses the private dialect module params/mavlink/dragon.py."""
from __future__ import annotations

import os

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from params.mavlink import dragon as mavlink  # noqa: E402

from sim_bridge.link_types import ActuatorCommand, SensorFrame  # noqa: E402

BRIDGE_SYSID, BRIDGE_COMPID = 1, 220
IMU_FIELDS = 0x3F  # xacc..zacc, xgyro..zgyro
NAN = float("nan")
_NAN_COV = [NAN] + [0.0] * 20
MAX_SERVOS, MAX_ESCS = 24, 16


class _Sink:
    """File-like collector for pymavlink's MAVLink.send."""

    def __init__(self):
        self.parts: list[bytes] = []

    def write(self, b: bytes) -> None:
        self.parts.append(b)

    def take(self) -> bytes:
        out, self.parts = b"".join(self.parts), []
        return out


def pose_covariance(position_sigma: float, attitude_sigma: float) -> list[float]:
    """Row-major upper triangle of the 6x6 pose covariance (x, y, z, roll, pitch, yaw), diagonal only."""
    cov = [0.0] * 21
    for k, idx in enumerate((0, 6, 11, 15, 18, 20)):
        cov[idx] = (position_sigma if k < 3 else attitude_sigma) ** 2
    return cov


class FrameEncoder:
    """Encodes sensor frames as the bridge (sysid 1, compid 220) sends them."""

    def __init__(self, position_sigma: float = 1e-3, attitude_sigma: float = 1e-3):
        self.sink = _Sink()
        self.mav = mavlink.MAVLink(self.sink, BRIDGE_SYSID, BRIDGE_COMPID)
        self.mav.robust_parsing = True
        self.pose_cov = pose_covariance(position_sigma, attitude_sigma)

    def encode(self, f: SensorFrame, lockstep: bool | None = None) -> bytes:
        """All messages of one frame; `lockstep` overrides the frame's flag (the server knows its mode)."""
        mav, send = self.mav, self.mav.send
        for s in f.imu:
            a, g = s.accel, s.gyro
            send(mav.highres_imu_encode(_us(s.time_s), a[0], a[1], a[2], g[0], g[1], g[2], 0.0, 0.0, 0.0,
                                        0.0, 0.0, 0.0, 0.0, IMU_FIELDS))
        for p in f.mocap:
            send(mav.odometry_encode(_us(p.time_s), mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD,
                                     p.position[0], p.position[1], p.position[2], list(p.q), NAN, NAN, NAN,
                                     NAN, NAN, NAN, self.pose_cov, _NAN_COV, 0, mavlink.MAV_ESTIMATOR_TYPE_MOCAP,
                                     100))
        sv = f.servo
        n = len(sv.position)
        send(mav.dragon_servo_state_encode(_us(sv.time_s), n, _pad(sv.position.tolist(), MAX_SERVOS, 0),
                                           _pad(sv.velocity.tolist(), MAX_SERVOS, 0.0),
                                           _pad(sv.load.tolist(), MAX_SERVOS, 0),
                                           _pad(sv.error.tolist(), MAX_SERVOS, 0)))
        if f.battery is not None:
            b = f.battery
            mv = min(int(round(b.voltage * 1000.0)), 65534)
            send(mav.battery_status_encode(0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO,
                                           32767, [mv] + [65535] * 9, min(int(round(b.current * 100)), 32767),
                                           -1, -1, b.remaining_percent))
        for o in f.objects:
            p = o.pose
            send(mav.dragon_object_pose_encode(_us(p.time_s), o.object_id, o.name.encode()[:16],
                                               list(p.position), list(p.q)))
        t = f.truth
        send(mav.dragon_ground_truth_encode(f.time_usec, list(t.root_position), list(t.root_q),
                                            list(t.cog_position), list(t.cog_velocity), list(t.root_rates)))
        send(mav.dragon_sim_frame_encode(f.time_usec, f.seq, int(round(f.period_s * 1e6)),
                                           int(f.lockstep if lockstep is None else lockstep)))
        return self.sink.take()

    def ack(self, command: int, result: int, target_system: int, target_component: int) -> bytes:
        self.mav.send(self.mav.command_ack_encode(command, result, 0, 0, target_system, target_component))
        return self.sink.take()

    def statustext(self, severity: int, text: str) -> bytes:
        self.mav.send(self.mav.statustext_encode(severity, text.encode()[:50]))
        return self.sink.take()


def _us(t: float) -> int:
    return int(round(t * 1e6))


def _pad(values: list, n: int, fill) -> list:
    return values + [fill] * (n - len(values))


def command_from_message(msg, n_fans: int, n_servos: int) -> ActuatorCommand:
    """DRAGON_ACTUATOR_COMMAND -> validated ActuatorCommand; ValueError says what is wrong."""
    if msg.n_esc != n_fans or msg.n_servo != n_servos:
        raise ValueError(f"actuator command has n_esc={msg.n_esc}, n_servo={msg.n_servo}; this robot needs "
                         f"{n_fans} ESCs and {n_servos} servos")
    duty = np.asarray(msg.esc_duty[:n_fans], dtype=float)
    cmd = ActuatorCommand(int(msg.frame_seq), int(msg.time_usec), bool(msg.armed), duty,
                          np.asarray(msg.servo_target[:n_servos], dtype=np.int64), int(msg.servo_torque_enable))
    cmd.validate(n_fans, n_servos)
    if msg.armed not in (0, 1):
        raise ValueError(f"armed must be 0 or 1, got {msg.armed}")
    return cmd


def encode_command(mav, cmd: ActuatorCommand):
    """The flight-stack side's message for `cmd` (tests, benchmarks and the reference client use this)."""
    duty = [float(x) for x in cmd.esc_duty]
    tgt = [int(x) for x in cmd.servo_target]
    return mav.dragon_actuator_command_encode(cmd.time_usec, cmd.frame_seq, len(duty), len(tgt), int(cmd.armed),
                                              cmd.servo_torque_enable & 0xFFFFFFFF, _pad(duty, MAX_ESCS, 0.0),
                                              _pad(tgt, MAX_SERVOS, 0))

