"""SITL transport against a small fake bridge speaking docs/sitl_protocol.md over loopback TCP."""
import math
import random
import socket
import threading
import time

import numpy as np
import pytest

from hal.sitl import SitlDisconnected, SitlTimeout, SitlTransport
from params import frames
from params.mavlink import dragon as mavlink

NAN = float("nan")
G = 9.80665


class FakeBridge:
    """The server side: listens on a free loopback port, sends frames, reads commands (every wait bounded)."""

    def __init__(self, port=0):
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind(("127.0.0.1", port))
        self.server.listen(1)
        self.port = self.server.getsockname()[1]
        self.conn = None
        self.mav = mavlink.MAVLink(None, 1, 220)
        self.rx = mavlink.MAVLink(None, 0, 0)
        self.rx.robust_parsing = True
        self.inbox = []

    def accept(self, timeout=2.0):
        self.server.settimeout(timeout)
        self.conn, _ = self.server.accept()
        self.conn.settimeout(timeout)

    def pack(self, msg):
        b = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return b

    def frame_bytes(self, k, period_us=10_000, imu_rate=400, mocap=True, lockstep=1, extra=b""):
        t_us = k * period_us
        out = bytearray()
        n_imu = period_us * imu_rate // 1_000_000
        for i in range(n_imu):
            ts = t_us - (n_imu - 1 - i) * (1_000_000 // imu_rate)
            out += self.pack(mavlink.MAVLink_highres_imu_message(ts, 0.1, 0.2, -G, 0.01, 0.02, 0.03, 0, 0, 0, 0, 0, 0,
                                                                 0, 0x3F))
        if mocap:
            out += self.pack(mavlink.MAVLink_odometry_message(
                max(t_us - 20_000, 1) + k, 1, 12, 1.0, 2.0, -3.0, [1, 0, 0, 0], NAN, NAN, NAN, NAN, NAN, NAN,
                [NAN] * 21, [NAN] * 21, 0, 6, 100))
        out += self.pack(mavlink.MAVLink_dragon_servo_state_message(
            t_us, 14, [2047 + 100] + [2047] * 13 + [0] * 10, [0.5] + [0.0] * 23, [10] + [0] * 23, [0] * 24))
        if k % 10 == 0:
            out += self.pack(mavlink.MAVLink_battery_status_message(0, 0, 0, 0, [24500] + [65535] * 9, 2000, -1, -1, 90))
        out += self.pack(mavlink.MAVLink_dragon_object_pose_message(t_us, 0, b"box", [1.0, 0.0, -0.1], [1, 0, 0, 0]))
        out += self.pack(mavlink.MAVLink_dragon_ground_truth_message(t_us, [1.0, 2.0, -3.0], [1, 0, 0, 0],
                                                                     [1.1, 2.0, -3.0], [0.1, 0.0, -0.2],
                                                                     [0.1, 0.2, 0.3]))
        out += extra
        out += self.pack(mavlink.MAVLink_dragon_sim_frame_message(t_us, k, period_us, lockstep))
        return bytes(out)

    def send(self, data):
        self.conn.sendall(data)

    def command(self, timeout=2.0):
        deadline = time.monotonic() + timeout
        while not self.inbox:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.conn.settimeout(left)
            try:
                data = self.conn.recv(4096)
            except socket.timeout:
                return None
            if not data:
                return None
            self.inbox += [m for m in (self.rx.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]
        return self.inbox.pop(0)

    def close(self):
        for s in (self.conn, self.server):
            if s is not None:
                s.close()


@pytest.fixture
def link():
    bridge = FakeBridge()
    hal = SitlTransport(port=bridge.port)
    hal.connect(timeout=2.0)
    bridge.accept()
    yield bridge, hal
    hal.close()
    bridge.close()


def test_frame_decoded_in_internal_frames(link):
    bridge, hal = link
    bridge.send(bridge.frame_bytes(10))
    f = hal.next_frame(timeout=2.0)
    assert (f.frame_seq, f.t, f.period, f.lockstep, f.rejected) == (10, pytest.approx(0.1), pytest.approx(0.01),
                                                                   True, 0)
    assert len(f.imu) == 4 and [s.t for s in f.imu] == pytest.approx([0.0925, 0.095, 0.0975, 0.1])
    assert np.allclose(f.imu[0].accel, [0.1, -0.2, G], atol=1e-5)          # FRD -> FLU
    assert np.allclose(f.imu[0].gyro, [0.01, -0.02, -0.03], atol=1e-6)
    (m,) = f.mocap
    assert m.t_taken == pytest.approx(0.08001)                              # the time it was taken
    assert np.allclose(m.position, [2.0, 1.0, 3.0], atol=1e-6)              # NED -> ENU
    assert np.allclose(frames.quat_to_rot(m.quaternion), frames.rot_from_rpy(0, 0, math.pi / 2), atol=1e-6)
    assert f.servos.angle[0] == pytest.approx(100 * 0.00076699) and f.servos.torque[0] == pytest.approx(0.106)
    assert f.battery.voltage == pytest.approx(24.5) and f.battery.current == pytest.approx(20.0)
    assert f.battery.t == pytest.approx(0.1)
    assert set(f.objects) == {"box"} and np.allclose(f.objects["box"].position, [0.0, 1.0, 0.1], atol=1e-6)
    gt = f.ground_truth
    assert np.allclose(gt.root_position, [2.0, 1.0, 3.0], atol=1e-6)
    assert np.allclose(gt.cog_velocity, [0.0, 0.1, 0.2], atol=1e-6)
    assert np.allclose(gt.root_rates, [0.1, -0.2, -0.3], atol=1e-6)
    assert hal.stats.frames == 1 and hal.stats.bad_packets == 0 and hal.stats.garbage_bytes == 0


def test_two_frames_in_one_read_and_latest_known_states_carried(link):
    bridge, hal = link
    bridge.send(bridge.frame_bytes(20) + bridge.frame_bytes(21, mocap=False))
    f1, f2 = hal.next_frame(2.0), hal.next_frame(2.0)
    assert (f1.frame_seq, f2.frame_seq) == (20, 21)
    assert len(f2.mocap) == 0 and len(f2.imu) == 4
    assert f2.battery is f1.battery                      # 10 Hz battery: latest known, with its own time
    assert f2.servos.t == pytest.approx(0.21)
    assert f1.ground_truth.t == pytest.approx(0.2) and f2.ground_truth.t == pytest.approx(0.21)


def test_garbage_bad_crc_truncated_and_false_starts_do_not_crash(link):
    bridge, hal = link
    rng = random.Random(7)
    good = bridge.pack(mavlink.MAVLink_highres_imu_message(100_200, 0, 0, -G, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x3F))
    bad_crc = bytearray(bridge.pack(mavlink.MAVLink_highres_imu_message(96_000, 0, 0, -G, 0, 0, 0, 0, 0, 0, 0, 0, 0,
                                                                        0, 0x3F)))
    bad_crc[12] ^= 0xFF
    truncated = good[:20]
    noise = bytes(rng.randrange(256) for _ in range(300))
    extra = noise + bytes(bad_crc) + truncated + b"\xfd\xff\x00" + good
    bridge.send(bridge.frame_bytes(10, extra=extra))
    f = hal.next_frame(2.0)
    assert f.frame_seq == 10 and len(f.mocap) == 1 and f.ground_truth is not None and f.servos is not None
    assert [s.t for s in f.imu] == pytest.approx([0.0925, 0.095, 0.0975, 0.1, 0.1002])  # the good one behind
    assert f.rejected == 0
    assert hal.stats.garbage_bytes > 0 and hal.stats.bad_packets > 0
    # the link is still in step: the next frame decodes cleanly
    bridge.send(bridge.frame_bytes(11))
    assert hal.next_frame(2.0).frame_seq == 11


def test_false_start_with_a_long_length_cannot_stall_the_link(link):
    bridge, hal = link
    # a start marker claiming a 255-byte payload, then a short complete frame and silence: the head would never
    # complete; the valid packet inside it proves it a false start
    short = bridge.pack(mavlink.MAVLink_dragon_sim_frame_message(5000, 3, 10_000, 1))
    bridge.send(b"\xfd\xff\x00\x00" + short)
    f = hal.next_frame(2.0)
    assert f.frame_seq == 3
    assert hal.stats.garbage_bytes >= 4


def test_rejected_sensor_messages_are_counted_and_dropped(link):
    bridge, hal = link
    nan_imu = bridge.pack(mavlink.MAVLink_highres_imu_message(99_000, NAN, 0, -G, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x3F))
    hb = bridge.pack(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    txt = bridge.pack(mavlink.MAVLink_statustext_message(4, b"command rejected: n_esc 7"))
    bridge.send(bridge.frame_bytes(10, extra=nan_imu + hb + txt))
    f = hal.next_frame(2.0)
    assert f.rejected == 1 and len(f.imu) == 4
    assert hal.stats.rejected == 1 and hal.stats.ignored == 1 and "non-finite" in hal.stats.last_error
    assert hal.stats.bridge_text == "command rejected: n_esc 7"


def test_a_long_bridge_text_arrives_whole(link):
    """The bridge chunks STATUSTEXT past 50 characters (params/mavlink/statustext.py); the link joins them."""
    bridge, hal = link
    text = "rejected actuator command: servo_target 40000 outside int16 for servo 3 of 12"
    chunks = [bridge.pack(mavlink.MAVLink_statustext_message(4, text[i:i + 50].encode(), 7, i // 50))
              for i in range(0, len(text), 50)]
    bridge.send(bridge.frame_bytes(10, extra=chunks[0]))
    hal.next_frame(2.0)
    assert hal.stats.bridge_text == ""                   # half a message: nothing said yet
    bridge.send(bridge.frame_bytes(11, extra=chunks[1]))
    hal.next_frame(2.0)
    assert hal.stats.bridge_text == text


def test_send_command_reaches_the_bridge(link):
    bridge, hal = link
    duty = np.linspace(0.55, 0.9, 8)
    counts = np.arange(2000, 2014)
    hal.send_command(42, 420_000, duty, counts, True, 0x3FFF)
    c = bridge.command()
    assert c.get_type() == "DRAGON_ACTUATOR_COMMAND"
    assert (c.frame_seq, c.time_usec, c.n_esc, c.n_servo, c.armed, c.servo_torque_enable) == (42, 420_000, 8, 14, 1,
                                                                                              0x3FFF)
    assert np.allclose(c.esc_duty[:8], duty, atol=1e-7) and c.esc_duty[8:] == [0.0] * 8
    assert list(c.servo_target[:14]) == counts.tolist()
    assert (c.get_srcSystem(), c.get_srcComponent()) == (1, 1)


@pytest.mark.parametrize("duty,counts,mask", [([NAN] + [0.5] * 7, [2047] * 14, 0), ([1.5] * 8, [2047] * 14, 0),
                                              ([0.5] * 17, [2047] * 14, 0), ([0.5] * 8, [40000] * 14, 0),
                                              ([0.5] * 8, [2047] * 14, -1), ([0.5] * 8, [2047] * 25, 0)])
def test_send_command_rejects_bad_output_and_sends_nothing(link, duty, counts, mask):
    bridge, hal = link
    with pytest.raises(ValueError, match="send_command"):
        hal.send_command(1, 10_000, duty, counts, True, mask)
    hal.send_command(2, 20_000, [0.5] * 8, [2047] * 14, False, 0)
    c = bridge.command()
    assert c.frame_seq == 2 and c.armed == 0  # the first thing the bridge sees is the valid command
    assert hal.stats.commands_sent == 1


def test_lockstep_exchange_and_skipped_frames(link):
    bridge, hal = link
    for k in list(range(1, 30)) + [35]:  # free-running bridge skipped 30..34
        bridge.send(bridge.frame_bytes(k, imu_rate=200))
        f = hal.next_frame(2.0)
        hal.send_command(f.frame_seq, int(round(f.t * 1e6)), [0.0] * 8, [2047] * 14, False, 0)
        assert bridge.command().frame_seq == k
    assert hal.stats.frames == 30 and hal.stats.frames_skipped == 5


def test_timeout_keeps_partial_frame_and_disconnect_is_reported(link):
    bridge, hal = link
    data = bridge.frame_bytes(10)
    bridge.send(data[:-5])
    with pytest.raises(SitlTimeout):
        hal.next_frame(0.3)
    bridge.send(data[-5:])
    assert hal.next_frame(2.0).frame_seq == 10
    bridge.conn.close()
    bridge.conn = None
    with pytest.raises(SitlDisconnected):
        hal.next_frame(2.0)
    with pytest.raises(SitlDisconnected):
        hal.send_command(1, 0, [0.0] * 8, [2047] * 14, False, 0)


def test_connect_retries_until_the_bridge_listens():
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    started = {}

    def late_bridge():
        time.sleep(0.3)
        started["bridge"] = FakeBridge(port)

    th = threading.Thread(target=late_bridge)
    th.start()
    hal = SitlTransport(port=port)
    try:
        hal.connect(timeout=5.0)
        assert hal.connected
    finally:
        th.join(5.0)
        hal.close()
        started["bridge"].close()


def test_connect_times_out_without_a_bridge():
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    with pytest.raises(SitlTimeout, match=str(port)):
        SitlTransport(port=port).connect(timeout=0.3)


def test_reconnect_starts_a_new_run():
    bridge = FakeBridge()
    hal = SitlTransport(port=bridge.port)
    try:
        hal.connect(timeout=2.0)
        bridge.accept()
        bridge.send(bridge.frame_bytes(50))
        assert len(hal.next_frame(2.0).imu) == 4
        bridge.conn.close()
        hal.connect(timeout=2.0)          # the bridge restarted: its clock starts over
        bridge.accept()
        bridge.send(bridge.frame_bytes(1))
        f = hal.next_frame(2.0)
        assert f.frame_seq == 1 and len(f.imu) == 4 and len(f.mocap) == 1 and f.rejected == 0
        assert f.battery is None         # nothing carried over from the previous run (battery only at k % 10)
    finally:
        hal.close()
        bridge.close()


def _recv_exactly(conn, n, timeout=2.0):
    conn.settimeout(timeout)
    data = b""
    while len(data) < n:
        chunk = conn.recv(n - len(data))
        assert chunk, "link closed"
        data += chunk
    return data


def test_command_bytes_identical_to_pymavlink(link):
    """send_command and send pack through the shared wire packer: byte for byte what pymavlink sends (one running
    sequence number, sysid/compid 1/1), including the wrap of the sequence number."""
    bridge, hal = link
    ref = mavlink.MAVLink(None, 1, 1)
    rng = np.random.default_rng(5)
    expect = b""
    for k in range(300):
        n_esc, n_servo = int(rng.integers(0, 17)), int(rng.integers(0, 25))
        duty = rng.uniform(0.0, 1.0, n_esc)
        if k % 7 == 0:
            duty[:] = 0.0                           # with few servos: zeros at the payload's end (truncated)
        counts = rng.integers(-32768, 32768, n_servo)
        armed, mask = bool(k % 2), int(rng.integers(0, 2 ** 32))
        seq, t_us = int(rng.integers(0, 2 ** 32)), int(rng.integers(0, 2 ** 63))
        hal.send_command(seq, t_us, duty, counts, armed, mask)
        esc = duty.tolist() + [0.0] * (16 - n_esc)
        srv = counts.tolist() + [0] * (24 - n_servo)
        expect += ref.dragon_actuator_command_encode(t_us, seq, n_esc, n_servo, int(armed), mask, esc, srv).pack(ref)
        ref.seq = (ref.seq + 1) % 256
        if k % 50 == 0:
            cmd = mavlink.MAVLink_command_long_message(0, 0, 31000, 0, 1.0, 2.0, 0, 0, 0, 0, 0)
            hal.send(cmd)
            expect += cmd.pack(ref)
            ref.seq = (ref.seq + 1) % 256
    assert _recv_exactly(bridge.conn, len(expect)) == expect


def test_ground_truth_conversion_is_bit_identical_to_frames(link):
    bridge, hal = link
    rng = np.random.default_rng(9)
    cog, vel, rates = (rng.uniform(-5, 5, 3).tolist() for _ in range(3))
    gt_msg = mavlink.MAVLink_dragon_ground_truth_message(10_000, [1.0, 2.0, -3.0], [0.5, 0.5, 0.5, 0.5], cog, vel,
                                                         rates)
    bridge.send(bridge.pack(gt_msg) + bridge.pack(mavlink.MAVLink_dragon_sim_frame_message(10_000, 1, 10_000, 1)))
    gt = hal.next_frame(2.0).ground_truth
    f32 = lambda v: np.float32(v).astype(float)  # the wire carries float32
    assert gt.cog_position.tobytes() == frames.vec_ned_to_enu(f32(cog)).tobytes()
    assert gt.cog_velocity.tobytes() == frames.vec_ned_to_enu(f32(vel)).tobytes()
    assert gt.root_rates.tobytes() == frames.vec_frd_to_flu(f32(rates)).tobytes()
    assert gt.root_position.tobytes() == frames.vec_ned_to_enu([1.0, 2.0, -3.0]).tobytes()
    assert np.allclose(frames.quat_to_rot(gt.root_quaternion),
                       frames.quat_to_rot(frames.quat_ned_frd_to_enu_flu([0.5, 0.5, 0.5, 0.5])), atol=1e-12)


@pytest.mark.parametrize("delay", [0.0, 0.01, 0.08])
def test_lockstep_spin_wait_gets_frames_sent_during_and_after_the_spin(link, delay):
    """spin_s polls first (a frame within the spin), then blocks (a frame after it); a frame split across the
    two phases is put together; nothing is lost either way."""
    import threading
    bridge, hal = link
    hal.spin_s = 0.03
    for k in range(1, 4):
        data = bridge.frame_bytes(k)
        timer = threading.Timer(delay, bridge.send, args=(data[:40],))
        timer.start()
        threading.Timer(delay + 0.005, bridge.send, args=(data[40:],)).start()
        f = hal.next_frame(2.0)
        assert f.frame_seq == k and len(f.imu) == 4
        timer.join()


def test_lockstep_spin_wait_still_times_out_and_reports_a_disconnect(link):
    bridge, hal = link
    hal.spin_s = 0.02
    t0 = time.monotonic()
    with pytest.raises(SitlTimeout):
        hal.next_frame(0.1)               # spin 20 ms, then block for the rest of the 100 ms
    assert 0.09 <= time.monotonic() - t0 < 1.0
    hal.spin_s = 0.5                      # longer than the timeout: the timeout bounds the spin
    t0 = time.monotonic()
    with pytest.raises(SitlTimeout):
        hal.next_frame(0.05)
    assert time.monotonic() - t0 < 0.4
    bridge.conn.close()
    bridge.conn = None
    with pytest.raises(SitlDisconnected):
        hal.next_frame(2.0)


def test_short_waits_are_polled_never_left_to_a_blocking_wait(link):
    """A blocking wait can come back late (a socket timeout is rounded up to whole milliseconds: a 0.2 ms frame
    poll of the real-time loop took ~1.3 ms): waits shorter than SHORT_WAIT_S must never block; longer ones poll
    SHORT_WAIT_S, then block once for the rest. The socket stays non-blocking throughout (no timeout mode
    switches on the lockstep's path)."""
    from hal import sitl
    bridge, hal = link
    blocking = []
    real_wait = hal._wait_readable

    def recording_wait(timeout):
        blocking.append(timeout)
        return real_wait(timeout)

    hal._wait_readable = recording_wait
    for timeout in (0.0002, 0.001, 0.0019):
        with pytest.raises(SitlTimeout):
            hal.next_frame(timeout)
    assert blocking == []                               # non-blocking polls only
    with pytest.raises(SitlTimeout):
        hal.next_frame(0.05)                            # a long wait polls SHORT_WAIT_S, then blocks for the rest
    assert len(blocking) == 1 and 0.04 < blocking[0] <= 0.05 - sitl.SHORT_WAIT_S + 1e-3
    assert hal._sock.gettimeout() == 0.0
    bridge.send(bridge.frame_bytes(3))
    assert hal.next_frame(1.0).frame_seq == 3
    assert len(blocking) <= 2 and hal._sock.gettimeout() == 0.0


def test_a_send_that_finds_the_socket_buffer_full_waits_for_room_then_gives_up(link, monkeypatch):
    """The socket is non-blocking: a command that does not fit the send buffer goes out in pieces as the bridge
    reads (every byte, in order), and when the bridge stops reading for SEND_TIMEOUT_S the link is lost."""
    import threading

    from hal import sitl
    bridge, hal = link
    hal._sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
    blob = bytes(range(256)) * 1024                      # 256 KiB: many times the send buffer
    got = bytearray()

    def read_all():
        bridge.conn.settimeout(2.0)
        while len(got) < len(blob):
            chunk = bridge.conn.recv(65536)
            if not chunk:
                break
            got.extend(chunk)

    reader = threading.Thread(target=read_all)
    reader.start()
    hal._send_bytes(blob)                                # blocks in select while the reader drains
    reader.join(5.0)
    assert bytes(got) == blob and hal.connected
    monkeypatch.setattr(sitl, "SEND_TIMEOUT_S", 0.2)
    with pytest.raises(SitlDisconnected, match="while sending"):
        for _ in range(64):                              # nobody reads now: the buffers fill, then 0.2 s pass
            hal._send_bytes(blob * 4)
    assert not hal.connected
