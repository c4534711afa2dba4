"""`dragon gcs` commands against the in-test vehicle harness (the real GcsLink + registry + a simple commander):
each reaches the commander with the right arguments (ENU in, ENU out through the NED wire), refusals exit 1 with
the vehicle's reason, bad input exits 2 and sends nothing, silence is retried then reported, a lost ACK is re-sent
without running the command twice."""
import json
import math
import time

import pytest

from flightstack.link import FlightMode
from flightstack.link.dialect import mavlink as d
from tools.gcs import commands as C
from tools.gcs.client import GcsClient

from .test_gcs_support import HeartbeatOnlyPeer, Relay, free_udp_port, link_of, run_cli, serviced_vehicle


@pytest.fixture
def vehicle():
    with serviced_vehicle() as v:
        yield v


def test_arm_takeoff_hold_transform_land_disarm(vehicle):
    link = link_of(vehicle)
    h = vehicle.handler
    rc, out, _ = run_cli("gcs", "arm", "--link", link)
    assert rc == 0 and out.strip() == "arm: ACCEPTED" and h.armed and h.calls[-1] == ("arm", False)
    rc, out, _ = run_cli("gcs", "takeoff", "1.5", "--link", link)
    assert rc == 0 and h.calls[-1] == ("takeoff", 1.5) and h.mode == FlightMode.TAKEOFF
    rc, out, _ = run_cli("gcs", "hold", "1.25", "-2.5", "3.0", "30", "--link", link)
    assert rc == 0 and h.calls[-1][:4] == ("hold", 1.25, -2.5, 3.0)
    assert h.calls[-1][4] == pytest.approx(math.radians(30), abs=1e-6)
    rc, _, _ = run_cli("gcs", "hold", "0", "0", "2", "--link", link)
    assert rc == 0 and h.calls[-1] == ("hold", 0.0, 0.0, 2.0, None)      # no YAW: keep the yaw target
    rc, _, _ = run_cli("gcs", "hold", "0", "0", "2", "-1.0", "--yaw-rad", "--link", link)
    assert rc == 0 and h.calls[-1][4] == pytest.approx(-1.0, abs=1e-6)
    rc, _, _ = run_cli("gcs", "transform", "straight", "--duration", "4", "--link", link)
    assert rc == 0 and h.calls[-1] == ("transform", "straight", 4.0)
    rc, _, _ = run_cli("gcs", "mode", "hover", "--link", link)
    assert rc == 0 and h.calls[-1] == ("set_mode", 1, int(FlightMode.HOVER))
    rc, _, _ = run_cli("gcs", "land", "--link", link)
    assert rc == 0 and h.calls[-1] == ("land",) and h.mode == FlightMode.LAND
    rc, _, _ = run_cli("gcs", "disarm", "--force", "--link", link)
    assert rc == 0 and h.calls[-1] == ("disarm", True) and not h.armed
    rc, _, _ = run_cli("gcs", "grasp", "3.5", "--link", link)
    assert rc == 0 and h.calls[-1] == ("grasp", 3.5)
    rc, _, _ = run_cli("gcs", "release", "--link", link)
    assert rc == 0 and h.calls[-1] == ("release",)
    rc, _, _ = run_cli("gcs", "servo-torque", "off", "--servos", "joints", "--link", link)
    assert rc == 0 and h.calls[-1] == ("servo_torque", False, True, False)
    rc, _, _ = run_cli("gcs", "servo-torque", "on", "--link", link)
    assert rc == 0 and h.calls[-1] == ("servo_torque", True, True, True)
    assert vehicle.link.handler_errors == 0


def test_refusals_exit_1_with_the_vehicles_reason(vehicle):
    link = link_of(vehicle)
    h = vehicle.handler
    rc, _, err = run_cli("gcs", "takeoff", "1", "--link", link)
    assert rc == 1 and "takeoff: DENIED (Takeoff: not armed)" in err and h.mode == FlightMode.DISARMED
    h.prearm_reasons = ["mocap unhealthy"]
    rc, out, _ = run_cli("gcs", "arm", "--json", "--link", link)
    result = json.loads(out)
    assert rc == 1 and result["result"] == "DENIED" and result["text"] == "Arm: mocap unhealthy" and not h.armed
    rc, out, _ = run_cli("gcs", "arm", "--force", "--json", "--link", link)
    assert rc == 0 and json.loads(out)["ok"] and h.calls[-1] == ("arm", True)
    rc, _, err = run_cli("gcs", "transform", "no_such_pose", "--link", link)
    assert rc == 1 and "DENIED" in err and "unknown pose 'no_such_pose'" in err
    h.armed = False                               # SimpleCommander: mode changes need arming
    rc, _, err = run_cli("gcs", "mode", "HOVER", "--link", link)
    assert rc == 1 and "TEMPORARILY_REJECTED (Mode: arm first)" in err


@pytest.mark.parametrize("argv, message", [
    (["takeoff", "-1"], "must be a positive number"),
    (["takeoff", "nan"], "must be a positive number"),
    (["hold", "1", "inf", "2"], "not a finite number"),
    (["transform", "a_pose_name_far_too_long"], "1..16 ASCII characters"),
    (["mode", "CRUISE"], "unknown flight mode"),
    (["grasp", "-2"], "must be >= 0"),
])
def test_bad_input_exits_2_and_sends_nothing(vehicle, argv, message):
    before = list(vehicle.handler.calls)
    rx = vehicle.link.rx_messages
    rc, _, err = run_cli("gcs", *argv, "--link", link_of(vehicle))
    assert rc == 2 and message in err
    assert vehicle.handler.calls == before and vehicle.link.rx_messages == rx   # not even a heartbeat went out


def test_bad_link_and_no_vehicle_are_reported_within_the_timeout():
    rc, _, err = run_cli("gcs", "arm", "--link", "udp-out:127.0.0.1:5")
    assert rc == 2 and "expected udpin:HOST:PORT" in err
    port = free_udp_port()                        # nothing listens there
    t0 = time.monotonic()
    rc, _, err = run_cli("gcs", "arm", "--link", f"udpout:127.0.0.1:{port}", "--connect-timeout", "0.5")
    assert rc == 2 and "no vehicle HEARTBEAT" in err and time.monotonic() - t0 < 3.0


def test_silence_is_retried_then_reported_as_no_answer():
    peer = HeartbeatOnlyPeer()
    try:
        t0 = time.monotonic()
        rc, out, _ = run_cli("gcs", "arm", "--json", "--ack-timeout", "0.2", "--attempts", "3",
                             "--link", f"udpout:127.0.0.1:{peer.port}")
        elapsed = time.monotonic() - t0
        result = json.loads(out)
        assert rc == 3 and result["result"] == "NO_ANSWER" and result["attempts"] == 3
        arms = [m for m in peer.commands if m.get_type() == "COMMAND_LONG"
                and m.command == d.MAV_CMD_COMPONENT_ARM_DISARM]
        assert [m.confirmation for m in arms] == [0, 1, 2]          # re-sent as the protocol expects
        assert 0.6 <= elapsed < 3.0
    finally:
        peer.close()


def test_a_lost_ack_is_recovered_without_arming_twice(vehicle):
    lost = []

    def drop(direction, msg):
        if direction == "down" and msg.get_type() == "COMMAND_ACK" and msg.command == 400 and not lost:
            lost.append(msg)
            return True
        return False

    relay = Relay(vehicle.port, drop)
    try:
        with GcsClient(f"udpout:127.0.0.1:{relay.port}") as client:
            client.connect(3.0)
            out = C.arm(client, timeout=0.3)
        assert out.ok and out.attempts == 2 and len(lost) == 1
        # the vehicle saw the command twice but ran it once (the re-send carried confirmation=1)
        assert [c for c in vehicle.handler.calls if c[0] == "arm"] == [("arm", False)]
    finally:
        relay.close()


def test_transform_whose_ack_was_lost_reports_the_first_acceptance():
    class Transforming:
        """Accepts the first transform and then (like the commander) refuses while transforming."""
        def __init__(self, inner):
            self.inner = inner

        def __getattr__(self, name):
            return getattr(self.inner, name)

        def transform(self, pose, duration_s):
            self.inner.calls.append(("transform", pose, duration_s))
            if self.inner.mode == FlightMode.TRANSFORM:
                from flightstack.link import CommandResult
                return CommandResult.rejected("Transform: already transforming")
            self.inner.mode = FlightMode.TRANSFORM
            from flightstack.link import CommandResult
            return CommandResult.accepted()

    from .test_link_support import SimpleCommander
    inner = SimpleCommander()
    inner.armed, inner.mode = True, FlightMode.HOVER
    with serviced_vehicle(handler=Transforming(inner)) as vehicle:
        lost = []
        relay = Relay(vehicle.port, lambda dirn, m: dirn == "down" and m.get_type() == "COMMAND_ACK"
                      and m.command == d.MAV_CMD_DRAGON_TRANSFORM and not lost and not lost.append(m))
        try:
            with GcsClient(f"udpout:127.0.0.1:{relay.port}") as client:
                client.connect(3.0)
                out = C.transform(client, "straight", timeout=1.2)
            assert out.ok and out.attempts == 2 and "first request" in out.text
            assert [c[0] for c in inner.calls].count("transform") == 2
        finally:
            relay.close()


def test_wait_until_the_effect_shows_or_time_out(vehicle):
    link = link_of(vehicle)
    rc, out, _ = run_cli("gcs", "arm", "--wait", "--json", "--link", link)
    res = json.loads(out)
    assert rc == 0 and res["waited_s"] is not None and res["wait_error"] is None
    # the harness commander never leaves TAKEOFF by itself: --wait must give up in time and say where it stands
    t0 = time.monotonic()
    rc, _, err = run_cli("gcs", "takeoff", "1", "--wait", "--wait-timeout", "1.5", "--link", link)
    assert rc == 3 and "timed out after 1.5 s waiting for HOVER (vehicle: TAKEOFF, armed)" in err
    assert time.monotonic() - t0 < 4.0


@pytest.mark.parametrize("vehicle_side, ground_side", [
    ("udpout:127.0.0.1:{port}", "udpin:127.0.0.1:{port}"),      # `dragon fly`'s default: the vehicle sends to us
    ("tcpin:127.0.0.1:{port}", "tcp:127.0.0.1:{port}"),
])
def test_commands_and_snapshots_over_other_link_kinds(vehicle_side, ground_side):
    port = free_tcp_port() if vehicle_side.startswith("tcp") else free_udp_port()
    with serviced_vehicle(urls=(vehicle_side.format(port=port),)) as vehicle:
        link = ground_side.format(port=port)
        rc, out, err = run_cli("gcs", "arm", "--link", link)
        assert rc == 0 and vehicle.handler.armed, err
        rc, out, err = run_cli("gcs", "monitor", "--once", "--json", "--link", link)
        snap = json.loads(out)
        assert rc == 0 and snap["mode"] == "IDLE" and snap["armed"] is True
        rc, out, _ = run_cli("param", "get", "POS_KP_X", "--link", link)
        assert rc == 0 and out.strip() == "POS_KP_X 3.6"


def free_tcp_port() -> int:
    import socket
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port
