"""The SITL link's frame decode in one compiled call (issue 11 item 4): framing, CRC, unpacking and the drivers'
stateless checks and conversions of the frame's fixed message set, straight into rows of one float64 table.

`decode_run(buf, start, prm, rows)` walks buf from `start` as `split_fast` (hal/sitl_wire.py) does, with the same
framing checks (unsigned MAVLink 2 header, complete packet, CRC-16/MCRF4XX with CRC_EXTRA, trailing-zero
truncation), and for each packet of the set also does what its driver does before any state is read or written:

- HIGHRES_IMU (ImuDriver.decode_fields): instance id, fields_updated, the finite in-range test; the row
  [id, t, gyro FLU, accel FLU];
- ODOMETRY (MocapDriver.decode_odometry, pose_floats): frame ids, quality, the pose test; [id, t, ENU position,
  FLU->ENU quaternion normalised, w >= 0];
- DRAGON_SERVO_STATE (ServoDriver.decode_state_fields): servo count, finite velocities; [id, t, angle, velocity,
  torque, error] (n each);
- DRAGON_GROUND_TRUTH (ground_truth_from_fields): [id, t, root position, root quaternion, CoG position, CoG
  velocity, root rates] in ENU/FLU;
- DRAGON_SIM_FRAME ends the run; its fields are the call's result.

The float operations are the Python decoders', in their order (plain float64, no fastmath), so the rows hold the
same bits (tests/test_sitl_frame.py compares on random and corrupted streams). What remains for Python is the
drivers' state: stamps newer than the last (ImuDriver.accept, MocapDriver.accept), the mocap health record.

The run stops before the first packet it does not take (another message, anything irregular, a stamp beyond 2^53
us, a value its driver refuses); `FrameDecoder` then handles that one packet exactly as split_fast does (a wire
tuple or a WireMessage; from an irregular byte on, the rest through split_packets, so counts and resynchronisation
are the shared layer's) and starts the next run after it.
"""
from __future__ import annotations

import math
import struct
import sys

import numpy as np
from numba import njit

from params.mavlink import dragon as mavlink
from params.mavlink.wire import FramingStats, PacketError, crc_x25, decode_packet, split_packets

from .mocap import MAV_FRAME_BODY_FRD, MAV_FRAME_LOCAL_FRD, MAV_FRAME_LOCAL_NED, MAX_POSITION_M
from .sitl_wire import SPECS, STX_V2, split_fast

M = mavlink
IMU_ID, ODOMETRY_ID = M.MAVLINK_MSG_ID_HIGHRES_IMU, M.MAVLINK_MSG_ID_ODOMETRY
SERVO_ID, TRUTH_ID = M.MAVLINK_MSG_ID_DRAGON_SERVO_STATE, M.MAVLINK_MSG_ID_DRAGON_GROUND_TRUTH
SIM_FRAME_ID = M.MAVLINK_MSG_ID_DRAGON_SIM_FRAME

# the payload layouts the kernel reads (offsets in bytes); an edited dialect must fail here, not on the wire
_FORMATS = {IMU_ID: "<QfffffffffffffHB", ODOMETRY_ID: "<Qfff4fffffff21f21fBBBBb", SERVO_ID: "<Q24f24h24hB24B",
            TRUTH_ID: "<Q3f4f3f3f3f", SIM_FRAME_ID: "<QIIB"}
for _mid, _fmt in _FORMATS.items():
    assert M.mavlink_map[_mid].unpacker.format == _fmt, (_mid, M.mavlink_map[_mid].unpacker.format)
assert sys.byteorder == "little"   # the kernel reads the payload through views of its bytes

MAX_SERVO = 24
ROW_W = 2 + 4 * MAX_SERVO          # the widest row: a servo state
ROWS_MAX = 32                      # rows per call; a full table ends the run (the caller calls again)
TIME_EXACT_US = 2 ** 53            # stamps from here on are not exact in float64: the Python path's float()
# prm: the drivers' settings the checks use (FrameDecoder.params builds it)
P_IMU_ID, P_GYRO_RANGE, P_ACCEL_RANGE, P_N_SERVO, P_SERVO = 0, 1, 2, 3, 4   # P_SERVO: offset[3n], scale[3n]
# decode_run's stop reasons
STOP_END, STOP_PACKET, STOP_FRAME, STOP_FULL = 0, 1, 2, 3

_IDS = np.array([IMU_ID, ODOMETRY_ID, SERVO_ID, TRUTH_ID, SIM_FRAME_ID], dtype=np.int64)
_SIZES = np.array([M.mavlink_map[m].unpacker.size for m in _IDS], dtype=np.int64)
_CRC_EXTRA = np.array([M.mavlink_map[m].crc_extra for m in _IDS], dtype=np.int64)
_SQRT_HALF = math.sqrt(0.5)


def _crc_step_table() -> np.ndarray:
    """MAVLink's X.25 accumulate (crc_mcrf4xx, hal/sitl_command.py) per byte is crc = (crc >> 8) ^ T[(b ^ crc) &
    0xFF] with T[x] = (u << 8) ^ (u << 3) ^ (u >> 4), u = (x ^ (x << 4)) & 0xFF: the same function, tabulated."""
    u = [(x ^ (x << 4)) & 0xFF for x in range(256)]
    return np.array([((v << 8) ^ (v << 3) ^ (v >> 4)) & 0xFFFF for v in u], dtype=np.int64)


_CRC_T = _crc_step_table()


@njit(cache=True)
def _crc(buf, start, end, crc_extra) -> int:
    """CRC-16/MCRF4XX of buf[start:end] and then the byte crc_extra (crc_mcrf4xx by table)."""
    crc = 0xFFFF
    for i in range(start, end):
        crc = (crc >> 8) ^ _CRC_T[(buf[i] ^ crc) & 0xFF]
    return (crc >> 8) ^ _CRC_T[(crc_extra ^ crc) & 0xFF]


@njit(cache=True)
def _pose(row, col, px, py, pz, qw, qx, qy, qz) -> bool:
    """pose_floats (hal/mocap.py) into row[col:col+7]: ENU position, FLU->ENU quaternion; False if refused."""
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if not (-MAX_POSITION_M <= px <= MAX_POSITION_M and -MAX_POSITION_M <= py <= MAX_POSITION_M
            and -MAX_POSITION_M <= pz <= MAX_POSITION_M and 0.9 <= n <= 1.1):
        return False
    row[col] = py
    row[col + 1] = px
    row[col + 2] = -pz
    w, x, y, z = qw / n, qx / n, qy / n, qz / n
    s = _SQRT_HALF if w + z >= 0.0 else -_SQRT_HALF
    row[col + 3] = s * (w + z)
    row[col + 4] = s * (x + y)
    row[col + 5] = s * (x - y)
    row[col + 6] = s * (w - z)
    return True


@njit(cache=True)
def _decode(kind, f, h, b, t_us, prm, row) -> bool:
    """One payload (views f: float32, h: int16, b: uint8 of its zero-padded bytes) into `row`; False if its
    driver would refuse it (the Python path then gives the reason)."""
    t = np.float64(t_us) * 1e-6
    row[1] = t
    if kind == 0:                                    # HIGHRES_IMU: ImuDriver.decode_fields
        if b[62] != prm[P_IMU_ID] or (b[60] & 0x3F) != 0x3F:
            return False
        ax, ay, az = np.float64(f[2]), np.float64(f[3]), np.float64(f[4])
        gx, gy, gz = np.float64(f[5]), np.float64(f[6]), np.float64(f[7])
        gr, ar = prm[P_GYRO_RANGE], prm[P_ACCEL_RANGE]
        if not (-gr <= gx <= gr and -gr <= gy <= gr and -gr <= gz <= gr and -ar <= ax <= ar and -ar <= ay <= ar
                and -ar <= az <= ar):
            return False
        row[2], row[3], row[4] = gx, -gy, -gz
        row[5], row[6], row[7] = ax, -ay, -az
        return True
    if kind == 1:                                    # ODOMETRY: MocapDriver.decode_odometry, pose_floats
        if not (b[228] == MAV_FRAME_LOCAL_NED or b[228] == MAV_FRAME_LOCAL_FRD) or b[229] != MAV_FRAME_BODY_FRD:
            return False
        if b[232] >= 128:                            # int8 quality < 0: tracking failed
            return False
        return _pose(row, 2, np.float64(f[2]), np.float64(f[3]), np.float64(f[4]), np.float64(f[5]),
                     np.float64(f[6]), np.float64(f[7]), np.float64(f[8]))
    if kind == 2:                                    # DRAGON_SERVO_STATE: ServoDriver.decode_state_fields
        n = int(prm[P_N_SERVO])
        if b[200] != n or n > MAX_SERVO:
            return False
        for i in range(n):
            if not math.isfinite(f[2 + i]):
                return False
        # (counts - zero) * scale, (velocity - 0) * 1, (load - 0) * torque_scale: the driver's two in-place steps
        off, sc = P_SERVO, P_SERVO + 3 * n
        for i in range(n):
            row[2 + i] = (np.float64(h[52 + i]) - prm[off + i]) * prm[sc + i]
            row[2 + n + i] = (np.float64(f[2 + i]) - prm[off + n + i]) * prm[sc + n + i]
            row[2 + 2 * n + i] = (np.float64(h[76 + i]) - prm[off + 2 * n + i]) * prm[sc + 2 * n + i]
            row[2 + 3 * n + i] = b[201 + i]
        return True
    # DRAGON_GROUND_TRUTH: ground_truth_from_fields
    if not _pose(row, 2, np.float64(f[2]), np.float64(f[3]), np.float64(f[4]), np.float64(f[5]),
                 np.float64(f[6]), np.float64(f[7]), np.float64(f[8])):
        return False
    for i in range(9, 18):
        if not math.isfinite(f[i]):
            return False
    row[9], row[10], row[11] = np.float64(f[10]), np.float64(f[9]), -np.float64(f[11])      # NED -> ENU
    row[12], row[13], row[14] = np.float64(f[13]), np.float64(f[12]), -np.float64(f[14])
    row[15], row[16], row[17] = np.float64(f[15]), -np.float64(f[16]), -np.float64(f[17])   # FRD -> FLU
    return True


@njit(cache=True)
def decode_run(buf, start, prm, rows):
    """Packets of the fixed set from buf[start:] into rows[0:k] (column 0 the message id), until one it does not
    take, the buffer's end, a full table, or a DRAGON_SIM_FRAME (taken: its fields are returned).

    Returns (next index, k, stop reason STOP_*, frame time_usec, frame_seq, period_us, lockstep)."""
    n = len(buf)
    i = start
    k = 0
    pay = np.zeros(256, np.uint8)                    # one payload, zero-padded (MAVLink 2 truncation)
    f, h, u = pay.view(np.float32), pay.view(np.int16), pay.view(np.uint64)
    u32 = pay.view(np.uint32)
    while True:
        if i == n:
            return i, k, STOP_END, 0, 0, 0, 0
        if n - i < 3 or buf[i] != 0xFD or buf[i + 2] != 0:
            return i, k, STOP_PACKET, 0, 0, 0, 0
        mlen = np.int64(buf[i + 1])
        size = 12 + mlen
        if n - i < size:
            return i, k, STOP_PACKET, 0, 0, 0, 0
        msg_id = np.int64(buf[i + 7]) | (np.int64(buf[i + 8]) << 8) | (np.int64(buf[i + 9]) << 16)
        kind = -1
        for j in range(_IDS.shape[0]):
            if _IDS[j] == msg_id:
                kind = j
        if kind < 0:
            return i, k, STOP_PACKET, 0, 0, 0, 0
        end = i + 10 + mlen
        if _crc(buf, i + 1, end, _CRC_EXTRA[kind]) != (np.int64(buf[end]) | (np.int64(buf[end + 1]) << 8)):
            return i, k, STOP_PACKET, 0, 0, 0, 0
        m = min(mlen, _SIZES[kind])
        pay[:] = 0
        for j in range(m):
            pay[j] = buf[i + 10 + j]
        t_us = u[0]
        if kind == 4:                                # DRAGON_SIM_FRAME
            if t_us >= np.uint64(2 ** 63):
                return i, k, STOP_PACKET, 0, 0, 0, 0
            return i + size, k, STOP_FRAME, np.int64(t_us), np.int64(u32[2]), np.int64(u32[3]), np.int64(pay[16])
        if t_us >= np.uint64(TIME_EXACT_US):
            return i, k, STOP_PACKET, 0, 0, 0, 0
        row = rows[k]
        if not _decode(kind, f, h, pay, t_us, prm, row):
            return i, k, STOP_PACKET, 0, 0, 0, 0
        row[0] = msg_id
        i += size
        k += 1
        if k == rows.shape[0]:
            return i, k, STOP_FULL, 0, 0, 0, 0


class DecodedRun:
    """Consecutive messages of one frame decoded by `decode_run`: `rows` (their own copy, one row each, column 0
    the message id, column 1 the time in s), `frame`, the closing DRAGON_SIM_FRAME's (time_usec, frame_seq,
    period_us, lockstep) or None, `prm`, the kernel parameters it was decoded with, and `data`, its packets'
    bytes (`wire_tuples`: for a driver changed between the decoding and the handling of the run)."""
    __slots__ = ("rows", "frame", "prm", "data")

    def __init__(self, rows: np.ndarray, frame, prm: np.ndarray, data: bytes):
        self.rows, self.frame, self.prm, self.data = rows, frame, prm, data

    def wire_tuples(self) -> list:
        """The run's messages as split_fast gives them, (msg_id, wire tuple) (its packets are all valid)."""
        return split_fast(bytearray(self.data), FramingStats())

    def get_msgId(self) -> int:
        """The id of the run's last message (DRAGON_SIM_FRAME when it closes a frame), as a WireMessage's."""
        return SIM_FRAME_ID if self.frame is not None else int(self.rows[-1, 0])


_CRC = struct.Struct("<H")


class FrameDecoder:
    """FastStreamDecoder (hal/sitl_wire.py) with `decode_run`: `feed(data)` returns the messages completed by
    `data` in stream order: runs of the fixed set as DecodedRun, the rest of the set as (msg_id, wire tuple),
    any other message as split_packets gives it. `drivers()` gives the (imu, servo) drivers whose settings the
    kernel's checks use (read at every feed: they may be changed or replaced)."""

    def __init__(self, drivers, stats: FramingStats | None = None, specs: dict = SPECS):
        self.buf = bytearray()
        self.stats = stats if stats is not None else FramingStats()
        self.specs = specs
        self._drivers = drivers
        self._rows = np.zeros((ROWS_MAX, ROW_W))
        self._key: tuple = ()
        self._prm = np.zeros(P_SERVO)

    def params(self) -> np.ndarray:
        """The kernel's prm from the drivers' settings (rebuilt when one changed)."""
        imu, servo = self._drivers()
        key = self._key
        if not key or imu is not key[0] or servo is not key[1] or imu.imu_id != key[2] or \
                imu.gyro_range != key[3] or imu.accel_range != key[4]:
            prm = [float(imu.imu_id), float(imu.gyro_range), float(imu.accel_range), float(servo.n_servo)]
            self._prm = np.concatenate([prm, servo._state_offset, servo._state_scale]).astype(np.float64)
            self._key = (imu, servo, imu.imu_id, imu.gyro_range, imu.accel_range)
        return self._prm

    def feed(self, data) -> list:
        buf = self.buf
        buf += data
        stats, rows, prm = self.stats, self._rows, self.params()
        out = []
        i = 0
        while True:
            start = i
            i, k, stop, t_us, seq, period, lockstep = decode_run(buf, i, prm, rows)
            if k or stop == STOP_FRAME:
                stats.packets += k + (stop == STOP_FRAME)
                out.append(DecodedRun(rows[:k].copy(), (t_us, seq, period, lockstep) if stop == STOP_FRAME
                                      else None, prm, bytes(buf[start:i])))
            if stop == STOP_END or (stop == STOP_FRAME and i == len(buf)):
                break
            if stop == STOP_PACKET:
                i = self._one_packet(buf, i, out)
                if i < 0:
                    return out                     # the rest went through split_packets
        del buf[:i]
        return out

    def _one_packet(self, buf: bytearray, i: int, out: list) -> int:
        """split_fast's step for the packet at buf[i] (the run stopped there): the index after it, or -1 when
        buf[i:] went to split_packets (an irregular byte, an incomplete packet)."""
        n = len(buf)
        if n - i >= 3 and buf[i] == STX_V2 and not buf[i + 2]:
            mlen = buf[i + 1]
            size = 12 + mlen
            if n - i >= size:
                msg_id = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
                spec = self.specs.get(msg_id)
                end = i + 10 + mlen
                if spec is None:
                    try:
                        out.append(decode_packet(buf, i, size))
                        self.stats.packets += 1
                        return i + size
                    except (PacketError, struct.error):
                        pass
                elif crc_x25(buf[i + 1:end] + spec.crc_byte, 0xFFFF) == _CRC.unpack_from(buf, end)[0]:
                    if mlen >= spec.size:
                        t = spec.unpack_from(buf, i + 10)
                    else:                      # MAVLink 2 truncates trailing zero bytes
                        t = spec.unpack(bytes(buf[i + 10:end]) + bytes(spec.size - mlen))
                    out.append((msg_id, t))
                    self.stats.packets += 1
                    return i + size
        del buf[:i]
        out += split_packets(buf, self.stats)
        return -1

    def reset(self) -> None:
        """Forget any partial packet (a new connection)."""
        self.buf.clear()
