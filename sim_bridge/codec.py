"""MAVLink codec of the SITL link (docs/sitl_protocol.md): WireSensorFrame -> bytes in protocol order, and
DRAGON_ACTUATOR_COMMAND -> ActuatorCommand. Uses the private dialect module params/mavlink/dragon.py."""
from __future__ import annotations

import struct

import numpy as np

from params.mavlink import dragon as mavlink
from params.mavlink.statustext import chunk_text
from params.mavlink.wire import Packer, crc_x25
from sim_bridge.link_types import ActuatorCommand, WireSensorFrame

BRIDGE_SYSID, BRIDGE_COMPID = 1, 220
IMU_FIELDS = 0x3F  # xacc..zacc, xgyro..zgyro
NAN = float("nan")
_NAN_COV = [NAN] + [0.0] * 20
MAX_SERVOS, MAX_ESCS = 24, 16


def pose_covariance(position_sigma: float, attitude_sigma: float) -> list[float]:
    """Row-major upper triangle of the 6x6 pose covariance (x, y, z, roll, pitch, yaw), diagonal only."""
    cov = [0.0] * 21
    for k, idx in enumerate((0, 6, 11, 15, 18, 20)):
        cov[idx] = (position_sigma if k < 3 else attitude_sigma) ** 2
    return cov


_IMU_ID, _ODOMETRY_ID = mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, mavlink.MAVLINK_MSG_ID_ODOMETRY
_SERVO_ID, _BATTERY_ID = mavlink.MAVLINK_MSG_ID_DRAGON_SERVO_STATE, mavlink.MAVLINK_MSG_ID_BATTERY_STATUS
_OBJECT_ID, _TRUTH_ID = mavlink.MAVLINK_MSG_ID_DRAGON_OBJECT_POSE, mavlink.MAVLINK_MSG_ID_DRAGON_GROUND_TRUTH
_FRAME_ID = mavlink.MAVLINK_MSG_ID_DRAGON_SIM_FRAME
_COMMAND_ID = mavlink.MAVLINK_MSG_ID_DRAGON_ACTUATOR_COMMAND
_STX_V2 = mavlink.PROTOCOL_MARKER_V2
_new_object, _set_attr = object.__new__, object.__setattr__

# The frame encoder's own packing (MAVLink 2 v2 framing, as params/mavlink/wire.py's Packer.frame): per length
# the first four header bytes (STX, len, incompat 0, compat 0), per sequence number its byte, per message the
# ids (sysid, compid, 3-byte msgid) and CRC_EXTRA byte; the payload structs are the dialect's wire layouts
_STX_LEN_FLAGS = [bytes((mavlink.PROTOCOL_MARKER_V2, n, 0, 0)) for n in range(256)]
_SEQ = [bytes((k,)) for k in range(256)]
_CRC = struct.Struct("<H")


def _head_and_crc(msg_id: int) -> tuple[bytes, bytes]:
    return (struct.pack("<BBHB", BRIDGE_SYSID, BRIDGE_COMPID, msg_id & 0xFFFF, msg_id >> 16),
            bytes((mavlink.mavlink_map[msg_id].crc_extra,)))


(_IMU_HEAD, _IMU_CRC), (_ODOMETRY_HEAD, _ODOMETRY_CRC), (_SERVO_HEAD, _SERVO_CRC), (_TRUTH_HEAD, _TRUTH_CRC), \
    (_FRAME_HEAD, _FRAME_CRC) = (_head_and_crc(i) for i in (_IMU_ID, _ODOMETRY_ID, _SERVO_ID, _TRUTH_ID, _FRAME_ID))
_IMU_HEAD_S = struct.Struct("<Q6f")             # HIGHRES_IMU: time_usec, xacc..zacc, xgyro..zgyro
_IMU_TAIL = bytes(28) + bytes((IMU_FIELDS,))    # xmag..temperature 0, fields_updated (its low byte; rest 0)
_ODOMETRY_POSE_S = struct.Struct("<Q3f4f")      # ODOMETRY: time_usec, x, y, z, q
_TRUTH_S = struct.Struct("<Q3f4f3f3f3f")        # DRAGON_GROUND_TRUTH, all fields
_FRAME_S = struct.Struct("<QIIB")               # DRAGON_SIM_FRAME, all fields
# the dialect's wire layouts the structs above (and _servo_struct, _COMMAND_S) are written for: a regenerated
# dialect that changes one fails here, not on the wire
_LAYOUTS = {_IMU_ID: "<QfffffffffffffHB", _ODOMETRY_ID: "<Qfff4fffffff21f21fBBBBb", _SERVO_ID: "<Q24f24h24hB24B",
            _TRUTH_ID: "<Q3f4f3f3f3f", _FRAME_ID: "<QIIB", _COMMAND_ID: "<QII16f24hBBB"}
for _id, _layout in _LAYOUTS.items():
    if mavlink.mavlink_map[_id].unpacker.format != _layout:
        raise RuntimeError(f"sim_bridge.codec: message {_id}'s wire layout is not {_layout}")


class FrameEncoder:
    """Encodes sensor frames as the bridge (sysid 1, compid 220) sends them: the bytes pymavlink's
    `<name>_encode` + `send` would write (tests/test_sim_codec.py against pymavlink, tests/test_frame_encoder.py
    against the shared packer's form). The frame's every-period messages are packed here with one struct per
    message and their constant parts packed once (the frame encode sits on the lockstep's critical path: the
    flight stack waits for it); the rare ones (battery, object poses) and the replies through the shared fast
    packer (params/mavlink/wire.py), whose running sequence number all of them share."""

    def __init__(self, position_sigma: float = 1e-3, attitude_sigma: float = 1e-3):
        self.packer = Packer(BRIDGE_SYSID, BRIDGE_COMPID)
        self.replies = ReplyPacker(self.packer)
        self.pose_cov = pose_covariance(position_sigma, attitude_sigma)
        # ODOMETRY after the pose (wire order): the unknown velocities, both covariances, frame ids, reset
        # counter, estimator type, quality; its last byte (quality 100) is not zero, so never truncated
        self._odometry_tail = struct.pack("<6f21f21fBBBBb", *[NAN] * 6, *self.pose_cov, *_NAN_COV,
                                          mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD, 0,
                                          mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100)
        self._servo_structs: dict[int, struct.Struct] = {}

    def _servo_struct(self, n: int) -> struct.Struct:
        """DRAGON_SERVO_STATE's payload for n servos (wire order: time, velocity, position, load, n, error), the
        unused array items as pad bytes (zeros, as the packed 0 and 0.0 are)."""
        s = self._servo_structs.get(n)
        if s is None:
            if not 0 <= n <= MAX_SERVOS:
                raise struct.error(f"{n} servos: the servo state carries at most {MAX_SERVOS}")
            p = MAX_SERVOS - n
            s = self._servo_structs[n] = struct.Struct(f"<Q{n}f{4 * p}x{n}h{2 * p}x{n}h{2 * p}xB{n}B{p}x")
        return s

    def _framed(self, head: bytes, crc_byte: bytes, payload: bytes) -> bytes:
        """The v2 packet of a truncated payload: STX, len, flags, seq (the packer's, advanced), the ids in
        `head`, payload, CRC-16/MCRF4XX over all after STX plus the message's CRC_EXTRA."""
        seq = self.packer.seq
        self.packer.seq = (seq + 1) & 0xFF
        packet = b"".join((_STX_LEN_FLAGS[len(payload)], _SEQ[seq], head, payload))
        return packet + _CRC.pack(crc_x25(packet[1:] + crc_byte, 0xFFFF))

    def encode(self, f: WireSensorFrame, lockstep: bool | None = None) -> bytes:
        """All messages of one frame; `lockstep` overrides the frame's flag (the server knows its mode)."""
        framed = self._framed
        out = []
        for s in f.imu:
            a, g = s.accel, s.gyro
            # the payload's tail (7 unused zeros, fields_updated 0x3F, id 0) truncates to its 0x3F byte
            out.append(framed(_IMU_HEAD, _IMU_CRC, _IMU_HEAD_S.pack(int(round(s.time_s * 1e6)), a[0], a[1], a[2],
                                                                    g[0], g[1], g[2]) + _IMU_TAIL))
        for p in f.mocap:
            pos, q = p.position, p.q
            out.append(framed(_ODOMETRY_HEAD, _ODOMETRY_CRC,
                              _ODOMETRY_POSE_S.pack(int(round(p.time_s * 1e6)), pos[0], pos[1], pos[2], q[0], q[1],
                                                    q[2], q[3]) + self._odometry_tail))
        sv = f.servo
        n = len(sv.position)
        payload = self._servo_struct(n).pack(int(round(sv.time_s * 1e6)), *sv.velocity.tolist(),
                                             *sv.position.tolist(), *sv.load.tolist(), n, *sv.error.tolist())
        out.append(framed(_SERVO_HEAD, _SERVO_CRC, payload.rstrip(b"\x00") or payload[:1]))
        pack = self.packer.pack
        if f.battery is not None:
            b = f.battery
            mv = min(int(round(b.voltage * 1000.0)), 65534)
            out.append(pack(_BATTERY_ID, (0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO,
                                          32767, [mv] + [65535] * 9, min(int(round(b.current * 100)), 32767),
                                          -1, -1, b.remaining_percent)))
        for o in f.objects:
            p = o.pose
            out.append(pack(_OBJECT_ID, (_us(p.time_s), o.object_id, o.name.encode()[:16], p.position, p.q)))
        t = f.truth
        x, q, c, v, w = t.root_position, t.root_q, t.cog_position, t.cog_velocity, t.root_rates
        time_usec = int(round(f.time_s * 1e6))  # f.time_usec
        payload = _TRUTH_S.pack(time_usec, x[0], x[1], x[2], q[0], q[1], q[2], q[3], c[0], c[1], c[2], v[0], v[1],
                                v[2], w[0], w[1], w[2])
        out.append(framed(_TRUTH_HEAD, _TRUTH_CRC, payload.rstrip(b"\x00") or payload[:1]))
        payload = _FRAME_S.pack(time_usec, f.seq, int(round(f.period_s * 1e6)),
                                int(f.lockstep if lockstep is None else lockstep))
        out.append(framed(_FRAME_HEAD, _FRAME_CRC, payload.rstrip(b"\x00") or payload[:1]))
        return b"".join(out)

    def ack(self, command: int, result: int, target_system: int, target_component: int) -> bytes:
        return self.replies.ack(command, result, target_system, target_component)

    def statustext(self, severity: int, text: str) -> bytes:
        return self.replies.statustext(severity, text)


class ReplyPacker:
    """The bridge's replies, packed by `packer`: COMMAND_ACK, and STATUSTEXT chunked past 50 characters (one id per
    long message, params/mavlink/statustext.py)."""

    def __init__(self, packer: Packer):
        self.packer = packer
        self._next_id = 1

    def ack(self, command: int, result: int, target_system: int, target_component: int) -> bytes:
        return self.packer.pack(mavlink.MAVLINK_MSG_ID_COMMAND_ACK,
                                (command, result, 0, 0, target_system, target_component))

    def statustext(self, severity: int, text: str) -> bytes:
        chunks = chunk_text(severity, text, self._next_id)
        if chunks[0].id:                      # a long message took this id (StatusTextQueue's rule)
            self._next_id = self._next_id % 65535 + 1
        return b"".join(self.packer.pack(mavlink.MAVLINK_MSG_ID_STATUSTEXT, (c.severity, c.text, c.id, c.chunk_seq))
                        for c in chunks)


def _us(t: float) -> int:
    return int(round(t * 1e6))


def _pad(values: list, n: int, fill) -> list:
    return values + [fill] * (n - len(values))


def command_from_message(msg, n_fans: int, n_servos: int) -> ActuatorCommand:
    """DRAGON_ACTUATOR_COMMAND -> validated ActuatorCommand; ValueError says what is wrong."""
    return _command(msg.frame_seq, msg.time_usec, msg.armed, msg.n_esc, msg.n_servo, msg.esc_duty, msg.servo_target,
                    msg.servo_torque_enable, n_fans, n_servos)


_COMMAND_S = struct.Struct("<QII16f24hBBB")  # DRAGON_ACTUATOR_COMMAND's wire layout
_COMMAND_ID_BYTES = struct.pack("<HB", _COMMAND_ID & 0xFFFF, _COMMAND_ID >> 16)
_COMMAND_CRC = bytes((mavlink.mavlink_map[_COMMAND_ID].crc_extra,))


def command_packet(data) -> tuple | None:
    """The wire fields of `data` when it is exactly one valid unsigned MAVLink 2 DRAGON_ACTUATOR_COMMAND packet
    (what a lockstep flight stack sends per frame: one TCP read), else None: anything else (several packets, a
    piece of one, garbage, a bad CRC, a signed or v1 packet) is the stream decoder's (params/mavlink/wire.py),
    which this reproduces for the one case (the same checks, the truncated payload's zeros restored)."""
    n = len(data)
    if n < 12 or data[0] != _STX_V2 or data[2] != 0 or data[7:10] != _COMMAND_ID_BYTES:
        return None
    mlen = data[1]
    if n != 12 + mlen or mlen > _COMMAND_S.size:
        return None
    end = 10 + mlen
    if crc_x25(data[1:end] + _COMMAND_CRC, 0xFFFF) != data[end] | (data[end + 1] << 8):
        return None
    payload = data[10:end]
    return _COMMAND_S.unpack(payload if mlen == _COMMAND_S.size else payload + bytes(_COMMAND_S.size - mlen))


def command_from_packet(fields: tuple, n_fans: int, n_servos: int) -> ActuatorCommand:
    """`command_packet`'s fields -> validated ActuatorCommand, as `command_from_message` makes it."""
    return _command(fields[1], fields[0], fields[45], fields[43], fields[44], fields[3:19], fields[19:43],
                    fields[2], n_fans, n_servos)


def _command(frame_seq, time_usec, armed, n_esc, n_servo, esc_duty, servo_target, torque_enable, n_fans: int,
             n_servos: int) -> ActuatorCommand:
    """The checks of ActuatorCommand.validate (in its order, on the wire's lists: cheaper than on arrays) and
    the armed flag's; then the command built at once with its arrays read-only and marked validated for this
    robot, as the constructor and a passing validate() leave it."""
    if n_esc != n_fans or n_servo != n_servos:
        raise ValueError(f"actuator command has n_esc={n_esc}, n_servo={n_servo}; this robot needs "
                         f"{n_fans} ESCs and {n_servos} servos")
    duty, target = list(esc_duty[:n_fans]), list(servo_target[:n_servos])
    if len(duty) != n_fans:
        raise ValueError(f"expected {n_fans} ESC duties, got {len(duty)}")
    if len(target) != n_servos:
        raise ValueError(f"expected {n_servos} servo targets, got {len(target)}")
    if not all(0.0 <= d <= 1.0 for d in duty):  # also false for NaN
        raise ValueError("ESC duties must be finite and in [0, 1]")
    if n_servos and not (min(target) >= -32768 and max(target) <= 32767):
        raise ValueError("servo targets must be int16 counts")
    frame_seq, time_usec = int(frame_seq), int(time_usec)
    if frame_seq < 0 or time_usec < 0:
        raise ValueError("frame_seq and time_usec must be non-negative")
    if armed not in (0, 1):
        raise ValueError(f"armed must be 0 or 1, got {armed}")
    d, t = np.array(duty, dtype=float), np.array(target, dtype=np.int64)
    d.setflags(write=False)  # immutable: validated once (ActuatorCommand.validate)
    t.setflags(write=False)
    cmd = _new_object(ActuatorCommand)
    _set_attr(cmd, "__dict__", {"frame_seq": frame_seq, "time_usec": time_usec, "armed": bool(armed), "esc_duty": d,
                                "servo_target": t, "servo_torque_enable": int(torque_enable), "extras": {},
                                "_valid_for": (n_fans, n_servos)})
    return cmd


def encode_command(mav, cmd: ActuatorCommand):
    """The flight-stack side's message for `cmd` (tests, benchmarks and the reference client use this)."""
    duty = [float(x) for x in cmd.esc_duty]
    tgt = [int(x) for x in cmd.servo_target]
    return mav.dragon_actuator_command_encode(cmd.time_usec, cmd.frame_seq, len(duty), len(tgt), int(cmd.armed),
                                              cmd.servo_torque_enable & 0xFFFFFFFF, _pad(duty, MAX_ESCS, 0.0),
                                              _pad(tgt, MAX_SERVOS, 0))

