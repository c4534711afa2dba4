"""Interop: MAVProxy flies the real onboard program. `dragon sim --scene empty` (free-running, real time) and
`dragon fly --hal sitl --gcs udpout:...` run as the operator would start them; MAVProxy (headless, driven through
stdin after the first heartbeat, reference mavlink.md 5.1) fetches the parameters, arms, takes off, sees HOVER,
switches to LAND and sees the vehicle land and disarm. The two halves find each other with nothing but the ports
(free ports here; the defaults are checked to agree)."""
import json
import socket

import pytest

from flightstack.parameters import ParameterRegistry
from tools.cli import build_parser
from tools.sitl.runner import Children

from .test_link_mavproxy import MavProxy

pytestmark = [pytest.mark.interop, pytest.mark.sitl]


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_default_ports_of_fly_and_sim_agree():
    parser = build_parser()
    fly = parser.parse_args(["fly"])
    sim = parser.parse_args(["sim"])
    assert fly.sim_port == sim.port == 4560 and fly.sim_host == "127.0.0.1"
    assert fly.hal == "sitl" and not sim.lockstep      # `dragon sim` alone runs free in real time


def test_mavproxy_arms_takes_off_and_lands_dragon_fly(tmp_path):
    children = Children(tmp_path)
    gcs_port = free_udp_port()
    mavproxy = None
    try:
        children.start("bridge", ["sim", "--scene", "empty", "--port", "0", "--control-port", "0",
                                  "--duration", "120", "--profile", "ideal"])
        sim_port = children.wait_port("bridge", 60.0)
        children.start("fly", ["fly", "--hal", "sitl", "--sim-port", str(sim_port), "--gcs",
                               f"udpout:127.0.0.1:{gcs_port}", "--duration", "100",
                               "--summary", str(tmp_path / "fly.json")])
        mavproxy = MavProxy(f"udpin:127.0.0.1:{gcs_port}", tmp_path)
        mavproxy.expect("Detected vehicle 1:1", timeout=240)   # a cold numba cache compiles the tick first
        mavproxy.expect(f"Received {len(ParameterRegistry())} parameters")
        mavproxy.send("arm throttle")
        mavproxy.expect("ARMED")
        mavproxy.send("takeoff 1")
        mavproxy.expect("Mode TAKEOFF")
        mavproxy.expect("Takeoff complete, hovering at 1.00 m", timeout=30)
        mavproxy.expect("Mode HOVER")
        mavproxy.send("mode LAND")
        mavproxy.expect("Mode LAND")
        mavproxy.expect("Landed, disarmed", timeout=30)
        mavproxy.expect("DISARMED")
    finally:
        if mavproxy is not None:
            mavproxy.stop()
        children.close()
    summary = json.loads((tmp_path / "fly.json").read_text())
    assert [m for _, m in summary["events"]] == ["IDLE", "TAKEOFF", "HOVER", "LAND", "DISARMED"]
    assert summary["output_errors"] == 0
