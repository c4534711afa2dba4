"""The scenario-driver sync: per-tick error sums of a window (vehicle side), shipped as float32 in the SYNC marker,
accumulated per phase by the driver, give the same RMS / max figures as the raw per-tick errors (numpy oracle);
the sync transport notices acks (and the stop request) without hiding any message from the GCS link."""
import numpy as np
import pytest

from flightstack.runtime import sync as S
from flightstack.runtime.sync import SyncTransport, WindowStats
from tools.sitl.scenarios import Accumulator


def test_window_sums_through_float32_markers_give_the_rms_of_every_tick():
    rng = np.random.default_rng(7)
    errors = rng.normal(0.0, [0.02, 0.03, 0.01, 0.004, 0.002, 0.006], size=(1000, 6))
    truth_pos = rng.normal(0.0, 0.01, size=(1000, 3))
    truth_att = rng.normal(0.0, 0.003, size=(1000, 3))
    w, acc = WindowStats(), Accumulator()
    for k in range(1000):
        w.add_control(errors[k], saturated=(k % 100 == 0))
        w.add_truth(truth_pos[k], truth_att[k], tilt=abs(truth_att[k, 0]))
        if k % 10 == 9:                                         # a marker every 10 ticks
            acc.add(list(np.float32(w.data)), t=0.01 * (k + 1))  # DEBUG_FLOAT_ARRAY carries float32
            w.reset()
    fig = acc.figures()
    assert fig["ticks"] == 1000 and fig["saturated_ticks"] == 10        # figures are rounded to 1e-5
    np.testing.assert_allclose(fig["rms_pos_err_m"], np.sqrt(np.mean(errors[:, :3] ** 2, axis=0)), rtol=1e-4, atol=6e-6)
    np.testing.assert_allclose(fig["rms_att_err_rad"], np.sqrt(np.mean(errors[:, 3:] ** 2, axis=0)), rtol=1e-4, atol=6e-6)
    np.testing.assert_allclose(fig["max_pos_err_m"], np.abs(errors[:, :3]).max(axis=0), rtol=1e-5, atol=6e-6)
    assert fig["max_att_err_rad"] == pytest.approx(np.abs(errors[:, 3:]).max(), rel=1e-5, abs=6e-6)
    t = fig["truth"]
    np.testing.assert_allclose(t["rms_pos_err_m"], np.sqrt(np.mean(truth_pos ** 2, axis=0)), rtol=1e-4, atol=6e-6)
    np.testing.assert_allclose(t["rms_att_err_rad"], np.sqrt(np.mean(truth_att ** 2, axis=0)), rtol=1e-4, atol=6e-6)
    assert (fig["from_s"], fig["to_s"]) == (0.1, 10.0)


class FakeMsg:
    def __init__(self, kind, name=b"", time_usec=0, data=()):
        self.kind, self.name, self.time_usec, self.data = kind, name, time_usec, list(data)

    def get_type(self):
        return self.kind


class FakeInner:
    class endpoint:
        url = "udpout:127.0.0.1:1"

    rx_dropped = 3

    def __init__(self, batches):
        self.batches = list(batches)

    def receive(self):
        return self.batches.pop(0) if self.batches else []


def test_sync_transport_passes_everything_and_records_acks_and_stop():
    cmd = FakeMsg("COMMAND_LONG")
    ack = FakeMsg("DEBUG_FLOAT_ARRAY", S.ACK_NAME.encode() + b"\0\0", 100_000, [0.0] * 58)
    other = FakeMsg("DEBUG_FLOAT_ARRAY", b"SYNC", 200_000, [1.0] * 58)      # a marker echo is no ack
    stop = FakeMsg("DEBUG_FLOAT_ARRAY", S.ACK_NAME.encode(), 300_000, [1.0] + [0.0] * 57)
    t = SyncTransport(FakeInner([[(None, cmd), (None, ack)], [(None, other)], [(None, stop)]]))
    assert t.receive() == [(None, cmd), (None, ack)]
    assert t.acked_usec == 100_000 and not t.stop_requested
    assert t.receive() == [(None, other)] and t.acked_usec == 100_000
    t.receive()
    assert t.acked_usec == 300_000 and t.stop_requested
    assert t.rx_dropped == 3


class RecordingInner(FakeInner):
    def __init__(self):
        super().__init__([])
        self.sent = []
        self.closed = False

    def send(self, data, peer=None):
        self.sent.append((peer, bytes(data)))

    def close(self):
        self.closed = True


def test_sync_transport_holds_packets_until_the_marker_and_sends_them_in_order():
    inner = RecordingInner()
    t = SyncTransport(inner)
    packets = [bytes([k]) * (10 + k) for k in range(5)]
    for p in packets[:3]:
        t.send(p)
    t.send(packets[3], peer=("127.0.0.1", 9))    # a reply to one peer breaks the run
    t.send(packets[4])
    assert inner.sent == []                      # nothing before the flush
    t.flush()
    assert inner.sent == [(None, b"".join(packets[:3])), (("127.0.0.1", 9), packets[3]), (None, packets[4])]
    t.flush()
    assert len(inner.sent) == 3                  # nothing twice
    t.send(b"late")
    t.close()                                    # closing sends what is held
    assert inner.sent[-1] == (None, b"late") and inner.closed


def test_sync_transport_batches_stay_below_the_datagram_limit():
    inner = RecordingInner()
    t = SyncTransport(inner)
    packet = bytes(280)                          # the largest MAVLink 2 packet
    for _ in range(1000):
        t.send(packet)
    t.flush()
    sizes = [len(d) for _, d in inner.sent]
    assert sum(sizes) == 280 * 1000 and max(sizes) <= S.BATCH_MAX_BYTES and all(s % 280 == 0 for s in sizes)


class MarkerLink:
    """The two things SyncPoint.sync uses of a GcsLink: `mav` to build the marker, `reply` to send it."""

    def __init__(self):
        from flightstack.link.dialect import PacketEncoder
        self.encoder = PacketEncoder(1, 1)
        self.mav = self.encoder.mav
        self.serviced = 0

    def reply(self, route, msg):
        route[0].send(self.encoder.pack(msg), route[1])

    def service(self, now, telemetry):
        self.serviced += 1


def test_real_time_sync_sends_the_marker_without_waiting_for_the_driver():
    from flightstack.link.dialect import parse_datagram
    inner = RecordingInner()
    point = S.SyncPoint(SyncTransport(inner), period=0.1, timeout=0.2)
    point.blocking = False
    link = MarkerLink()
    point.window.add_control([0.1] * 6, False)
    point.sync(0.5, link, None)                  # no driver answers: returns at once, nothing raised
    (msg,) = parse_datagram(inner.sent[0][1])
    assert msg.get_type() == "DEBUG_FLOAT_ARRAY" and msg.name == S.MARKER_NAME and msg.time_usec == 500_000
    assert msg.data[S.W_TICKS] == 1.0 and point.window.data[S.W_TICKS] == 0.0 and link.serviced == 0
    assert not point.due(0.55) and point.due(0.6)
    point.blocking = True                        # lockstep: the same marker waits for its ack
    with pytest.raises(S.SyncLost):
        point.sync(0.6, link, None)
    assert link.serviced >= 1
