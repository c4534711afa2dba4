"""`dragon log summary|export` on a tlog written by the real GcsLink (the in-test harness, stepped on its own clock
so every mode lasts long enough to be seen in the 1 Hz HEARTBEAT), checked against pymavlink's own tlog reader;
corrupt and truncated files are read around, not fatal; files that are no tlog are refused clearly."""
import csv
import os
from collections import Counter

import pytest
from pymavlink import mavutil

from flightstack.link import FlightMode
from flightstack.link.dialect import mavlink as d
from tools.logs import read_tlog

from .test_gcs_support import run_cli, run_json
from .test_link_support import Gcs, Vehicle, dragon_dialect

LONG_TEXT = "Transform: joint 3 pitch is far from its target, check the servo bus and the cabling"


def pymavlink_counts(path) -> Counter:
    """Message counts as pymavlink's mavlogfile reads the tlog (the independent reader)."""
    with dragon_dialect():
        log = mavutil.mavlink_connection(str(path))
    counts = Counter()
    while True:
        m = log.recv_match()
        if m is None:
            break
        if m.get_type() != "BAD_DATA":
            counts[m.get_type()] += 1
    log.close()
    return counts


@pytest.fixture(scope="module")
def flight_tlog(tmp_path_factory):
    path = tmp_path_factory.mktemp("tlog") / "flight.tlog"
    vehicle = Vehicle(tlog_path=path)
    vehicle.extra = {"rotor_thrust": (18.0, 19.0, 20.0, 21.0), "gimbal_phi": (0.1, 0.0, 0.0, -0.1),
                     "gimbal_theta": (0.0, 0.02, 0.0, 0.0), "joint_q": (0, 1.57, 0, 1.57, 0, 1.57),
                     "loop_rate_hz": 100.0, "loop_ticks": 100, "ticks_total": 500, "tick_us_p50": 700.0,
                     "tick_us_p99": 1500.0, "tick_us_max": 2500.0, "loop_overruns": 1, "overruns_total": 3}
    gcs = Gcs(vehicle.port)
    try:
        gcs.hello(vehicle)
        gcs.pump(vehicle, vehicle_time=1.2)
        assert gcs.command(vehicle, d.MAV_CMD_COMPONENT_ARM_DISARM, 1)[0].result == 0
        gcs.pump(vehicle, vehicle_time=1.2)
        assert gcs.command(vehicle, d.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0)[0].result == 0
        vehicle.link.statustext(4, LONG_TEXT)
        vehicle.link.statustext(3, "Servo 5 overload")
        gcs.mav.param_set_send(1, 1, b"POS_KP_X", 4.0, d.MAV_PARAM_TYPE_REAL32)
        gcs.pump(vehicle, vehicle_time=1.2)
        assert gcs.command(vehicle, d.MAV_CMD_COMPONENT_ARM_DISARM, 0)[0].result == d.MAV_RESULT_DENIED
        assert gcs.command(vehicle, d.MAV_CMD_NAV_LAND)[0].result == 0
        gcs.pump(vehicle, vehicle_time=1.2)
        assert gcs.command(vehicle, d.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)[0].result == 0
        gcs.pump(vehicle, vehicle_time=1.2)
    finally:
        gcs.close()
        vehicle.close()
    assert vehicle.handler.mode == FlightMode.DISARMED and vehicle.registry.get("POS_KP_X") == 4.0
    return path


def test_summary_tells_what_happened(flight_tlog):
    rc, s, _ = run_json("log", "summary", flight_tlog, "--json")
    assert rc == 0 and s["vehicle"] == "1:1" and s["boots"] == 1 and s["bad_records"] == 0
    assert [(m["mode"], m["armed"]) for m in s["modes"]] == [
        ("DISARMED", False), ("IDLE", True), ("TAKEOFF", True), ("LAND", True), ("DISARMED", False)]
    assert [(t["from"], t["to"]) for t in s["transitions"]] == [
        ("DISARMED", "IDLE"), ("IDLE", "TAKEOFF"), ("TAKEOFF", "LAND"), ("LAND", "DISARMED")]
    assert [a["event"] for a in s["arming"]] == ["armed", "disarmed"]
    assert s["duration_s"] == pytest.approx(6.0, abs=0.3)                 # the vehicle clock, not the wall clock
    assert sum(s["time_in_mode_s"].values()) == pytest.approx(s["vehicle_time_s"][1] - s["modes"][0]["t"], abs=0.01)
    cmds = [(c["command"], c["result"]) for c in s["commands"]]
    assert cmds == [("MAV_CMD_COMPONENT_ARM_DISARM", "ACCEPTED"), ("MAV_CMD_NAV_TAKEOFF", "ACCEPTED"),
                    ("MAV_CMD_COMPONENT_ARM_DISARM", "DENIED"), ("MAV_CMD_NAV_LAND", "ACCEPTED"),
                    ("MAV_CMD_COMPONENT_ARM_DISARM", "ACCEPTED")]
    texts = [(x["severity"], x["text"]) for x in s["status_texts"]]
    assert ("WARNING", LONG_TEXT) in texts                              # chunks joined
    assert ("ERROR", "Servo 5 overload") in texts
    assert [x["text"] for x in s["errors"]["status_texts"]] == ["Servo 5 overload"]
    assert [c["command"] for c in s["errors"]["refused_commands"]] == ["MAV_CMD_COMPONENT_ARM_DISARM"]
    assert [(p["name"], p["old"], p["value"], p["requested"], p["from"]) for p in s["param_changes"]] == [
        ("POS_KP_X", None, 4.0, 4.0, "255:190")]
    assert s["loop"]["ticks_total"] == 500 and s["loop"]["overruns_total"] == 3 and s["loop"]["tick_us_max"] == 2500
    assert s["message_counts"] == dict(sorted(pymavlink_counts(flight_tlog).items()))
    rc, out, _ = run_cli("log", "summary", flight_tlog)
    assert rc == 0 and "TAKEOFF" in out and "Servo 5 overload" in out and "armed at" in out


def test_export_writes_one_csv_per_message_type(flight_tlog, tmp_path):
    rc, out, _ = run_cli("log", "export", flight_tlog, "--csv", tmp_path)
    assert rc == 0
    counts = pymavlink_counts(flight_tlog)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{t}.csv" for t in counts)
    for mtype, n in counts.items():
        with open(tmp_path / f"{mtype}.csv") as f:
            rows = list(csv.reader(f))
        assert len(rows) == n + 1, mtype
    with open(tmp_path / "DRAGON_CONTROL_STATUS.csv") as f:
        rows = list(csv.DictReader(f))
    assert [float(rows[-1][f"thrust_{i} [N]"]) for i in range(4)] == [18.0, 19.0, 20.0, 21.0]
    assert float(rows[-1]["t [s]"]) == pytest.approx(float(rows[-1]["time_usec [us]"]) * 1e-6)
    with open(tmp_path / "HEARTBEAT.csv") as f:
        hb = list(csv.DictReader(f))
    assert {r["src_system"] for r in hb} == {"1", "255"}                  # both directions of the link
    rc, _, err = run_cli("log", "export", flight_tlog, "--csv", tmp_path / "x", "--type", "NO_SUCH_MESSAGE")
    assert rc == 2 and "no messages of type NO_SUCH_MESSAGE" in err


def test_corrupt_and_truncated_logs_are_read_around(flight_tlog, tmp_path):
    data = flight_tlog.read_bytes()
    good = read_tlog(flight_tlog)
    cut = good.size // 2
    # find a record boundary near the middle: the junk goes between two records
    offset, boundary = 0, None
    for e in good.order:
        size = 8 + len(e.msg.get_msgbuf())
        if offset >= cut:
            boundary = offset
            break
        offset += size
    junk = bytes(range(7, 44))
    corrupt = tmp_path / "corrupt.tlog"
    corrupt.write_bytes(data[:boundary] + junk + data[boundary:-5])     # junk inside, last packet cut short
    log = read_tlog(corrupt)
    assert log.skipped_bytes == len(junk) + (8 + len(good.order[-1].msg.get_msgbuf()) - 5)
    assert len(log.order) == len(good.order) - 1 and log.bad_records == 0
    rc, s, _ = run_json("log", "summary", corrupt, "--json")
    assert rc == 0 and [m["mode"] for m in s["modes"]][:4] == ["DISARMED", "IDLE", "TAKEOFF", "LAND"]


def test_files_that_are_no_tlog_are_refused(tmp_path):
    text = tmp_path / "notes.tlog"
    text.write_text("this is not a telemetry log\n" * 20)
    rc, _, err = run_cli("log", "summary", text)
    assert rc == 2 and "no MAVLink packets found" in err
    empty = tmp_path / "empty.tlog"
    empty.write_bytes(b"")
    assert run_cli("log", "plot", empty, "--out", tmp_path / "p")[0] == 2
    rc, _, err = run_cli("log", "summary", tmp_path / "missing.tlog")
    assert rc == 2 and "cannot read" in err
    assert not os.path.exists(tmp_path / "p")
