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


def test_the_plans_pose_items_name_the_same_poses_on_another_robot():
    """The plan's DRAGON transform items carry pose indices of the quad's sorted pose names (4 'transformed',
    1 'normal'); flown on another robot they are given that robot's indices of the same names (the hex and the
    tri sort as normal, straight, transformed), and a robot without one of the poses is refused by name."""
    from params.robot_description import load_description
    from tools.sitl.scenario_core import ScenarioFailed
    from tools.sitl.scenario_mission import PLAN_ROBOT, poses_for_robot
    items = read_mission(PLAN)
    quad = load_description(PLAN_ROBOT).poses
    poses = lambda its: [int(it.param1) for it in its if it.command == d.MAV_CMD_DRAGON_TRANSFORM]
    assert poses(items) == [4, 1] and poses(poses_for_robot(items, quad, quad)) == [4, 1]
    hex_poses = load_description("params/robots/dragon_hex.yaml").poses
    moved = poses_for_robot(items, quad, hex_poses)
    assert poses(moved) == [2, 0]
    assert [it for it in moved if it.command != d.MAV_CMD_DRAGON_TRANSFORM] == \
        [it for it in items if it.command != d.MAV_CMD_DRAGON_TRANSFORM]
    with pytest.raises(ScenarioFailed, match="transforms to 'transformed', which the robot does not define"):
        poses_for_robot(items, quad, ["normal", "straight"])


def test_the_mission_scenario_flies_the_named_poses_on_the_six_link_robot():
    # before, the quad's index 4 was sent to a robot with three poses: the whole mission was refused
    from tools.sitl.runner import SitlOptions, run_scenario
    r = run_scenario(SitlOptions(scenario="mission", seed=7, robot="params/robots/dragon_hex.yaml"))
    assert r["completed"] and r["passed"] and not r["crashed"], r.get("error")
    texts = [e["text"] for e in r["events"] if e["event"] == "text"]
    assert "Transform to 'transformed' complete" in texts and "Transform to 'normal' complete" in texts
