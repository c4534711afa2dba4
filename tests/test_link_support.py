"""Shared test support for the GCS link tests (no tests here): a small vehicle harness (the real GcsLink, a real
ParameterRegistry and a simple commander), and a ground station built on pymavlink's mavutil, the independent
MAVLink implementation the link is checked against.

The vehicle clock is stepped by the tests, so rates are counted in vehicle time (deterministic); only network
delivery needs wall-clock waits, and every one of them is bounded.
"""
from __future__ import annotations

import select
import socket
import threading
import time
from contextlib import contextmanager

import pytest
from pymavlink import mavutil

from flightstack.link import CommandResult, FlightMode, GcsLink, VehicleTelemetry
from flightstack.link.dialect import mavlink as dialect, parse_datagram
from flightstack.link.transport import Endpoint, Transport
from flightstack.parameters import ParameterRegistry


@contextmanager
def dragon_dialect():
    """Let mavutil build its parser from the DRAGON dialect, without leaving the module global changed for other
    tests (a mavutil connection keeps the parser it was built with)."""
    saved = mavutil.mavlink
    mavutil.mavlink = dialect
    try:
        yield
    finally:
        mavutil.mavlink = saved


WAIT_S = 3.0  # upper bound for any single network wait


class SimpleCommander:
    """A minimal commander: DISARMED -> IDLE (armed) -> TAKEOFF -> ... Refusals change nothing."""

    def __init__(self, poses=("normal", "straight", "transformed")) -> None:
        self.poses = list(poses)
        self.armed = False
        self.mode = FlightMode.DISARMED
        self.prearm_reasons: list[str] = []
        self.calls: list[tuple] = []
        self.raise_on: set[str] = set()

    def _record(self, name, *args):
        self.calls.append((name,) + args)
        if name in self.raise_on:
            raise RuntimeError(f"{name} exploded")

    def arm(self, force):
        self._record("arm", force)
        if self.armed:
            return CommandResult.accepted()
        if self.prearm_reasons and not force:
            return CommandResult.denied(f"Arm: {self.prearm_reasons[0]}")
        self.armed, self.mode = True, FlightMode.IDLE
        return CommandResult.accepted()

    def disarm(self, force):
        self._record("disarm", force)
        if self.mode not in (FlightMode.DISARMED, FlightMode.IDLE) and not force:
            return CommandResult.denied("Disarm: in flight (use force)")
        self.armed, self.mode = False, FlightMode.DISARMED
        return CommandResult.accepted()

    def takeoff(self, altitude_m):
        self._record("takeoff", altitude_m)
        if self.mode != FlightMode.IDLE:
            return CommandResult.denied("Takeoff: not armed")
        self.mode = FlightMode.TAKEOFF
        return CommandResult.accepted()

    def land(self):
        self._record("land")
        if self.mode in (FlightMode.DISARMED, FlightMode.IDLE):
            return CommandResult.denied("Land: not flying")
        self.mode = FlightMode.LAND
        return CommandResult.accepted()

    def set_mode(self, base_mode, custom_mode):
        self._record("set_mode", base_mode, custom_mode)
        if not self.armed:
            return CommandResult.rejected("Mode: arm first")
        self.mode = FlightMode(custom_mode)
        return CommandResult.accepted()

    def transform(self, pose, duration_s):
        self._record("transform", pose, duration_s)
        return CommandResult.accepted()

    def hold(self, x, y, z, yaw):
        self._record("hold", x, y, z, yaw)
        return CommandResult.accepted()

    def grasp(self, contact_force):
        self._record("grasp", contact_force)
        return CommandResult.accepted()

    def release(self):
        self._record("release")
        return CommandResult.accepted()

    def servo_torque(self, enable, joints, gimbals):
        self._record("servo_torque", enable, joints, gimbals)
        return CommandResult.accepted()

    def manipulate(self, start, goal_xy=None, goal_yaw=None, contact=0):
        if start:
            self._record("manipulate", start, goal_xy, goal_yaw, contact)
        else:
            self._record("manipulate", start)
        return CommandResult.accepted()

    def pose_names(self):
        return list(self.poses)


class Vehicle:
    """GcsLink + ParameterRegistry + SimpleCommander, stepped on a vehicle clock of its own."""

    def __init__(self, urls=("udpin:127.0.0.1:0",), registry=None, handler=None, **link_kw) -> None:
        self.registry = registry or ParameterRegistry()
        self.handler = handler or SimpleCommander()
        self.link = GcsLink(list(urls), self.registry, self.handler, **link_kw)
        self.now = 0.0
        self.extra: dict = {}

    @property
    def port(self) -> int:
        return self.link.local_addresses()[0][1]

    def telemetry(self) -> VehicleTelemetry:
        h = self.handler
        return VehicleTelemetry(time_boot_s=self.now, armed=h.armed, custom_mode=int(h.mode), mode_name=h.mode.name,
                                prearm_ok=not h.prearm_reasons, prearm_reasons=list(h.prearm_reasons), **self.extra)

    def step(self, dt: float = 0.01) -> None:
        self.now += dt
        self.link.service(self.now, self.telemetry())

    def close(self) -> None:
        self.link.close()


class Gcs:
    """A ground station on pymavlink's mavutil (udpout to the vehicle's udpin port)."""

    def __init__(self, port: int, sysid: int = 255, compid: int = 190) -> None:
        with dragon_dialect():
            self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid,
                                                   source_component=compid)
        self.mav = self.conn.mav
        self.received: list = []
        self.command_mark = 0  # mark() just before the last command() was sent

    def hello(self, vehicle: Vehicle) -> None:
        """Send a GCS heartbeat and wait for the vehicle's, so the vehicle knows where to send."""
        self.mav.heartbeat_send(dialect.MAV_TYPE_GCS, dialect.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        self.wait(vehicle, "HEARTBEAT")

    def drain(self) -> list:
        out = []
        while True:
            msg = self.conn.recv_match(blocking=False)
            if msg is None:
                break
            if msg.get_type() != "BAD_DATA":
                out.append(msg)
        self.received.extend(out)
        return out

    def pump(self, vehicle: Vehicle, until=None, dt: float = 0.01, timeout: float = WAIT_S,
             vehicle_time: float | None = None) -> list:
        """Step the vehicle and collect what arrives until `until(msgs)` holds, `vehicle_time` seconds of vehicle
        time have passed, or (wall clock) `timeout` expires; returns everything collected."""
        msgs: list = []
        start_v = vehicle.now
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            vehicle.step(dt)
            select.select([self.conn.port], [], [], 0.001)
            msgs += self.drain()
            if until is not None and until(msgs):
                return msgs
            if vehicle_time is not None and vehicle.now - start_v >= vehicle_time - 1e-9:
                # let packets already sent arrive
                select.select([self.conn.port], [], [], 0.02)
                return msgs + self.drain()
        if until is not None:
            raise AssertionError(f"condition not met within {timeout} s; got {sorted({m.get_type() for m in msgs})}")
        return msgs

    def mark(self) -> int:
        """Position in `received`, for `wait(..., since=mark)`."""
        return len(self.received)

    def wait(self, vehicle: Vehicle, mtype: str, cond=None, timeout: float = WAIT_S, since: int | None = None):
        """First message of type `mtype` (satisfying `cond`) received after `since` (a `mark()`; default: from
        now on), stepping the vehicle until it arrives."""
        start = self.mark() if since is None else since

        def first():
            return next((m for m in self.received[start:]
                         if m.get_type() == mtype and (cond is None or cond(m))), None)

        if first() is None:
            self.pump(vehicle, lambda _: first() is not None, timeout=timeout)
        return first()

    def command(self, vehicle: Vehicle, command: int, *params: float, target=(1, 1), confirmation: int = 0):
        """COMMAND_LONG; returns (COMMAND_ACK, all messages collected until it)."""
        p = list(params) + [0.0] * (7 - len(params))
        self.command_mark = self.mark()
        self.mav.command_long_send(target[0], target[1], command, confirmation, *p)
        msgs = self.pump(vehicle, lambda ms: any(m.get_type() == "COMMAND_ACK" and m.command == command
                                                 for m in ms))
        ack = next(m for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == command)
        return ack, msgs

    def close(self) -> None:
        self.conn.close()


class RawPeer:
    """A bare UDP socket talking to the vehicle: for garbage and for checking what (if anything) comes back."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.dest = ("127.0.0.1", port)
        self.encoder = dialect.MAVLink(None, srcSystem=255, srcComponent=190)

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.dest)

    def pack(self, msg) -> bytes:
        return msg.pack(self.encoder)

    def received(self, wait_s: float = 0.05) -> list[bytes]:
        out = []
        while select.select([self.sock], [], [], wait_s)[0]:
            out.append(self.sock.recv(65535))
            wait_s = 0.0
        return out

    def close(self) -> None:
        self.sock.close()


class ServicedVehicle(Vehicle):
    """The vehicle serviced from a thread at `rate_hz` on the wall clock (for driving external ground stations)."""

    def __init__(self, rate_hz: float = 100.0, **kw) -> None:
        super().__init__(**kw)
        self.period = 1.0 / rate_hz
        self._stop = threading.Event()
        self._t0 = time.monotonic()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="vehicle", daemon=True)

    def start(self) -> "ServicedVehicle":
        self._thread.start()
        return self

    def _run(self) -> None:
        next_t = time.monotonic()
        try:
            while not self._stop.is_set():
                self.now = time.monotonic() - self._t0
                self.link.service(self.now, self.telemetry())
                next_t += self.period
                self._stop.wait(max(0.0, next_t - time.monotonic()))
        except BaseException as e:  # noqa: BLE001 - surfaced by the test
            self.error = e

    def close(self) -> None:
        self._stop.set()
        self._thread.join(WAIT_S)
        super().close()


class MemoryTransport(Transport):
    """An in-process transport for feeding the link exact bytes, without sockets."""

    def __init__(self) -> None:
        super().__init__(Endpoint("udpin", "memory", 0))
        self.inbox: list[tuple[object, bytes]] = []
        self.sent: list[tuple[object, bytes]] = []
        self.noted: set = set()

    def feed(self, data: bytes, peer=("gcs", 1)) -> None:
        self.inbox.append((peer, data))

    def receive(self):
        out = []
        for peer, data in self.inbox:
            msgs = parse_datagram(data)
            self.rx_dropped += not msgs
            out += [(peer, m) for m in msgs]
        self.inbox.clear()
        return out

    def send(self, data: bytes, peer=None) -> None:
        self.sent.append((peer, data))

    def note_peer(self, peer, trusted: bool = False) -> None:
        self.noted.add(peer)

    def peers(self):
        return sorted(self.noted)

    def local_address(self):
        return ("memory", 0)

    def close(self) -> None:
        pass

    def sent_messages(self, mtype=None) -> list:
        """Decoded messages sent so far, optionally of one type."""
        msgs = [m for _, data in self.sent for m in parse_datagram(data)]
        return [m for m in msgs if mtype is None or m.get_type() == mtype]


@pytest.fixture
def vg():
    """A serviced-by-the-test vehicle and a ground station that has said hello to it."""
    vehicle = Vehicle()
    gcs = Gcs(vehicle.port)
    gcs.hello(vehicle)
    yield vehicle, gcs
    gcs.close()
    vehicle.close()
