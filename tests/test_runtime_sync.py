"""The scenario-driver sync: per-tick error sums of a window (vehicle side), shipped as float32 in the SYNC marker,
accumulated per phase by the driver, give the same RMS / max figures as the raw per-tick errors (numpy oracle);
the sync transport notices acks (and the stop request) without hiding any message from the GCS link, and in
lockstep hands the driver's answer to a marker on at the next marker, never before."""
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
    point.blocking = True                        # lockstep: the marker goes out at once too ...
    point.sync(0.6, link, None)
    assert len(inner.sent) == 2
    with pytest.raises(S.SyncLost):              # ... and its answer is waited for at the next marker
        point.take_answer(0.7, link, None)
    assert link.serviced == 0                    # nothing handed to the link without the ack


class ServicingLink(MarkerLink):
    """A GcsLink's use of the transport: each service() receives what the transport hands on."""

    def __init__(self, transport):
        super().__init__()
        self.transport, self.handled = transport, []

    def service(self, now, telemetry):
        self.serviced += 1
        self.handled += [(now, msg) for _, msg in self.transport.receive()]


def _ack(t_usec, stop=False):
    return FakeMsg("DEBUG_FLOAT_ARRAY", S.ACK_NAME.encode(), t_usec, [1.0 if stop else 0.0] + [0.0] * 57)


def test_lockstep_holds_the_drivers_answer_until_the_next_marker_takes_it():
    """What the driver sends after marker k (commands, then the ack) reaches the link at marker k + 1, however
    the datagrams fall between the ticks; what follows the ack waits for the marker after."""
    cmd, hb, late = FakeMsg("COMMAND_LONG"), FakeMsg("HEARTBEAT"), FakeMsg("COMMAND_LONG")
    ack1, ack2 = _ack(100_000), _ack(200_000, stop=True)
    inner = RecordingInner()
    # what each inner.receive() finds: the three ticks' services, then the wait at the next marker
    inner.batches = [[(None, cmd)], [], [], [(None, hb), (None, ack1), (None, late)]]
    transport = SyncTransport(inner)
    point = S.SyncPoint(transport, period=0.1, timeout=1.0)
    link = ServicingLink(transport)
    point.take_answer(0.1, link, None)           # before the first marker: nothing to take, no wait
    assert link.serviced == 0
    point.sync(0.1, link, None)
    for now in (0.11, 0.12, 0.13):               # the ticks' link service: nothing of the driver's handed on
        link.service(now, None)
    assert link.handled == [] and transport.acked_usec == -1
    point.take_answer(0.2, link, None)
    assert link.handled == [(0.2, cmd), (0.2, hb), (0.2, ack1)]
    assert transport.acked_usec == 100_000 and not transport.stop_requested
    point.sync(0.2, link, None)
    inner.batches = [[(None, ack2)]]
    link.service(0.21, None)
    assert len(link.handled) == 3                # `late` and the next ack are held
    point.take_answer(0.3, link, None)
    assert link.handled[3:] == [(0.3, late), (0.3, ack2)] and transport.stop_requested


def test_lockstep_without_the_drivers_ack_is_sync_lost_and_hands_nothing_on():
    cmd = FakeMsg("COMMAND_LONG")
    inner = RecordingInner()
    inner.batches = [[(None, cmd), (None, _ack(50_000))]]       # an ack of an older marker is not this one's
    transport = SyncTransport(inner)
    point = S.SyncPoint(transport, period=0.1, timeout=0.05)
    link = ServicingLink(transport)
    point.sync(0.1, link, None)
    with pytest.raises(S.SyncLost, match="t=0.100 s"):
        point.take_answer(0.2, link, None)
    assert link.serviced == 0 and link.handled == []
