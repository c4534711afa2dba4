"""Mission files (QGroundControl .plan and QGC WPL 110, tools/gcs/mission_files.py) both ways, the committed
square mission in both formats, malformed files refused with one message naming file and line, and
`dragon gcs mission upload|download|clear|start` against the in-test vehicle (the real GcsLink)."""
import json
import math

import pytest

from flightstack.link import geo
from flightstack.link.dialect import mavlink as d
from flightstack.link.mission_items import MissionItem
from tools.gcs.mission_files import MissionFileError, read_mission, write_plan, write_wpl

from .test_gcs_support import REPO, link_of, run_cli, serviced_vehicle
from .test_link_mission import MissionCommander

PLAN = REPO / "tools" / "sitl" / "missions" / "square.plan"
WPL = REPO / "tools" / "sitl" / "missions" / "square.waypoints"


def test_the_committed_plan_and_waypoint_files_are_the_same_square():
    plan, wpl = read_mission(PLAN), read_mission(WPL)
    assert plan == wpl and len(plan) == 9
    cmds = [it.command for it in plan]
    assert cmds == [d.MAV_CMD_NAV_TAKEOFF, d.MAV_CMD_DO_CHANGE_SPEED] + [d.MAV_CMD_NAV_WAYPOINT] * 2 + \
        [d.MAV_CMD_DRAGON_TRANSFORM] + [d.MAV_CMD_NAV_WAYPOINT] * 2 + [d.MAV_CMD_DRAGON_TRANSFORM, d.MAV_CMD_NAV_LAND]
    # a 1 m square at 1.5 m above home, corners within the degE7 resolution (~1 cm)
    corners = [geo.project(it.x * 1e-7, it.y * 1e-7) for it in plan if it.command == d.MAV_CMD_NAV_WAYPOINT]
    for (n, e), (n0, e0) in zip(corners, [(0, 1), (1, 1), (1, 0), (0, 0)]):
        assert n == pytest.approx(n0, abs=0.012) and e == pytest.approx(e0, abs=0.012)
    assert all(it.z == 1.5 for it in plan if it.command == d.MAV_CMD_NAV_WAYPOINT)


@pytest.mark.parametrize("writer,suffix", [(write_plan, ".plan"), (write_wpl, ".waypoints")])
def test_files_round_trip_every_kind_of_item(tmp_path, writer, suffix):
    items = [MissionItem(0, d.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, d.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan,
                         473977420, 85455940, 1.25),
             MissionItem(1, d.MAV_FRAME_LOCAL_NED, d.MAV_CMD_NAV_WAYPOINT, 0.5, 0.2, 0, 45.0, 12345, -6789, -1.5),
             MissionItem(2, d.MAV_FRAME_MISSION, d.MAV_CMD_DO_CHANGE_SPEED, 1, 0.45, -1, 0),
             MissionItem(3, d.MAV_FRAME_MISSION, d.MAV_CMD_DRAGON_TRANSFORM, 4, 2.5, 0, 0),
             MissionItem(4, d.MAV_FRAME_GLOBAL_INT, d.MAV_CMD_NAV_LOITER_TIME, 3, 0, 0, 0, 473977511, 85455999, 489.5),
             MissionItem(5, d.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, d.MAV_CMD_NAV_LAND, 0, 0, 0, math.nan)]
    path = tmp_path / f"m{suffix}"
    writer(path, items)
    assert read_mission(path) == items


@pytest.mark.parametrize("content,words", [
    ("QGC WPL 120\n", "line 1: expected 'QGC WPL 110'"),
    ("QGC WPL 110\n0 1 3 16 0 0 0 0 47.3 8.5 1.5\n", "line 2: 11 fields"),
    ("QGC WPL 110\n1 1 3 16 0 0 0 0 47.3 8.5 1.5 1\n", "line 2: seq 1, expected 0"),
    ("QGC WPL 110\n0 1 3 16 0 x 0 0 47.3 8.5 1.5 1\n", "line 2: seq, frame, command must be integers"),
    ("{\"fileType\": \"Plan\"}", "not a QGroundControl plan"),
    ("{\"fileType\": \"Plan\", \"mission\": {\"items\": [{\"type\": \"ComplexItem\"}]}}", "ComplexItem"),
    ("{\"fileType\": \"Plan\", \"mission\": {\"items\": [{\"type\": \"SimpleItem\", \"command\": 16, "
     "\"frame\": 3, \"params\": [0, 0, 0]}]}}", "3 params, expected 7"),
    ("{not json", "not a JSON .plan file"),
])
def test_malformed_files_are_refused_with_file_and_line(tmp_path, content, words):
    path = tmp_path / "bad.mission"
    path.write_text(content)
    with pytest.raises(MissionFileError, match="bad.mission") as e:
        read_mission(path)
    assert words in str(e.value)


def test_cli_upload_download_clear_start_and_refusals(tmp_path):
    handler = MissionCommander()
    with serviced_vehicle(handler=handler) as vehicle:
        link = link_of(vehicle)
        rc, out, err = run_cli("gcs", "mission", "upload", PLAN, "--link", link, "--json")
        assert rc == 0 and json.loads(out)["result"] == "ACCEPTED", err
        assert list(vehicle.link.missions.items) == read_mission(PLAN)
        for name in ("back.plan", "back.waypoints"):
            rc, out, err = run_cli("gcs", "mission", "download", tmp_path / name, "--link", link)
            assert rc == 0 and "9 items" in out, err
            assert read_mission(tmp_path / name) == read_mission(PLAN)
        plan = json.loads((tmp_path / "back.plan").read_text())
        assert plan["mission"]["plannedHomePosition"][:2] == pytest.approx([geo.ORIGIN_LAT_DEG, geo.ORIGIN_LON_DEG])
        # a bad file: refused before the link is touched, one message, exit 2
        bad = tmp_path / "bad.waypoints"
        bad.write_text("QGC WPL 110\n0 1 3 16 0 0 0\n")
        rc, out, err = run_cli("gcs", "mission", "upload", bad, "--link", link)
        assert rc == 2 and "bad.waypoints: line 2" in err and "Traceback" not in err
        # a bad item: the vehicle refuses (exit 1) and keeps its mission
        items = read_mission(PLAN)
        items[2] = MissionItem(2, items[2].frame, d.MAV_CMD_NAV_WAYPOINT, 1.0, -2.0, 0, math.nan, items[2].x,
                               items[2].y, 1.5)
        write_wpl(bad, items)
        rc, out, err = run_cli("gcs", "mission", "upload", bad, "--link", link)
        assert rc == 1 and "INVALID_PARAM2" in err and "acceptance radius" in err
        assert list(vehicle.link.missions.items) == read_mission(PLAN)
        # the harness commander has no mission_start: the vehicle answers UNSUPPORTED, reported as a refusal
        rc, out, err = run_cli("gcs", "mission", "start", "--link", link, "--json")
        assert rc == 1 and json.loads(out)["command_result"] == "UNSUPPORTED"
        rc, out, err = run_cli("gcs", "mission", "clear", "--link", link)
        assert rc == 0 and vehicle.link.missions.items == () and handler.mission == ()
