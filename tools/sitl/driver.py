"""The scenario driver's ground-station side: one UDP socket to the vehicle's sync link, MAVLink in and out.

It acts as an ordinary GCS (HEARTBEAT as MAV_TYPE_GCS, COMMAND_LONG, reads HEARTBEAT / SYS_STATUS / STATUSTEXT /
COMMAND_ACK) and joins the lockstep of flightstack/runtime/sync.py: `next_marker()` reads until the vehicle's next
"SYNC" marker, updating the vehicle view from everything before it; commands sent afterwards, and `ack()`, which
closes the answer, are handled by the vehicle at the next marker's tick (it flies on meanwhile; their
COMMAND_ACKs come with that marker). All times here are simulation times.
"""
from __future__ import annotations

import math
import select
import socket
import time
from dataclasses import dataclass, field

from flightstack.link.api import RESULT_NAMES
from flightstack.link.modes import mode_name
from flightstack.link.signing import LinkSigning
from flightstack.runtime import sync as S
from params.mavlink import dragon as mavlink
from params.mavlink.wire import FramingStats, split_packets

GCS_SYSID, GCS_COMPID = 255, 190
VEHICLE_SYSID, VEHICLE_COMPID = 1, 1
MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID = 6, 8
PREARM_BIT = mavlink.MAV_SYS_STATUS_PREARM_CHECK
COMMAND_NAMES = {
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: "ARM_DISARM", mavlink.MAV_CMD_NAV_TAKEOFF: "TAKEOFF",
    mavlink.MAV_CMD_NAV_LAND: "LAND", mavlink.MAV_CMD_DRAGON_TRANSFORM: "TRANSFORM",
    mavlink.MAV_CMD_DO_SET_MODE: "SET_MODE", mavlink.MAV_CMD_DO_REPOSITION: "REPOSITION",
}


class DriverError(RuntimeError):
    """The vehicle stopped answering (process gone, sync lost)."""


@dataclass
class Marker:
    t: float                 # loop time of the marker, s
    time_usec: int
    index: int
    data: list[float]
    gyro: list[tuple[float, float, float]] = field(default_factory=list)   # the window's IMU gyro samples

    def get(self, i: int) -> float:
        return self.data[i]

    def vec(self, i: int, n: int = 3) -> list[float]:
        return self.data[i:i + n]


@dataclass
class PendingCommand:
    command: int
    name: str
    sent_t: float
    result: int | None = None


@dataclass
class VehicleView:
    """What the GCS knows about the vehicle, from its messages."""
    mode: str = "UNKNOWN"
    armed: bool = False
    system_status: int = 0
    prearm_ok: bool = False
    heartbeats: int = 0
    texts: list[tuple[float, int, str]] = field(default_factory=list)   # (t, severity, text)
    loop_status: object = None


class DriverLag:
    """How far the real-time driver trailed the vehicle: per scenario step, how many sync markers had queued up
    (1 = none missed; k = the driver was (k - 1) sync periods behind when it looked)."""

    def __init__(self) -> None:
        self.batches: list[int] = []

    def note(self, batch: int) -> None:
        self.batches.append(batch)

    def figures(self, period: float) -> dict:
        b = sorted(self.batches)
        if not b:
            return {"steps": 0}
        return {"steps": len(b), "markers": sum(b), "steps_with_queued_markers": sum(1 for k in b if k > 1),
                "behind_s_p99": round((b[min(len(b) - 1, int(0.99 * len(b)))] - 1) * period, 3),
                "behind_s_max": round((b[-1] - 1) * period, 3)}


class SitlGcs:
    """Ground station on 127.0.0.1 (`port` 0 = any free port; `address` says which)."""

    def __init__(self, port: int = 0, signing_key: bytes | None = None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.address = self.sock.getsockname()
        self.mav = mavlink.MAVLink(None, GCS_SYSID, GCS_COMPID)
        self.signing = LinkSigning(signing_key)   # signs what we send when the vehicle requires it
        self.framing = FramingStats()
        self._outbox: list[bytes] = []      # packets sent with the next ack
        self.peer: tuple | None = None
        self.view = VehicleView()
        self.commands: list[PendingCommand] = []
        self.now = 0.0
        self.markers = 0
        # `dragon bench lockstep` (tools/bench_lockstep.py): perf_counter_ns at each wait for a marker and at each
        # datagram read; None: not recorded
        self.timeline: dict | None = None
        self._next_heartbeat = 0.0
        self.heartbeats = True              # False: this GCS falls silent (the GCS-loss fault scenario)
        self._chunks: dict[int, list[str]] = {}
        self.observers: list = []           # fn(msg) for every vehicle message (scenarios with protocols of their own)
        self._gyro: list[tuple[float, float, float]] = []
        self.lag = DriverLag()

    def close(self) -> None:
        self.sock.close()

    # ------------------------------------------------------------------ input
    def next_marker(self, timeout: float, alive=lambda: True) -> Marker:
        """Read messages until the next SYNC marker (wall `timeout`; `alive()` False aborts early). The vehicle
        holds what it sends us between markers and sends it with the marker (runtime/sync.py), so this blocks
        and wakes about once per marker. Each datagram is decoded on its own (a truncated one loses only its
        tail)."""
        if self.timeline is not None:
            self.timeline["wait"].append(time.perf_counter_ns())
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise DriverError(f"no sync marker from the vehicle within {timeout:g} s (t={self.now:.2f} s)")
            r, _, _ = select.select([self.sock], [], [], min(left, 0.25))
            if not r:
                if not alive():
                    raise DriverError(f"the flight stack exited (t={self.now:.2f} s)")
                continue
            data, addr = self.sock.recvfrom(65535)
            if self.timeline is not None:
                self.timeline["datagram_in"].append(time.perf_counter_ns())
            self.peer = addr
            marker = None
            for msg in split_packets(bytearray(data), self.framing):
                m = self._handle(msg)
                if m is not None:
                    marker = m
            if marker is not None:
                return marker

    def newest_markers(self, timeout: float, alive=lambda: True) -> list[Marker]:
        """Real time: every marker that has arrived, oldest first, the newest last (blocks for the first as
        `next_marker`). The vehicle does not wait for the driver there, so a driver descheduled on a loaded
        machine finds several markers queued; reading them all before the scenario's next step keeps it on the
        vehicle's current state and clock (every window still counted) instead of working through a backlog
        and falling behind for good (a command's ACK wait then starts at the vehicle's time, not seconds before
        it). How many were queued is noted (`lag`)."""
        markers = [self.next_marker(timeout, alive)]
        while select.select([self.sock], [], [], 0.0)[0]:
            data, addr = self.sock.recvfrom(65535)
            if self.timeline is not None:
                self.timeline["datagram_in"].append(time.perf_counter_ns())
            self.peer = addr
            for msg in split_packets(bytearray(data), self.framing):
                m = self._handle(msg)
                if m is not None:
                    markers.append(m)
        self.lag.note(len(markers))
        return markers

    def _handle(self, msg) -> Marker | None:
        if msg.get_srcSystem() != VEHICLE_SYSID or msg.get_srcComponent() != VEHICLE_COMPID:
            return None
        for fn in self.observers:
            fn(msg)
        kind = msg.get_type()
        v = self.view
        if kind == "DEBUG_FLOAT_ARRAY" and S._name(msg.name) == S.MARKER_NAME:
            self.now = msg.time_usec * 1e-6
            self.markers += 1
            d = list(msg.data)
            v.mode = mode_name(int(d[S.W_MODE]))
            v.armed = d[S.W_ARMED] > 0.5
            gyro, self._gyro = self._gyro, []
            return Marker(self.now, int(msg.time_usec), int(msg.array_id), d, gyro)
        if kind == "DEBUG_FLOAT_ARRAY" and S._name(msg.name) == S.GYRO_NAME:
            d = msg.data
            m = int(d[S.DATA_LEN - 1])
            if 0 < m <= S.GYRO_PER_MSG:
                self._gyro.extend((d[3 * k], d[3 * k + 1], d[3 * k + 2]) for k in range(m))
            return None
        if kind == "HEARTBEAT":
            v.heartbeats += 1
            v.system_status = msg.system_status
        elif kind == "SYS_STATUS":
            v.prearm_ok = bool(msg.onboard_control_sensors_health & PREARM_BIT)
        elif kind == "STATUSTEXT":
            self._text(msg)
        elif kind == "COMMAND_ACK":
            for c in self.commands:
                if c.command == msg.command and c.result is None:
                    c.result = int(msg.result)
                    break
        elif kind == "DRAGON_LOOP_STATUS":
            v.loop_status = msg
        return None

    def _text(self, msg) -> None:
        text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("ascii", "replace")
        text = text.split("\x00")[0]
        mid = getattr(msg, "id", 0)
        if mid:   # chunked: assemble until the short (NUL-terminated) chunk
            parts = self._chunks.setdefault(mid, [])
            parts.append(text)
            if len(text) == 50:
                return
            text = "".join(self._chunks.pop(mid))
        self.view.texts.append((self.now, int(msg.severity), text))

    # ------------------------------------------------------------------ output
    def _send(self, msg) -> None:
        """Held until the marker's ack: the whole answer goes out as one datagram."""
        if self.peer is None:
            raise DriverError("no vehicle heard yet")
        self._outbox.append(self.signing.sign(msg.pack(self.mav)))

    def send(self, msg) -> None:
        """Send any message to the vehicle (with the next marker's ack)."""
        self._send(msg)

    def command(self, command: int, *params: float) -> PendingCommand:
        p = list(params) + [0.0] * (7 - len(params))
        self._send(self.mav.command_long_encode(VEHICLE_SYSID, VEHICLE_COMPID, command, 0, *p))
        pc = PendingCommand(command, COMMAND_NAMES.get(command, str(command)), self.now)
        self.commands.append(pc)
        return pc

    def command_int(self, command: int, frame: int, p1: float, p2: float, p3: float, p4: float, x: int, y: int,
                    z: float) -> PendingCommand:
        self._send(self.mav.command_int_encode(VEHICLE_SYSID, VEHICLE_COMPID, frame, command, 0, 0, p1, p2, p3, p4,
                                               x, y, z))
        pc = PendingCommand(command, COMMAND_NAMES.get(command, str(command)), self.now)
        self.commands.append(pc)
        return pc

    def ack(self, marker: Marker, stop: bool = False) -> None:
        """Heartbeat if due, then the marker's acknowledgement (nothing may follow it before the next marker)."""
        if self.heartbeats and self.now >= self._next_heartbeat:
            self._next_heartbeat = self.now + 1.0
            self._send(self.mav.heartbeat_encode(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, 0))
        data = [1.0 if stop else 0.0] + [0.0] * (S.DATA_LEN - 1)
        self._send(self.mav.debug_float_array_encode(marker.time_usec, S.ACK_NAME.encode(), marker.index & 0xFFFF,
                                                     data))
        out, self._outbox = b"".join(self._outbox), []
        self.sock.sendto(out, self.peer)


def result_name(result: int | None) -> str:
    return "NO_ACK" if result is None else RESULT_NAMES.get(result, str(result))


def finite(x: float) -> bool:
    return isinstance(x, float) and math.isfinite(x)
