"""The scenario driver's link to the bridge's UDP control port: scene events and faults placed at an exact
simulation time (COMMAND_LONG MAV_CMD_DRAGON_SIM_EVENT with param4 = the time; docs/sitl_protocol.md).

Deterministic in lockstep: the driver sends the event while it handles a sync marker, before it acks it, and
waits for the bridge's COMMAND_ACK. The vehicle cannot pass its next marker (0.1 s of simulation) before that
ack, so the bridge holds the event long before it is due whenever its time is more than a marker ahead; the
bridge answers while it waits for the vehicle's actuator command (it polls its control port there too)."""
from __future__ import annotations

import math
import select
import socket
import time

from params.mavlink import dragon as mavlink
from params.mavlink.statustext import TextAssembler
from params.mavlink.wire import FramingStats, split_packets
from sim_bridge.codec import BRIDGE_COMPID, BRIDGE_SYSID
from sim_bridge.events import EVENT_SPECS

DRIVER_SYSID, DRIVER_COMPID = 255, 191
ACK_TIMEOUT_S = 10.0


class BridgeEventError(RuntimeError):
    """The bridge refused an event (its reason) or did not answer (BridgeNoAnswer)."""


class BridgeNoAnswer(BridgeEventError):
    """No COMMAND_ACK from the bridge within the timeout (no bridge there, or not its control port)."""


class BridgeEvents:
    """`schedule(t, name, args)`: the event at simulation time t (None: at the bridge's next step), ACKed by the
    bridge (BridgeEventError else). `exact`: the bridge runs in lockstep with the vehicle, so the vehicle's
    time is the bridge's; in real time the bridge's clock started before the vehicle's, and an event is sent
    when it is due (t None)."""

    def __init__(self, port: int, exact: bool = True, timeout_s: float = ACK_TIMEOUT_S):
        self.exact = bool(exact)
        self.address = ("127.0.0.1", int(port))
        self.timeout_s = float(timeout_s)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.mav = mavlink.MAVLink(None, DRIVER_SYSID, DRIVER_COMPID)
        self.framing = FramingStats()
        self.texts = TextAssembler()

    def close(self) -> None:
        self.sock.close()

    def schedule(self, t: float | None, name: str, args=()) -> None:
        spec = EVENT_SPECS.get(name)
        if spec is None or spec.mav_id is None:
            raise BridgeEventError(f"event '{name}' cannot be sent to the bridge over MAVLink")
        args = [float(a) for a in args]
        if len(args) > 2 or not (t is None or (math.isfinite(t) and t > 0.0)):
            raise BridgeEventError(f"event '{name}' {args} at t={t!r}: at most two arguments, at a time > 0")
        at = 0.0 if t is None else float(t)      # param4 0: at the next step
        when = "now" if t is None else f"at t={at:g} s"
        p2, p3 = (args + [0.0, 0.0])[:2]
        msg = self.mav.command_long_encode(BRIDGE_SYSID, BRIDGE_COMPID, mavlink.MAV_CMD_DRAGON_SIM_EVENT, 0,
                                           float(spec.mav_id), p2, p3, at, 0.0, 0.0, 0.0)
        self.sock.sendto(msg.pack(self.mav), self.address)
        reason = None
        deadline = time.monotonic() + self.timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self.sock], [], [], left)[0]:
                raise BridgeNoAnswer(f"the bridge did not answer the event {name} {when} within "
                                     f"{self.timeout_s:g} s")
            data, _ = self.sock.recvfrom(65535)
            for m in split_packets(bytearray(data), self.framing):
                kind = m.get_type()
                if kind == "STATUSTEXT":
                    reason = self.texts.join(m) or reason       # chunked past 50 characters
                elif kind == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_DRAGON_SIM_EVENT:
                    if m.result != mavlink.MAV_RESULT_ACCEPTED:
                        raise BridgeEventError(f"the bridge refused the event {name} {args} {when}"
                                               + (f": {reason}" if reason else f" (result {m.result})"))
                    return
