"""`dragon gcs monitor` against the in-test vehicle harness: the --once --json snapshot reflects the vehicle's mode,
arming, pre-arm problems, status texts and a parameter change; the live dashboard renders the vehicle's state and
keeps up with full-rate telemetry (no sequence gaps, no backlog) while redrawing."""
import io
import time

import pytest
from rich.console import Console

from flightstack.link import FlightMode
from tools.gcs.client import GcsClient
from tools.gcs.monitor import Monitor, render, run_live

from .test_gcs_support import link_of, run_cli, run_json, serviced_vehicle


def test_once_json_reflects_mode_prearm_texts_and_a_parameter_change():
    with serviced_vehicle() as vehicle:
        link = link_of(vehicle)
        h = vehicle.handler
        h.prearm_reasons = ["mocap unhealthy", "servo states stale"]
        rc, snap, _ = run_json("gcs", "monitor", "--once", "--json", "--param", "POS_KP_X", "--link", link)
        assert rc == 0 and snap["complete"] and snap["missing"] == []
        assert (snap["mode"], snap["armed"], snap["custom_mode"]) == ("DISARMED", False, 0)
        assert snap["prearm"] == {"ok": False, "problems": ["mocap unhealthy", "servo states stale"]}
        assert snap["params"] == {"POS_KP_X": pytest.approx(3.6)}
        assert snap["link"]["lost"] == 0 and snap["link"]["heartbeat_age_s"] < 2.0
        assert snap["vehicle"] == {"sysid": 1, "compid": 1, "type": 43, "autopilot": 0}
        texts = [(t["severity"], t["text"]) for t in snap["status_texts"]]
        assert ("WARNING", "PreArm: mocap unhealthy") in texts

        h.prearm_reasons = []
        h.armed, h.mode = True, FlightMode.HOVER
        assert run_cli("param", "set", "POS_KP_X", "4.25", "--link", link)[0] == 0
        rc, snap, _ = run_json("gcs", "monitor", "--once", "--json", "--param", "POS_KP_X", "--link", link)
        assert rc == 0 and (snap["mode"], snap["armed"], snap["custom_mode"]) == ("HOVER", True, 3)
        assert snap["params"] == {"POS_KP_X": 4.25}
        assert snap["prearm"] == {"ok": True, "problems": []}


def test_an_unknown_watched_parameter_makes_the_snapshot_incomplete():
    with serviced_vehicle() as vehicle:
        t0 = time.monotonic()
        rc, snap, err = run_json("gcs", "monitor", "--once", "--json", "--timeout", "1.5", "--param", "NO_SUCH",
                                 "--link", link_of(vehicle))
        assert rc == 3 and not snap["complete"] and snap["missing"] == ["param NO_SUCH"]
        assert "incomplete snapshot" in err and time.monotonic() - t0 < 4.0
        assert run_cli("gcs", "monitor", "--once", "--param", "bad name", "--link", link_of(vehicle))[0] == 2


def test_dashboard_shows_the_vehicle_state():
    with serviced_vehicle() as vehicle:
        vehicle.extra = {"rotor_thrust": (18.5, 19.5, 20.5, 21.5), "gimbal_phi": (0.1, 0, 0, 0),
                         "gimbal_theta": (0, 0, 0, 0), "joint_q": (0, 1.5707963, 0, 1.5707963, 0, 1.5707963),
                         "pose_name": "normal", "alloc_branch": 1 | 4, "f_min": 12.25, "s2_withheld": 0.375,
                         "sing_offset": -0.5, "sing_rotor": 1, "servo_torque_off": 1}
        vehicle.handler.armed, vehicle.handler.mode = True, FlightMode.TRANSFORM
        with GcsClient(link_of(vehicle)) as client:
            client.connect(3.0)
            vehicle.link.statustext(4, "Transform to 'straight' (3.0 s)")
            vehicle.link.statustext(2, "a critical test message")
            from tools.gcs.monitor import collect_once
            # the mode was set after the vehicle's first heartbeat: settle past the next one (1 Hz)
            snap = collect_once(Monitor(client), 4.0, settle_s=1.5)
        console = Console(file=io.StringIO(), width=170, force_terminal=False)
        console.print(render(snap))
        text = console.file.getvalue()
        for needle in ("TRANSFORM", "ARMED", "q3_yaw", "+90.0", "21.50", "sr_inverse", "f_min 12.25 N",
                       "Transform to 'straight' (3.0 s)", "CoG pose (ENU)", "pre-arm: ready",
                       "stage 2 withheld 0.375", "offset rotor 2 -28.6 deg", "TORQUE OFF: joints"):
            assert needle in text, f"{needle!r} missing from\n{text}"
        texts = [(t["severity"], t["text"]) for t in snap["status_texts"]]
        assert ("WARNING", "Transform to 'straight' (3.0 s)") in texts and ("CRITICAL", "a critical test message") in texts
        # severity colours: CRITICAL in bold red, WARNING in yellow
        colour = Console(file=io.StringIO(), width=170, force_terminal=True, color_system="standard")
        colour.print(render(snap))
        ansi = colour.file.getvalue()
        assert "\x1b[1;31ma critical test message" in ansi
        assert "\x1b[33mTransform to 'straight' (3.0 s)" in ansi


def test_live_dashboard_keeps_up_with_full_rate_telemetry():
    with serviced_vehicle(rate_hz=100.0) as vehicle:
        with GcsClient(link_of(vehicle)) as client:
            client.connect(3.0)
            from tools.cmd_gcs import request_rates
            request_rates(client, 100.0)           # attitude, position, control and joint status every tick
            monitor = Monitor(client, ["POS_KP_X"])
            console = Console(file=io.StringIO(), width=170, force_terminal=True)
            sent0 = vehicle.link.transports[0].tx_packets
            received0 = client.stats.received
            snap = run_live(monitor, console, duration=2.5, refresh_hz=10.0)
            backlog_t = vehicle.now - (monitor.state.vehicle_time_s or 0.0)
            sent = vehicle.link.transports[0].tx_packets - sent0
            # what was sent by then and is still in the socket (a loaded machine delays the reader by a few ms:
            # 34 packets once) is read before counting; the dashboard's own lag is backlog_t's, measured above
            deadline = time.monotonic() + 1.0
            while client.stats.received - received0 < sent - 30 and time.monotonic() < deadline:
                client.poll(0.01)
            received = client.stats.received - received0
        rates = snap["link"]["rates_hz"]
        assert rates["ATTITUDE"] > 60 and rates["DRAGON_CONTROL_STATUS"] > 60, rates
        assert snap["link"]["lost"] == 0                       # no sequence gap: the socket never overflowed
        assert received >= sent - 30                           # everything sent arrived (a few still in flight)
        assert backlog_t < 0.15                                # and was processed: the newest state is current
        assert monitor.renders >= 15                           # while redrawing at ~10 Hz
        assert "POS_KP_X" in snap["params"]
