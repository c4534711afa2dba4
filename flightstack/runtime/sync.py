"""Lockstep with a scripted ground station (`dragon fly --sync URL`, used by `dragon sitl`'s scenario driver).

The bridge makes the flight stack deterministic, but a GCS command arriving over UDP would land on a tick that
depends on OS scheduling. So the driver joins the lockstep: every `period` of simulation time (default 0.1 s),
between two ticks, the vehicle

1. takes the driver's answer to the previous marker: it waits (normally not at all) until that marker's ack, a
   DEBUG_FLOAT_ARRAY "SYNC_ACK" with its time_usec, has arrived, and hands everything the driver sent up to it
   (its commands and heartbeat) to the GcsLink now; an ack whose data[0] = 1 asks the vehicle to stop here;
2. services its GCS link as usual (the telemetry due at this time goes out),
3. sends a sync marker on the sync link: DEBUG_FLOAT_ARRAY name "SYNC", time_usec = the loop time, array_id = the
   marker's index, data = the statistics of the window since the previous marker (layout below),
4. flies on. What the driver sends is held by SyncTransport (not handed to the link) until step 1 of the next
   marker releases it.

The driver reads everything up to the marker (UDP between two loopback sockets keeps its order), decides, sends
its commands and heartbeat, then the ack, and nothing else until the next marker. Its answer is handled one
marker later (0.1 s of simulated time: a ground station's commands reach a real robot later than that), and in
exchange the lockstep pair never waits for the driver's turnaround (its wake-up and its Python: the bridge's
frame sat 0.45-0.78 ms on the markers' ticks, 67-72 us per tick on average, when the vehicle waited for each ack;
docs/sitl_protocol.md). What the
vehicle sends the driver between two markers is held and goes out with the marker, packed into as few datagrams
as fit: the driver then wakes once per marker instead of once per telemetry packet (a woken driver takes CPU
from the lockstep pair on a 2-core machine) and can simply block until the marker comes. Every driver command is
therefore handled at the tick of a marker, whatever the scheduling, and its COMMAND_ACK reaches the driver with
that marker. Same seed -> same flight -> same report. The wait is not loop work (not in the tick time).

The window statistics are sums over every tick of the window, so the driver's RMS figures use every tick (the
paper's e_r, e_R of eqs 23/26 from the controller, and the same errors against the simulator's ground truth when
the bridge sends DRAGON_GROUND_TRUTH), not a decimated telemetry stream.
"""
from __future__ import annotations

import math
import select
import time

import numpy as np

from flightstack.link.transport import Transport

MARKER_NAME = "SYNC"
GYRO_NAME = "GYRO"     # before each marker: the window's IMU gyro samples (body FLU, rad/s), GYRO_PER_MSG per message
GYRO_PER_MSG = 19      # samples (x, y, z) in data[0:57]; data[57] = samples in this message
GYRO_MAX = 400         # samples kept per window (a 0.1 s window at the bridge's 200 Hz IMU holds 20)
ACK_NAME = "SYNC_ACK"
DATA_LEN = 58

# window statistics layout (DEBUG_FLOAT_ARRAY.data, float32)
W_TICKS = 0            # ticks in the window
W_ER2 = 1              # 1..3: sum of e_r^2 (world x, y, z), controller
W_EATT2 = 4            # 4..6: sum of e_R^2 (body roll, pitch, yaw), controller
W_EATT_MAX = 7         # max |e_R| component
W_ER_MAX = 8           # 8..10: max |e_r| per axis
W_GT_TICKS = 11        # ticks with ground truth
W_GT_ER2 = 12          # 12..14: sum of squared CoG position error against the truth
W_GT_EATT2 = 15        # 15..17: sum of squared {CoG} attitude error against the truth
W_GT_EATT_MAX = 18
W_GT_ER_MAX = 19       # 19..21
W_GT_TILT_MAX = 22     # largest tilt of the true {CoG} z axis from vertical, rad
W_MODE = 23            # custom_mode at the marker
W_ARMED = 24
W_COG = 25             # 25..27: estimated CoG position, ENU
W_TARGET = 28          # 28..30: CoG target, ENU
W_GT_COG = 31          # 31..33: true CoG position, ENU (NaN without truth)
W_Q_ERR_MAX = 34       # max |q_meas - q_cmd| at the marker
W_SATURATED = 35       # ticks of the window whose allocation saturated
W_GT_VZ_MIN = 36       # most negative true CoG vertical velocity of the window (m/s; 0 when never descending)
W_GT_Z_MIN = 37        # lowest true CoG height of the window (m; NaN without truth)
W_PHI_RATE2 = 38       # sum over ticks of the mean over rotors of the measured gimbal roll rate^2, (rad/s)^2
W_PHI_TICKS = 39       # ticks with servo rates in the window
W_Q = 40               # 40..: measured joint angles at the marker (up to 18)
N_Q_MAX = DATA_LEN - W_Q


# the slots the ticks accumulate into (the others are set at the marker by the vehicle)
ACCUMULATED = tuple(range(W_TICKS, W_GT_TILT_MAX + 1)) + tuple(range(W_SATURATED, W_PHI_TICKS + 1))
_ACCUMULATED_INDEX = np.array(ACCUMULATED)


class WindowStats:
    """Accumulates the per-tick errors of one sync window into `acc` (the marker's layout); `data` folds the
    accumulated slots into the window's array, whose other slots the vehicle fills at the marker. The vehicle's
    tick adds with one compiled kernel (runtime/sync_kernel.py: window_tick); the methods below are the same
    float64 operations in the same order, so the same sums."""

    def __init__(self) -> None:
        self._data = np.zeros(DATA_LEN)
        self.acc = np.zeros(DATA_LEN)
        self.gyro = np.zeros((GYRO_MAX, 3))
        self.n_gyro = 0

    @property
    def data(self) -> np.ndarray:
        """The window in the marker's layout (the accumulated slots as of now)."""
        self._data[_ACCUMULATED_INDEX] = self.acc[_ACCUMULATED_INDEX]
        return self._data

    def reset(self) -> None:
        self._data[:] = 0.0
        self.acc[:] = 0.0
        self.n_gyro = 0

    def add_gyro(self, gyro) -> None:
        """One IMU gyro sample as the vehicle received it (the series of the paper's Fig. 14)."""
        if self.n_gyro < GYRO_MAX:
            self.gyro[self.n_gyro] = gyro
            self.n_gyro += 1

    def add_roll_rates(self, phi_rate) -> None:
        """The measured gimbal roll rates of one tick (servo states)."""
        n = len(phi_rate)
        if n:
            d = self.acc
            d[W_PHI_RATE2] += float(np.dot(phi_rate, phi_rate)) / n
            d[W_PHI_TICKS] += 1.0

    def add_control(self, errors, saturated: bool) -> None:
        d = self.acc
        d[W_TICKS] += 1.0
        errors = _floats(errors)
        for k in range(3):
            e = errors[k]
            d[W_ER2 + k] += e * e
            a = abs(e)
            if a > d[W_ER_MAX + k]:
                d[W_ER_MAX + k] = a
            e = errors[3 + k]
            d[W_EATT2 + k] += e * e
            a = abs(e)
            if a > d[W_EATT_MAX]:
                d[W_EATT_MAX] = a
        if saturated:
            d[W_SATURATED] += 1.0

    def add_truth(self, e_pos, e_att, tilt: float) -> None:
        d = self.acc
        d[W_GT_TICKS] += 1.0
        e_pos, e_att = _floats(e_pos), _floats(e_att)
        for k in range(3):
            e = e_pos[k]
            d[W_GT_ER2 + k] += e * e
            a = abs(e)
            if a > d[W_GT_ER_MAX + k]:
                d[W_GT_ER_MAX + k] = a
            e = e_att[k]
            d[W_GT_EATT2 + k] += e * e
            a = abs(e)
            if a > d[W_GT_EATT_MAX]:
                d[W_GT_EATT_MAX] = a
        tilt = float(tilt)
        if tilt > d[W_GT_TILT_MAX]:
            d[W_GT_TILT_MAX] = tilt

    def add_truth_height(self, z: float, vz: float) -> None:
        """True CoG height and vertical velocity of one tick (impact speed and touchdown of the fault reports)."""
        d = self.acc
        z, vz = float(z), float(vz)
        if vz < d[W_GT_VZ_MIN]:
            d[W_GT_VZ_MIN] = vz
        if d[W_GT_TICKS] <= 1.0 or z < d[W_GT_Z_MIN]:
            d[W_GT_Z_MIN] = z


def _floats(values) -> list:
    """A vector's values as Python floats (the same doubles)."""
    return values.tolist() if isinstance(values, np.ndarray) else [float(v) for v in values]


def truth_rotation(q) -> np.ndarray:
    """params.rotation.quat_to_rot(q) bit for bit (normalised by sqrt(q.q) as np.linalg.norm does, the nine
    entries in the same float operations), on Python floats: the per-tick truth errors of the sync window
    (tests/test_sync_window_fast.py compares)."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = (q / math.sqrt(float(q.dot(q)))).tolist()
    return np.array(((1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)),
                     (2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)),
                     (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))))


BATCH_MAX_BYTES = 48 * 1024   # one held datagram to the driver stays well below UDP's 65507-byte limit


class SyncTransport(Transport):
    """A GCS transport (the driver's link) that notices the driver's sync acks as messages pass through it to
    the GcsLink, and holds what is sent to the driver until `flush()` (at each marker), packets in order, in
    datagrams of at most BATCH_MAX_BYTES; everything else is the wrapped transport's. With `hold_input` (the
    lockstep) what the driver sends is also held, and reaches the link only once `release_through_ack` let it."""

    def __init__(self, inner: Transport) -> None:
        super().__init__(inner.endpoint)
        self.inner = inner
        self.acked_usec = -1
        self.stop_requested = False
        self.hold_input = False
        self._inbox: list = []          # (peer, msg) arrived, held
        self._released: list = []       # (peer, msg) the next receive() hands on
        self._held: list[tuple[object, list[bytes]]] = []   # (peer, its run of packets) in send order
        self._held_bytes = 0

    def receive(self):
        msgs = self.inner.receive()
        if self.hold_input:
            if msgs:
                self._inbox.extend(msgs)
            msgs, self._released = self._released, []
        for _, msg in msgs:
            if _is_ack(msg):
                self.acked_usec = max(self.acked_usec, int(msg.time_usec))
                if msg.data and msg.data[0] == 1.0:
                    self.stop_requested = True
        return msgs

    def pump(self) -> None:
        """Read what has arrived into the held input (a wait for an ack)."""
        msgs = self.inner.receive()
        if msgs:
            self._inbox.extend(msgs)

    def release_through_ack(self, t_usec: int) -> bool:
        """Move everything held up to and including the first ack of a marker at or after t_usec to what the next
        receive() hands on; False (nothing moved) while no such ack is held."""
        inbox = self._inbox
        for i, (_, msg) in enumerate(inbox):
            if _is_ack(msg) and int(msg.time_usec) >= t_usec:
                self._released.extend(inbox[:i + 1])
                del inbox[:i + 1]
                return True
        return False

    def wait_readable(self, timeout: float) -> None:
        sock = getattr(self.inner, "sock", None)
        if sock is None:
            time.sleep(min(timeout, 0.001))
            return
        select.select([sock], [], [], max(0.0, timeout))

    def send(self, data: bytes, peer=None) -> None:
        """Held until the next flush (a batch that would grow past BATCH_MAX_BYTES goes out first)."""
        if self._held_bytes + len(data) > BATCH_MAX_BYTES:
            self.flush()
        held = self._held
        if held and held[-1][0] == peer:
            held[-1][1].append(data)
        else:
            held.append((peer, [data]))
        self._held_bytes += len(data)

    def flush(self) -> None:
        """Send everything held, one datagram per run of packets to the same peer."""
        held, self._held, self._held_bytes = self._held, [], 0
        for peer, packets in held:
            self.inner.send(b"".join(packets), peer)

    # delegation

    def peers(self):
        return self.inner.peers()

    def note_peer(self, peer, trusted: bool = False) -> None:
        self.inner.note_peer(peer, trusted)

    def local_address(self):
        return self.inner.local_address()

    def close(self) -> None:
        self.flush()
        self.inner.close()

    @property
    def rx_dropped(self):  # read by the link for SYS_STATUS
        return self.inner.rx_dropped

    @rx_dropped.setter
    def rx_dropped(self, value) -> None:
        pass


def _is_ack(msg) -> bool:
    return msg.get_type() == "DEBUG_FLOAT_ARRAY" and _name(msg.name) == ACK_NAME


def _name(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00")[0]


class SyncLost(RuntimeError):
    """The driver did not acknowledge a marker in time."""


class SyncPoint:
    """The vehicle side: `due(now)` and `sync(now, link, telemetry)` at the marker cadence."""

    def __init__(self, transport: SyncTransport, period: float, timeout: float = 60.0) -> None:
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"sync period {period!r} must be a positive number of seconds")
        self.transport, self.period, self.timeout = transport, float(period), float(timeout)
        self.window = WindowStats()
        self.index = 0
        self._next = None
        self.wait_s = 0.0            # wall time spent waiting for the driver, in total
        self._awaited_usec: int | None = None   # the marker whose ack the next take_answer waits for
        # False in real time: the marker goes out but the loop keeps its deadlines (no determinism to keep
        # there, and a wait for the driver would make the loop miss them); the driver's commands and acks are
        # then handled whenever they arrive
        self.blocking = True

    def due(self, now: float) -> bool:
        return self._next is None or now >= self._next - 1e-9

    def take_answer(self, now: float, link, telemetry) -> None:
        """Lockstep: wait until the driver's ack of the previous marker has arrived and hand everything it sent up
        to it to the link now (its commands are handled at this tick, whatever the scheduling); SyncLost after
        `timeout`. Nothing to take in real time or before the first marker."""
        t_usec = self._awaited_usec
        if t_usec is None:
            return
        self._awaited_usec = None
        transport = self.transport
        t0 = time.monotonic()
        deadline = t0 + self.timeout
        while not transport.release_through_ack(t_usec):
            left = deadline - time.monotonic()
            if left <= 0:
                raise SyncLost(f"the scenario driver did not acknowledge sync marker t={t_usec * 1e-6:.3f} s within "
                               f"{self.timeout:g} s")
            transport.wait_readable(min(left, 0.5))
            transport.pump()
        self.wait_s += time.monotonic() - t0
        link.service(now, telemetry)

    def sync(self, now: float, link, telemetry) -> None:
        """Send the marker with the window's statistics; in lockstep its answer is taken at the next marker."""
        t_us = int(round(now * 1e6))
        w = self.window
        for k in range(0, w.n_gyro, GYRO_PER_MSG):
            m = min(GYRO_PER_MSG, w.n_gyro - k)
            chunk = [0.0] * DATA_LEN
            chunk[:3 * m] = w.gyro[k:k + m].ravel().tolist()
            chunk[DATA_LEN - 1] = float(m)
            link.reply((self.transport, None),
                       link.mav.debug_float_array_encode(t_us, GYRO_NAME.encode(), self.index & 0xFFFF, chunk))
        data = [float(v) for v in self.window.data]
        msg = link.mav.debug_float_array_encode(t_us, MARKER_NAME.encode(), self.index & 0xFFFF, data)
        link.reply((self.transport, None), msg)
        self.transport.flush()
        self.index += 1
        self._next = (now if self._next is None else self._next) + self.period
        if self._next <= now:
            self._next = now + self.period
        self.window.reset()
        if self.blocking:
            self.transport.hold_input = True
            self._awaited_usec = t_us
