"""The SITL link's frame kernel (hal/sitl_frame.py) against its oracles, the Python decoders it replaces (issue 11
item 4): for every message of the fixed set with random field values (finite, non-finite, out of range, wrong
ids, truncated payloads), the kernel takes a packet exactly when its driver's stateless checks accept it, and its
row holds the driver's values bit for bit; the table CRC is crc_x25's; a stream's packets, counts and leftovers
are split_fast's."""
import math
import struct

import numpy as np
from hypothesis import given, settings, strategies as st

from hal.imu import ImuDriver
from hal.mocap import MocapDriver
from hal.servo import ServoDriver
from hal.sitl import ground_truth_from_fields
from hal.sitl_frame import (
    IMU_ID,
    ODOMETRY_ID,
    ROW_W,
    ROWS_MAX,
    SERVO_ID,
    SIM_FRAME_ID,
    STOP_END,
    STOP_FRAME,
    STOP_PACKET,
    TIME_EXACT_US,
    TRUTH_ID,
    DecodedRun,
    FrameDecoder,
    _crc,
    decode_run,
)
from hal.sitl_wire import split_fast
from hal.types import SensorError
from params.mavlink.wire import FramingStats, Packer, crc_x25
from params.robot_description import load_description

DESC = load_description()
F32 = st.floats(width=32, allow_nan=True, allow_infinity=True)
SMALL = st.one_of(st.floats(-200.0, 200.0, width=32), F32)
IMU_VALUES = st.one_of(st.tuples(*[st.floats(-34.0, 34.0, width=32)] * 6), st.tuples(*[SMALL] * 6))
STAMP = st.one_of(st.integers(0, 10 ** 12), st.integers(0, 10 ** 12), st.integers(0, 10 ** 12),
                  st.integers(TIME_EXACT_US - 3, TIME_EXACT_US + 3), st.integers(0, 2 ** 64 - 1))
UNIT_QUAT = st.builds(lambda v, s: tuple(s * x / math.sqrt(sum(y * y for y in v)) for x in v),
                      st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(lambda v: sum(y * y for y in v) > 1e-3),
                      st.sampled_from([1.0, 0.95, 1.05, 0.89, 1.11]))
QUAT = st.one_of(UNIT_QUAT, UNIT_QUAT, UNIT_QUAT, UNIT_QUAT, st.tuples(*[st.floats(-1.0, 1.0, width=32)] * 4), st.tuples(*[F32] * 4))
ACCEPTED: dict = {}                # messages the kernel took, per test (checked by the last test of the file)


def _tally(name: str, took: bool) -> None:
    ACCEPTED.setdefault(name, [0, 0])[0 if took else 1] += 1
POS = st.one_of(*[st.tuples(*[st.floats(-100.0, 100.0, width=32)] * 3)] * 4, st.tuples(*[st.floats(-2e4, 2e4, width=32)] * 3),
                st.tuples(*[F32] * 3))


def _bits(values) -> bytes:
    return np.asarray(values, dtype=np.float64).tobytes()


def _run(packet: bytes, imu: ImuDriver | None = None, servo: ServoDriver | None = None):
    imu = imu or ImuDriver()
    servo = servo or ServoDriver(DESC)
    dec = FrameDecoder(lambda: (imu, servo))
    rows = np.zeros((ROWS_MAX, ROW_W))
    return decode_run(bytearray(packet), 0, dec.params(), rows), rows


def _refused(f, *args) -> bool:
    try:
        return f(*args) is None
    except (SensorError, ValueError):
        return True


@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=300), st.integers(0, 255))
def test_table_crc_is_crc_x25(data, extra):
    assert _crc(bytearray(data), 0, len(data), extra) == crc_x25(data + bytes([extra]), 0xFFFF)


@settings(max_examples=300, deadline=None)
@given(STAMP, IMU_VALUES, st.sampled_from([0x3F, 0xFFFF, 0x1FF, 0x3E, 0]), st.sampled_from([0, 0, 0, 1, 255]),
       st.sampled_from([0, 0, 3]), st.sampled_from([35.0, 35.0, 1.0]))
def test_highres_imu_row_is_the_imu_drivers_sample(t_us, v, fields, imu_id, driver_id, gyro_range):
    ax, ay, az, gx, gy, gz = v
    packet = Packer(1, 220).pack(IMU_ID, (t_us, ax, ay, az, gx, gy, gz, 0, 0, 0, 0, 0, 0, 0, fields, imu_id))
    imu = ImuDriver(driver_id, gyro_range=gyro_range)
    (i, k, stop, *_), rows = _run(packet, imu)
    f32 = struct.unpack("<6f", struct.pack("<6f", *v))          # the values the wire carries
    try:
        want = ImuDriver(driver_id, gyro_range=gyro_range).decode_fields(t_us, *f32, fields, imu_id)
    except SensorError:
        want = None
    _tally("imu", k == 1)
    if k == 1:
        assert want is not None and (i, stop) == (len(packet), STOP_END)
        assert rows[0, 0] == IMU_ID and _bits(rows[0, 1:8]) == _bits([want.t, *want.gyro, *want.accel])
    else:
        assert (i, k, stop) == (0, 0, STOP_PACKET) and (want is None or t_us >= TIME_EXACT_US)


@settings(max_examples=300, deadline=None)
@given(STAMP, st.sampled_from([1, 20, 1, 20, 12, 0]), st.sampled_from([12, 12, 12, 1]), st.integers(-5, 127), POS,
       QUAT)
def test_odometry_row_is_the_mocap_drivers_sample(t_us, frame_id, child, quality, p, q):
    nan = math.nan
    packet = Packer(1, 220).pack(ODOMETRY_ID, (t_us, frame_id, child, *p, list(q), nan, nan, nan, nan, nan, nan,
                                               [nan] * 21, [nan] * 21, 0, 6, quality))
    (i, k, stop, *_), rows = _run(packet)
    p32, q32 = struct.unpack("<3f", struct.pack("<3f", *p)), struct.unpack("<4f", struct.pack("<4f", *q))
    try:
        want = MocapDriver().decode_odometry(t_us, frame_id, child, quality, p32, q32)
    except SensorError:
        want = None
    _tally("odometry", k == 1)
    if k == 1:
        assert want is not None and rows[0, 0] == ODOMETRY_ID
        assert _bits(rows[0, 1:9]) == _bits([want.t_taken, *want.position, *want.quaternion])
    else:
        assert stop == STOP_PACKET and (want is None or t_us >= TIME_EXACT_US)


@settings(max_examples=200, deadline=None)
@given(STAMP, st.sampled_from([14, 0, 13, 24, 30]), st.lists(st.integers(-32768, 32767), min_size=24, max_size=24),
       st.one_of(st.lists(st.floats(-50, 50, width=32), min_size=24, max_size=24),
                 st.lists(st.one_of(st.floats(-50, 50, width=32), F32), min_size=24, max_size=24)),
       st.lists(st.integers(-32768, 32767), min_size=24, max_size=24),
       st.lists(st.integers(0, 255), min_size=24, max_size=24), st.booleans())
def test_servo_state_row_is_the_servo_drivers_state(t_us, n, pos, vel, load, err, zeros):
    if zeros:                                       # the unused tail zero: a truncated payload
        pos, vel, load, err = ([x if i < n else 0 for i, x in enumerate(a)] for a in (pos, vel, load, err))
    packet = Packer(1, 220).pack(SERVO_ID, (t_us, n, pos, vel, load, err))
    servo = ServoDriver(DESC)
    (i, k, stop, *_), rows = _run(packet, servo=servo)
    vel32 = struct.unpack("<24f", struct.pack("<24f", *vel))
    try:
        want = ServoDriver(DESC).decode_state_fields(t_us, n, pos, vel32, load, err)
    except (SensorError, ValueError):
        want = None
    _tally("servo", k == 1)
    if k == 1:
        m = servo.n_servo
        assert want is not None and rows[0, 0] == SERVO_ID
        assert _bits(rows[0, 1:2 + 3 * m]) == _bits([want.t, *want.angle, *want.velocity, *want.torque])
        assert np.array_equal(rows[0, 2 + 3 * m:2 + 4 * m].astype(np.uint8), want.error)
    else:
        assert stop == STOP_PACKET and (want is None or t_us >= TIME_EXACT_US)


@settings(max_examples=300, deadline=None)
@given(STAMP, POS, QUAT, st.one_of(st.tuples(*[st.floats(-10, 10, width=32)] * 9), st.tuples(*[F32] * 9)))
def test_ground_truth_row_is_ground_truth_from_fields(t_us, p, q, rest):
    packet = Packer(1, 220).pack(TRUTH_ID, (t_us, list(p), list(q), list(rest[:3]), list(rest[3:6]), list(rest[6:])))
    (i, k, stop, *_), rows = _run(packet)
    f = struct.unpack("<16f", struct.pack("<16f", *p, *q, *rest))
    try:
        g = ground_truth_from_fields(t_us, f[0:3], f[3:7], f[7:10], f[10:13], f[13:16])
    except SensorError:
        g = None
    _tally("truth", k == 1)
    if k == 1:
        assert g is not None and rows[0, 0] == TRUTH_ID
        assert _bits(rows[0, 1:18]) == _bits([g.t, *g.root_position, *g.root_quaternion, *g.cog_position,
                                              *g.cog_velocity, *g.root_rates])
    else:
        assert stop == STOP_PACKET and (g is None or t_us >= TIME_EXACT_US)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2 ** 64 - 1), st.integers(0, 2 ** 32 - 1), st.integers(0, 2 ** 32 - 1), st.integers(0, 255))
def test_sim_frame_ends_the_run_with_its_fields(t_us, seq, period, lockstep):
    packet = Packer(1, 220).pack(SIM_FRAME_ID, (t_us, seq, period, lockstep))
    (i, k, stop, *fields), _ = _run(packet)
    if t_us < 2 ** 63:
        assert (i, k, stop, *fields) == (len(packet), 0, STOP_FRAME, t_us, seq, period, lockstep)
    else:                                           # beyond the kernel's int64: the Python path
        assert (i, k, stop) == (0, 0, STOP_PACKET)


def _hover_frame(k: int) -> bytes:
    p = Packer(1, 220, seq=k)
    t = k * 10_000
    out = b"".join(p.pack(IMU_ID, (t - 2500 * (1 - j), 0.1, 0.2, -9.8, 0.01, 0.02, 0.03, 0, 0, 0, 0, 0, 0, 0, 0x3F, 0))
                   for j in range(2))
    out += p.pack(ODOMETRY_ID, (t, 1, 12, 1.0, 2.0, -3.0, [0.9, 0.1, -0.3, 0.2], *[math.nan] * 6, [math.nan] * 21,
                                [math.nan] * 21, 0, 6, 100))
    out += p.pack(SERVO_ID, (t, 14, [2047 + 3 * j for j in range(24)], [0.01 * j for j in range(24)],
                             [j for j in range(24)], [0] * 24))
    out += p.pack(TRUTH_ID, (t, [1.0, 2.0, -3.0], [0.9, 0.1, -0.3, 0.2], [1.1, 2.0, -3.0], [0.1, 0.0, -0.2],
                             [0.1, 0.2, 0.3]))
    return out + p.pack(SIM_FRAME_ID, (t, k, 10_000, 1))


def test_a_full_table_continues_in_a_second_run():
    """More messages than ROWS_MAX rows before the frame ends: two runs, the same rows in order."""
    p = Packer(1, 220)
    imus = [p.pack(IMU_ID, (1000 + j, 0.0, 0.0, -9.8, 0.0, 0.0, 0.001 * j, 0, 0, 0, 0, 0, 0, 0, 0x3F, 0))
            for j in range(ROWS_MAX + 5)]
    data = b"".join(imus) + p.pack(SIM_FRAME_ID, (2000, 1, 10_000, 1))
    servo = ServoDriver(DESC)
    items = FrameDecoder(lambda: (ImuDriver(), servo)).feed(data)
    assert [i.__class__ for i in items] == [DecodedRun, DecodedRun] and items[1].frame == (2000, 1, 10_000, 1)
    rows = np.concatenate([i.rows for i in items])
    assert rows.shape[0] == ROWS_MAX + 5 and rows[:, 1].tolist() == [(1000 + j) * 1e-6 for j in range(ROWS_MAX + 5)]
    assert _bits(rows[:, 4]) == _bits([-float(np.float32(0.001 * j)) for j in range(ROWS_MAX + 5)])   # -zgyro


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 2000), st.integers(1, 255)), max_size=5), st.binary(max_size=30),
       st.integers(1, 800), st.integers(0, 30))
def test_frame_decoder_splits_as_split_fast(flips, garbage, chunk, cut):
    """Packet counts, bad packets, garbage bytes and leftovers after every segment are split_fast's, on flipped
    bytes, garbage in front, arbitrary segmentation and a cut end; the messages split_fast gives as wire tuples of
    the fixed set are the runs' rows or the same wire tuples."""
    s = bytearray(b"".join(_hover_frame(k) for k in range(1, 4)))
    for pos, flip in flips:
        s[pos % len(s)] ^= flip
    stream = bytes(garbage + s)[:len(garbage) + len(s) - cut]
    servo, imu = ServoDriver(DESC), ImuDriver()
    dec, ref_buf, rs = FrameDecoder(lambda: (imu, servo)), bytearray(), FramingStats()
    n_items = n_ref = 0
    for i in range(0, len(stream), chunk):
        items = dec.feed(stream[i:i + chunk])
        ref_buf += stream[i:i + chunk]
        ref = split_fast(ref_buf, rs)
        assert dec.buf == ref_buf
        n_items += sum(i.rows.shape[0] + (i.frame is not None) if i.__class__ is DecodedRun else 1 for i in items)
        n_ref += len(ref)
    fs = dec.stats
    assert (fs.packets, fs.bad_packets, fs.garbage_bytes, fs.last_error) == \
        (rs.packets, rs.bad_packets, rs.garbage_bytes, rs.last_error)
    assert n_items == n_ref


def test_the_random_messages_met_both_outcomes():
    """Each message test above saw packets the kernel took and packets it left to the Python path (the
    strategies are not all refusals or all acceptances). Run alone (or before them), it runs those four first."""
    missing = {"imu": test_highres_imu_row_is_the_imu_drivers_sample,
               "odometry": test_odometry_row_is_the_mocap_drivers_sample,
               "servo": test_servo_state_row_is_the_servo_drivers_state,
               "truth": test_ground_truth_row_is_ground_truth_from_fields}
    for name, message_test in missing.items():
        if name not in ACCEPTED:
            message_test()
    for name in ("imu", "odometry", "servo", "truth"):
        took, left = ACCEPTED[name]
        assert took >= 10 and left >= 10, (name, took, left)
