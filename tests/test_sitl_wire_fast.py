"""The SITL link's fast decode (hal/sitl_wire.py) against the shared wire layer it bypasses (issue 11 item 4):
the same packets, counts and leftover bytes as split_packets on clean, corrupted and arbitrarily segmented
streams, the same fields, and the same SensorFrames (every array bit for bit) and link statistics out of
SitlTransport.next_frame as through WireMessages."""
import math

import numpy as np
from hypothesis import given, settings, strategies as st

from hal.sitl import SitlTransport
from hal.sitl_wire import FAST_IDS, field_positions, split_fast
from params.mavlink import dragon as mavlink
from params.mavlink.wire import FramingStats, StreamDecoder, crc_x25, layout, split_packets
from tests.test_hal_sitl import FakeBridge

_H = (0, 0, 0, 0, 0, 0)


def _bridge():
    b = FakeBridge.__new__(FakeBridge)
    b.mav = mavlink.MAVLink(None, 1, 220)
    return b


def _stream(frames=6, start=5):
    """Frames of the fake bridge (IMU x4, ODOMETRY, SERVO_STATE, BATTERY every 10th, OBJECT_POSE, SIM_FRAME)
    with a DRAGON_GROUND_TRUTH and a STATUSTEXT among them, and a v1 and a signed packet of the fast set."""
    b = _bridge()
    out = bytearray()
    for k in range(start, start + frames):
        fb = bytearray(b.frame_bytes(k))
        gt = b.pack(mavlink.MAVLink_dragon_ground_truth_message(
            k * 10_000, [0.1 * k, -0.2, -1.0], [0.9, 0.1, -0.3, 0.2], [0.11, -0.21, -1.01], [0.5, -0.25, 0.125],
            [0.01, 0.02, -0.03]))
        out += gt + fb
        if k == start + 2:
            out += b.pack(mavlink.MAVLink_statustext_message(4, b"bridge says hi"))
    return bytes(out)


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


def _as_dict(item) -> dict:
    if item.__class__ is tuple:
        msg_id, t = item
        assert msg_id in FAST_IDS
        return layout(msg_id).build(t, _H).to_dict()
    return item.to_dict()


def _compare_feeds(stream: bytes, chunk: int) -> None:
    fast_buf, ref_buf = bytearray(), bytearray()
    fs, rs = FramingStats(), FramingStats()
    got, want = [], []
    for i in range(0, len(stream), chunk):
        fast_buf += stream[i:i + chunk]
        ref_buf += stream[i:i + chunk]
        got += split_fast(fast_buf, fs)
        want += split_packets(ref_buf, rs)
        assert fast_buf == ref_buf
    assert (fs.packets, fs.bad_packets, fs.garbage_bytes) == (rs.packets, rs.bad_packets, rs.garbage_bytes)
    assert len(got) == len(want)
    for g, w in zip(got, want):
        dg, dw = _as_dict(g), w.to_dict()
        assert dg.keys() == dw.keys() and all(_same(dg[k], dw[k]) for k in dg), (dg, dw)


STREAM = _stream()


def test_the_fast_set_comes_as_wire_tuples_the_rest_as_messages():
    items = split_fast(bytearray(STREAM), FramingStats())
    kinds = {(i[0] if i.__class__ is tuple else i.get_type()) for i in items}
    assert set(FAST_IDS) <= kinds and {"BATTERY_STATUS", "DRAGON_OBJECT_POSE", "STATUSTEXT"} <= kinds
    _compare_feeds(STREAM, len(STREAM))


def test_field_positions_are_the_wire_layouts():
    """Each field at its position gives what the shared layer's WireMessage holds."""
    for item in split_fast(bytearray(STREAM), FramingStats()):
        if item.__class__ is tuple:
            msg_id, t = item
            msg = layout(msg_id).build(t, _H)
            for name, pos in field_positions(msg_id).items():
                v = t[pos]
                assert _same(list(v) if isinstance(pos, slice) else v, getattr(msg, name)), name


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, len(STREAM) - 1), st.integers(1, 255)), max_size=6),
       st.binary(max_size=40), st.integers(1, 300), st.integers(0, 20))
def test_corrupted_and_segmented_streams_split_as_split_packets(flips, garbage, chunk, cut):
    """Flipped bytes (bad CRCs, lengths, ids, STX), garbage in front, arbitrary TCP segmentation, a cut end."""
    s = bytearray(STREAM)
    for pos, flip in flips:
        s[pos] ^= flip
    _compare_feeds(bytes(garbage + s)[:len(garbage) + len(s) - cut], chunk)


def test_signed_v1_and_truncated_packets_go_the_shared_way():
    b = _bridge()
    sim = b.pack(mavlink.MAVLink_dragon_sim_frame_message(0, 5, 10_000, 0))   # zeros at the end: truncated
    imu = bytearray(b.pack(mavlink.MAVLink_highres_imu_message(7, 0.1, 0.2, -9.8, 0.01, 0.02, 0.03, 0, 0, 0, 0, 0,
                                                                0, 0, 0x3F)))
    payload = bytes(imu[10:-2]) + bytes(63 - imu[1])       # v1 carries the untruncated payload
    head = bytes((0xFE, len(payload), 3, 1, 220, 105))
    v1 = head + payload + crc_x25(head[1:] + payload + layout(105).crc_byte, 0xFFFF).to_bytes(2, "little")
    signed = bytearray(sim)
    signed[2] |= mavlink.MAVLINK_IFLAG_SIGNED
    signed += bytes(13)                     # CRC unchanged (the flag is in the CRC: this one is bad, counted)
    _compare_feeds(bytes(sim + signed + sim + v1 + imu), 7)
    assert [i.get_type() for i in split_fast(bytearray(v1), FramingStats())] == ["HIGHRES_IMU"]
    items = split_fast(bytearray(sim), FramingStats())
    assert items[0][0] == mavlink.MAVLINK_MSG_ID_DRAGON_SIM_FRAME and items[0][1][:4] == (0, 5, 10_000, 0)


def _transport(fast: bool) -> SitlTransport:
    t = SitlTransport(desc=None)
    if not fast:
        t._decoder = StreamDecoder(t.stats)
    return t


def _frames(t: SitlTransport, stream: bytes, chunk: int) -> list:
    for i in range(0, len(stream), chunk):
        t._pending.extend(t._decoder.feed(stream[i:i + chunk]))
    out = []
    while any((m[0] if m.__class__ is tuple else m.get_msgId()) == mavlink.MAVLINK_MSG_ID_DRAGON_SIM_FRAME
              for m in t._pending):
        out.append(t.next_frame(timeout=0.01))
    return out


def _equal_values(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)
    if hasattr(a, "__slots__") and not isinstance(a, (str, bytes)):
        return type(a) is type(b) and all(_equal_values(getattr(a, k), getattr(b, k)) for k in a.__slots__)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_equal_values(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal_values(a[k], b[k]) for k in a)
    return _same(a, b)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, len(STREAM) - 1), st.integers(1, 255)), max_size=3),
       st.integers(1, 400))
def test_next_frame_gives_the_frames_of_the_wire_message_path(flips, chunk):
    """Same frames (samples, servo states, battery, objects, truth, rejected counts) and the same link
    statistics, clean or with corrupted bytes (a damaged sample that still passes its CRC is rejected the same)."""
    s = bytearray(STREAM)
    for pos, flip in flips:
        s[pos] ^= flip
    fast, ref = _transport(True), _transport(False)
    got, want = _frames(fast, bytes(s), chunk), _frames(ref, bytes(s), chunk)
    assert len(got) == len(want) and len(want) >= (6 if not flips else 0)
    for g, w in zip(got, want):
        assert _equal_values(g, w)
    assert vars(fast.stats) == vars(ref.stats)


def test_a_rejected_fast_message_is_counted_like_the_shared_path():
    """An IMU sample out of order and a wrong servo count fail in the driver: counted, dropped, the frame goes on."""
    b = _bridge()
    bad = b.pack(mavlink.MAVLink_dragon_servo_state_message(5, 3, [0] * 24, [0.0] * 24, [0] * 24, [0] * 24))
    stream = bytes(_stream(1) + bad + _stream(1) + _stream(1, start=7))
    fast, ref = _transport(True), _transport(False)
    got, want = _frames(fast, stream, len(stream)), _frames(ref, stream, len(stream))
    assert fast.stats.rejected == ref.stats.rejected > 0 and fast.stats.last_error == ref.stats.last_error
    assert all(_equal_values(g, w) for g, w in zip(got, want)) and len(got) == len(want) == 3


# ------------------------------------------------------------------ the frame kernel's path (hal/sitl_frame.py)
def _message_variants(b, k: int, t_us: int) -> dict:
    """Per message of a frame: a good packet and packets with valid CRCs that a driver refuses."""
    nan = math.nan
    imu = lambda ts, g=0.02, fields=0x3F, i=0: b.pack(mavlink.MAVLink_highres_imu_message(
        ts, 0.1, 0.2, -9.8, 0.01, g, 0.03, 0, 0, 0, 0, 0, 0, 0, fields, i))
    odo = lambda ts, q=(0.9, 0.1, -0.3, 0.2), frame=1, quality=100: b.pack(
        mavlink.MAVLink_odometry_message(ts, frame, 12, 1.0 + 0.01 * k, 2.0, -3.0, list(q), nan, nan, nan, nan,
                                         nan, nan, [nan] * 21, [nan] * 21, 0, 6, quality))
    servo = lambda n=14, v=0.5: b.pack(mavlink.MAVLink_dragon_servo_state_message(
        t_us, n, [2047 + 7 * j for j in range(24)], [v] + [0.01 * j for j in range(23)], [3 * j for j in range(24)],
        [j % 3 for j in range(24)]))
    gt = lambda q=(0.9, 0.1, -0.3, 0.2), r=0.01: b.pack(mavlink.MAVLink_dragon_ground_truth_message(
        t_us, [0.1 * k, -0.2, -1.0], list(q), [0.11, -0.21, -1.01], [0.5, -0.25, 0.125], [r, 0.02, -0.03]))
    return {
        "imu": [imu(t_us - 2500), imu(t_us - 2500, g=nan), imu(t_us - 2500, g=99.0), imu(t_us - 2500, fields=0x1F),
                imu(t_us - 2500, i=1), imu(t_us - 20_000), imu(2 ** 53 + t_us)],
        "odometry": [odo(t_us - 5000 + k), odo(t_us - 5000 + k, q=(2.0, 0, 0, 0)), odo(t_us - 5000 + k, frame=8),
                     odo(t_us - 5000 + k, quality=-1), odo(1), odo(t_us - 5000 + k, q=(nan, 0, 0, 1))],
        "servo": [servo(), servo(n=13), servo(v=math.inf), servo(n=0)],
        "truth": [gt(), gt(q=(0.0, 0.0, 0.0, 0.0)), gt(r=nan)],
    }


@st.composite
def _varied_stream(draw) -> bytes:
    """Frames whose messages are each good or refused by its driver (valid CRCs), in frame order with a battery,
    an object pose and a STATUSTEXT here and there, sometimes a second IMU sample or a missing message."""
    b = _bridge()
    out = bytearray()
    for k in range(5, 5 + draw(st.integers(1, 5))):
        t_us = k * 10_000
        v = _message_variants(b, k, t_us)
        for name in ("imu", "imu2", "odometry", "servo", "battery", "object", "text", "truth"):
            if name == "imu2":
                if draw(st.booleans()):
                    out += b.pack(mavlink.MAVLink_highres_imu_message(t_us, 0.1, 0.2, -9.8, 0.01, 0.02, 0.03, 0, 0,
                                                                      0, 0, 0, 0, 0, 0x3F, 0))
            elif name == "battery":
                if draw(st.booleans()):
                    out += b.pack(mavlink.MAVLink_battery_status_message(0, 0, 0, 0, [24500] + [65535] * 9, 2000, -1,
                                                                         -1, draw(st.sampled_from([90, -1, 101]))))
            elif name == "object":
                if draw(st.booleans()):
                    out += b.pack(mavlink.MAVLink_dragon_object_pose_message(t_us, 0, b"box", [1.0, 0.0, -0.1],
                                                                             [1, 0, 0, 0]))
            elif name == "text":
                if draw(st.integers(0, 4)) == 0:
                    out += b.pack(mavlink.MAVLink_statustext_message(4, b"bridge says hi"))
            else:
                choice = draw(st.integers(-1, len(v[name]) - 1))
                if choice >= 0:
                    out += v[name][0 if draw(st.booleans()) else choice]
        out += b.pack(mavlink.MAVLink_dragon_sim_frame_message(t_us, k, 10_000, 1))
    return bytes(out)


@settings(max_examples=150, deadline=None)
@given(_varied_stream(), st.lists(st.tuples(st.integers(0, 10_000), st.integers(1, 255)), max_size=3),
       st.integers(1, 700))
def test_the_frame_kernel_gives_the_frames_of_the_wire_message_path(stream, flips, chunk):
    """The default transport (hal/sitl_frame.py) and the WireMessage path on streams of good and refused
    messages (each refusal's reason and order: rejected counts, last_error), flipped bytes and any segmentation:
    the same frames, every array bit for bit, and the same link statistics."""
    s = bytearray(stream)
    for pos, flip in flips:
        s[pos % len(s)] ^= flip
    fast, ref = _transport(True), _transport(False)
    got, want = _frames(fast, bytes(s), chunk), _frames(ref, bytes(s), chunk)
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert _equal_values(g, w)
    assert vars(fast.stats) == vars(ref.stats)


def test_the_frame_kernel_follows_the_drivers_settings():
    """A driver setting changed or a driver replaced between frames counts from the next frame, as on the
    WireMessage path (the kernel's parameters are rebuilt)."""
    from hal.imu import ImuDriver
    b = _bridge()
    frames = [b.frame_bytes(k) for k in range(5, 9)]
    fast, ref = _transport(True), _transport(False)
    results = []
    for t in (fast, ref):
        out = []
        for k, data in enumerate(frames):
            if k == 1:
                t.imu.gyro_range = 0.015     # the fake bridge's 0.02 / 0.03 rad/s are refused from here
            if k == 2:
                t.imu = ImuDriver(imu_id=1)  # another instance: every sample refused
            if k == 3:
                t.imu = ImuDriver()
            out += _frames(t, data, len(data))
        results.append(out)
    assert [len(f.imu) for f in results[0]] == [4, 0, 0, 4]
    assert all(_equal_values(g, w) for g, w in zip(*results)) and vars(fast.stats) == vars(ref.stats)


def test_a_driver_changed_between_decoding_and_handling_counts_for_the_queued_frames():
    """Two frames in one read (a free-running bridge): a setting changed after the first frame was delivered
    applies to the second, already decoded one too, as on the WireMessage path (the run goes the tuple way)."""
    b = _bridge()
    data = b.frame_bytes(5) + b.frame_bytes(6)
    results = []
    for t in (_transport(True), _transport(False)):
        t._pending.extend(t._decoder.feed(data))
        first = t.next_frame(timeout=0.01)
        t.imu.gyro_range = 0.015
        results.append((first, t.next_frame(timeout=0.01), vars(t.stats)))
    (f1, f2, s), (w1, w2, ws) = results
    assert len(f1.imu) == 4 and len(f2.imu) == 0 and f2.rejected == 4
    assert _equal_values(f1, w1) and _equal_values(f2, w2) and s == ws
