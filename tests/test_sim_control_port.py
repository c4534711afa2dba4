"""The UDP control port of the bridges without a MAVLink link of their own (the HIL bridge): scene events queued
and acknowledged as the TCP bridge does (sim_bridge/control_port.py), bad ones DENIED with the reason and nothing
queued; and the scenario driver's client (tools/sitl/bridge_events.py) against it."""
import math
import select
import socket
import threading
import time

import pytest

from params.mavlink import dragon as mavlink
from params.mavlink.statustext import TextAssembler
from sim_bridge.control_port import UdpControlPort
from sim_bridge.hil.server import HilServer
from sim_bridge.simulator import SimConfig, Simulator
from tools.sitl.bridge_events import BridgeEventError, BridgeEvents
from tools.sitl.hil import free_udp_port


@pytest.fixture(scope="module")
def sim():
    return Simulator(config=SimConfig(thrust_noise=0.0, noise_scale=0.0))


def _exchange(port: UdpControlPort, command: int, *params, target_component: int = 220) -> list:
    """One COMMAND_LONG from a ground station's address; the replies after one poll."""
    gcs = mavlink.MAVLink(None, 255, 190)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as udp:
        udp.bind(("127.0.0.1", 0))
        p = list(params) + [0.0] * (7 - len(params))
        udp.sendto(gcs.command_long_encode(1, target_component, command, 0, *p).pack(gcs), ("127.0.0.1", port.port))
        assert select.select([port.sock], [], [], 2.0)[0]
        port.poll()
        replies = []
        parser = mavlink.MAVLink(None)
        while select.select([udp], [], [], 0.2)[0]:
            replies += parser.parse_buffer(udp.recvfrom(2048)[0]) or []
    return replies


def test_an_event_is_queued_and_acked_to_its_sender(sim):
    port = UdpControlPort(sim, 0, log=lambda t: None)
    try:
        before = len(sim._live)
        replies = _exchange(port, mavlink.MAV_CMD_DRAGON_SIM_EVENT, mavlink.DRAGON_SIM_EVENT_BATTERY_SOC, 0.25)
        assert [(m.get_type(), m.result, m.target_system, m.target_component) for m in replies] == [
            ("COMMAND_ACK", mavlink.MAV_RESULT_ACCEPTED, 255, 190)]
        assert [(e.name, e.args) for e in sim._live[before:]] == [("battery_soc", (0.25,))]
    finally:
        sim._live.clear()
        port.close()


def test_bad_commands_are_refused_and_change_nothing(sim):
    port = UdpControlPort(sim, 0, log=lambda t: None)
    try:
        replies = _exchange(port, mavlink.MAV_CMD_DRAGON_SIM_EVENT, mavlink.DRAGON_SIM_EVENT_BATTERY_SOC, 1.5)
        asm = TextAssembler()
        joined = [asm.join(m) for m in replies if m.get_type() == "STATUSTEXT"]
        assert joined[-1] == "sim event: event 'battery_soc': soc must be in [0, 1], got 1.5"
        assert replies[-1].result == mavlink.MAV_RESULT_DENIED
        assert replies[0].id != 0 and (replies[0].chunk_seq, replies[1].chunk_seq) == (0, 1)   # one message, chunked
        assert [m.get_type() for m in replies] == ["STATUSTEXT", "STATUSTEXT", "COMMAND_ACK"]
        replies = _exchange(port, mavlink.MAV_CMD_DRAGON_SIM_EVENT, mavlink.DRAGON_SIM_EVENT_NOISE_SCALE, 2.0, 0.0,
                            sim.time - 1.0 if sim.time > 1.0 else -1.0)
        assert replies[-1].result == mavlink.MAV_RESULT_DENIED
        replies = _exchange(port, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        assert [(m.get_type(), m.result) for m in replies] == [("COMMAND_ACK", mavlink.MAV_RESULT_UNSUPPORTED)]
        assert _exchange(port, mavlink.MAV_CMD_DRAGON_SIM_EVENT, mavlink.DRAGON_SIM_EVENT_BATTERY_SOC, 0.5,
                         target_component=1) == []              # another component's: not ours to answer
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as udp:   # garbage: skipped, the port goes on
            udp.sendto(b"\xfd\x09garbage" * 20, ("127.0.0.1", port.port))
            select.select([port.sock], [], [], 2.0)
            port.poll()
        assert sim._live == [] and sim._due == [] and sim.noise_scale == 0.0
        assert _exchange(port, mavlink.MAV_CMD_DRAGON_SIM_EVENT, mavlink.DRAGON_SIM_EVENT_BATTERY_SOC,
                         0.5)[-1].result == mavlink.MAV_RESULT_ACCEPTED
    finally:
        sim._live.clear()
        port.close()


def test_a_taken_port_is_an_oserror_and_binds_nothing(sim):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        with pytest.raises(OSError):
            UdpControlPort(sim, taken.getsockname()[1], log=lambda t: None)


def test_the_hil_bridge_applies_live_events_from_the_scenario_driver():
    """`dragon sitl --hal hardware`'s fault scenarios: the driver sends the fault when it is due on the vehicle's
    clock (the HIL bridge's clock started earlier) and the free-running HIL bridge applies it at its next step."""
    sim = Simulator(config=SimConfig(thrust_noise=0.0, noise_scale=0.0))
    texts = []
    server = HilServer(sim, f"udpout:127.0.0.1:{free_udp_port()}", duration=3.0, control_port=free_udp_port(),
                       log=texts.append)
    assert server.control is not None and f"control port {server.control.port}" in server.device_text()
    result = {}
    thread = threading.Thread(target=lambda: result.update(server.serve()), daemon=True)
    thread.start()
    events = BridgeEvents(server.control.port, exact=False)
    try:
        time.sleep(0.5)                 # the bridge's clock runs on: the event comes when the driver says so
        events.schedule(None, "battery_soc", [0.25])
        with pytest.raises(BridgeEventError, match=r"soc must be in \[0, 1\], got 2.0$"):   # the whole reason
            events.schedule(None, "battery_soc", [2.0])
    finally:
        events.close()
        thread.join(10)
    assert not thread.is_alive() and result["reason"] == "duration"
    queued = [t for t in texts if t.startswith("event battery_soc [0.25] queued at t=")]
    assert len(queued) == 1
    t_queued = float(queued[0].rsplit("t=", 1)[1])
    assert math.isclose(sim.battery.soc, 0.25, abs_tol=0.01) and 0.4 < t_queued < 3.0
