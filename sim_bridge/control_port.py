"""Scene events by MAVLink (COMMAND_LONG MAV_CMD_DRAGON_SIM_EVENT, docs/sitl_protocol.md): the one answer of every
bridge, and the UDP control port of the bridges that have no other way in (the HIL bridge: its flight stack talks to
emulated devices, not to the bridge).

param1 is the DRAGON_SIM_EVENT id, param2/param3 its arguments, param4 the simulation time to apply it at (0 or NaN:
the next step; a past time is refused). A command for another component is ignored; another command is
UNSUPPORTED; an event the simulator cannot apply is DENIED after a STATUSTEXT saying why."""
from __future__ import annotations

import math
import socket

from params.mavlink import dragon as mavlink
from params.mavlink.wire import Packer, StreamDecoder
from sim_bridge.codec import BRIDGE_COMPID, BRIDGE_SYSID, ReplyPacker
from sim_bridge.events import EventError, event_from_command


def answer_command_long(sim, msg, replies: ReplyPacker, log) -> list[bytes]:
    """The replies (packed by `replies`) to one COMMAND_LONG; the event queued on `sim` when it is accepted.
    Nothing (an empty list) for a command addressed to another component."""
    if msg.target_component not in (0, BRIDGE_COMPID):
        return []
    source = (msg.get_srcSystem(), msg.get_srcComponent())
    if msg.command != mavlink.MAV_CMD_DRAGON_SIM_EVENT:
        return [replies.ack(msg.command, mavlink.MAV_RESULT_UNSUPPORTED, *source)]
    at = msg.param4 if msg.param4 != 0.0 and not math.isnan(msg.param4) else None
    try:
        ev = event_from_command(msg.param1, msg.param2, msg.param3, sim.desc.n_rotors, sim.n_servos,
                                sim.scene_name, sim.time if at is None else at)
        sim.queue_event(ev.name, ev.args, at)
    except EventError as e:
        return [replies.statustext(mavlink.MAV_SEVERITY_WARNING, f"sim event: {e}"),
                replies.ack(msg.command, mavlink.MAV_RESULT_DENIED, *source)]
    when = "" if at is None else f" for t={at:.3f}"
    args = ", ".join(f"{a:.7g}" for a in ev.args)      # float32 on the wire: 0.3, not 0.30000001192092896
    log(f"event {ev.name} [{args}] queued at t={sim.time:.3f}{when}")
    return [replies.ack(msg.command, mavlink.MAV_RESULT_ACCEPTED, *source)]


class UdpControlPort:
    """A UDP socket on loopback answering scene events for `sim`; `poll()` handles every datagram waiting, without
    blocking, and replies to its sender. Port 0 binds a free one (`port` says which); OSError if it is taken."""

    def __init__(self, sim, port: int, log):
        self.sim, self.log = sim, log
        self.replies = ReplyPacker(Packer(BRIDGE_SYSID, BRIDGE_COMPID))
        self.decoder = StreamDecoder()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(("127.0.0.1", int(port)))
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]

    def poll(self) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(65536)
            except OSError:        # nothing waiting (or an earlier reply's ICMP error): the next poll reads on
                return
            for msg in self.decoder.feed(data):
                if msg.get_type() != "COMMAND_LONG":
                    continue
                for reply in answer_command_long(self.sim, msg, self.replies, self.log):
                    try:
                        self.sock.sendto(reply, addr)
                    except OSError:
                        pass

    def close(self) -> None:
        self.sock.close()
