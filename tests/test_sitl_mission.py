"""End-to-end lockstep SITL of a mission: `dragon gcs mission upload` sends the committed plan
(tools/sitl/missions/square.plan) to the flight stack of `dragon sitl --scenario mission_gcs` over its --gcs link;
the scenario checks that the vehicle holds exactly the plan, that a mission with a bad item is refused whole and
changes nothing, then flies it in AUTO: takeoff, a square at 1.5 m with a transformation between two legs, landing.
Every waypoint must be reported reached (MISSION_ITEM_REACHED) with the true CoG within its acceptance radius."""
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from flightstack.link.dialect import mavlink as d
from tools.gcs.mission_files import read_mission

pytestmark = pytest.mark.sitl

PLAN = Path(__file__).resolve().parents[1] / "tools" / "sitl" / "missions" / "square.plan"


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_mission_uploaded_by_dragon_gcs_is_flown_in_auto(tmp_path):
    port = free_udp_port()
    report_path = tmp_path / "report.json"
    env = dict(os.environ, MAVLINK20="1")
    sitl = subprocess.Popen([sys.executable, "-m", "tools.cli", "sitl", "--scenario", "mission_gcs", "--seed", "1",
                             "--gcs", f"udpin:127.0.0.1:{port}", "--report", str(report_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        up = subprocess.run([sys.executable, "-m", "tools.cli", "gcs", "mission", "upload", str(PLAN), "--json",
                             "--link", f"udpout:127.0.0.1:{port}", "--connect-timeout", "300"],
                            capture_output=True, text=True, timeout=400, env=env)
        out, err = sitl.communicate(timeout=900)
    finally:
        if sitl.poll() is None:
            sitl.kill()
            sitl.wait(10)
    assert up.returncode == 0, up.stdout + up.stderr
    assert json.loads(up.stdout)["result"] == "ACCEPTED"
    assert sitl.returncode == 0, out[-3000:] + err[-3000:]
    report = json.loads(report_path.read_text())
    assert report["completed"] and report["passed"] and not report["crashed"], report.get("error")
    assert report["uploaded_by_gcs_matches_plan"] and report["bad_mission_refused"]
    items = read_mission(PLAN)
    waypoints = [str(s) for s, it in enumerate(items) if it.command == d.MAV_CMD_NAV_WAYPOINT]
    assert sorted(report["waypoint_reach_s"]) == waypoints
    times = [report["waypoint_reach_s"][s] for s in waypoints]
    assert times == sorted(times)
    for s in waypoints:
        assert report["waypoint_reach_dist_m"][s] <= items[int(s)].param2
    assert report["items_reached"] == list(range(len(items)))
    assert report["cross_track_rms_m"]["all"] is not None
    texts = [e["text"] for e in report["events"] if e["event"] == "text"]
    assert "Transform to 'transformed' complete" in texts and texts[-1] == "Landed, disarmed"
