"""`dragon log summary|plot` on the tlog of a real SITL flight (`dragon sitl --scenario hover --log`), and
pymavlink's mavlogdump.py reading the same file. The plot series are checked against message counts taken with
pymavlink's own tlog reader, the PNGs decoded as images."""
import json
import os
import subprocess
import sys
from collections import Counter

import numpy as np
import pytest
from PIL import Image

from .test_gcs_support import REPO, run_json
from .test_log_tlog import pymavlink_counts

pytestmark = pytest.mark.sitl


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    work = tmp_path_factory.mktemp("sitl_flight")
    tlog, report = work / "hover.tlog", work / "report.json"
    env = dict(os.environ, MAVLINK20="1", PYTHONUNBUFFERED="1")
    env.setdefault("NUMBA_CACHE_DIR", str(REPO / "build" / "numba-cache"))
    proc = subprocess.run([sys.executable, "-m", "tools.cli", "sitl", "--scenario", "hover", "--duration", "1",
                           "--log", str(tlog), "--report", str(report), "--quiet", "--profile", "ideal"], cwd=str(REPO), env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return tlog, json.loads(report.read_text()), work


def test_summary_of_a_sitl_flight(flight):
    tlog, report, _ = flight
    rc, s, _ = run_json("log", "summary", tlog, "--json")
    assert rc == 0 and s["vehicle"] == "1:1" and s["bad_records"] == 0 and s["lost_packets"] == 0
    # the lockstep sync markers give the modes at 0.1 s resolution: even the 0.1 s in IDLE and the final disarm
    assert [(t["from"], t["to"]) for t in s["transitions"]] == [
        ("DISARMED", "IDLE"), ("IDLE", "TAKEOFF"), ("TAKEOFF", "HOVER"), ("HOVER", "LAND"), ("LAND", "DISARMED")]
    assert [a["event"] for a in s["arming"]] == ["armed", "disarmed"]
    assert s["duration_s"] == pytest.approx(report["sim_time_s"], abs=0.3)   # simulated seconds
    texts = [x["text"] for x in s["status_texts"]]
    assert any(t.startswith("Takeoff complete") for t in texts) and "Landed, disarmed" in texts
    # the scenario's wrong-state commands were refused, the real ones accepted
    cmds = [(c["command"], c["result"]) for c in s["commands"]]
    assert ("MAV_CMD_NAV_TAKEOFF", "DENIED") in cmds and ("MAV_CMD_COMPONENT_ARM_DISARM", "ACCEPTED") in cmds
    assert ("MAV_CMD_NAV_LAND", "ACCEPTED") in cmds
    assert s["loop"]["ticks_total"] >= 0.9 * report["sim_time_s"] * s["loop"]["rate_hz"]
    assert s["loop"]["overruns_total"] <= report["loop"]["overruns"]        # the last window may not be streamed
    hover = s["tracking"]["HOVER"]
    assert hover["samples"] > 0 and max(hover["rms_pos_err_m"]) < 0.2 and hover["max_att_err_rad"] < 0.1
    assert s["allocation"]["branch_fraction"].get("normal", 0) > 0.5
    # the normal pose: stage 2 realises every D term (1/s_min sqrt 2 < ALLOC_S2_GAIN), no eq 86 offset is needed
    assert s["allocation"]["s2_withheld_max"] < 1e-6
    assert s["allocation"]["sing_offset_samples"] == 0 and s["allocation"]["sing_offset_max_abs_rad"] == 0.0
    assert s["message_counts"] == dict(sorted(pymavlink_counts(tlog).items()))


def test_plots_of_a_sitl_flight(flight):
    tlog, _, work = flight
    out = work / "plots"
    rc, paths, _ = run_json("log", "plot", tlog, "--out", out, "--json")
    assert rc == 0
    names = sorted(os.path.basename(p) for p in paths)
    assert names == sorted(["position.png", "attitude.png", "rotors.png", "gyro.png", "joints.png", "wrench.png",
                            "allocation.png", "loop.png"])
    counts = pymavlink_counts(tlog)
    n_cs, n_js = counts["DRAGON_CONTROL_STATUS"], counts["DRAGON_JOINT_STATUS"]
    expected = {
        "position.png": {"x": counts["LOCAL_POSITION_NED"], "z target": n_cs, "e_r z": n_cs},
        "attitude.png": {"roll": counts["ATTITUDE_QUATERNION"], "yaw target": n_cs, "e_R pitch": n_cs},
        "rotors.png": {**{f"lambda_{i}": n_cs for i in range(1, 5)}, **{f"phi_{i}": n_cs for i in range(1, 5)},
                       **{f"theta_{i}": n_cs for i in range(1, 5)}},
        "gyro.png": {"omega_x (roll)": counts["ATTITUDE"], "omega_z (yaw)": counts["ATTITUDE"]},
        "joints.png": {f"{kind}: q{k}_{ax}": n_js for kind in ("angle", "torque") for k in (1, 2, 3)
                       for ax in ("pitch", "yaw")},
        "wrench.png": {"f_ex z": counts["DRAGON_WRENCH_ESTIMATE"], "m_obj": counts["DRAGON_WRENCH_ESTIMATE"]},
        "allocation.png": {"f_min": n_cs, "tau_min": n_cs, "branch": n_cs, "s2 withheld": n_cs,
                           "eq 86 offset [rad]": n_cs},
        "loop.png": {"p99": counts["DRAGON_LOOP_STATUS"], "overruns": counts["DRAGON_LOOP_STATUS"]},
    }
    for p in paths:
        name = os.path.basename(p)
        assert os.path.getsize(p) > 10_000
        with Image.open(p) as img:
            assert img.format == "PNG" and img.size[0] >= 800 and img.size[1] >= 400
            pixels = np.asarray(img.convert("L"), dtype=float)
            series = json.loads(img.info["Series"])
        assert pixels.std() > 10 and (pixels < 128).mean() > 0.005      # drawn on, not blank
        for label, n in expected[name].items():
            assert series.get(label) == n, (name, label, series)
    with Image.open(out / "gyro.png") as img:
        series = json.loads(img.info["Series"])
    assert all(series[f"spectrum: omega_{a}"] > 5 for a in ("x (roll)", "y (pitch)", "z (yaw)"))


def test_mavlogdump_reads_the_sitl_tlog(flight):
    tlog, _, _ = flight
    dump = subprocess.run([sys.executable, "-m", "pymavlink.tools.mavlogdump", "--types",
                           "HEARTBEAT,ATTITUDE,LOCAL_POSITION_NED,STATUSTEXT,COMMAND_ACK", str(tlog)],
                          capture_output=True, text=True, timeout=120, env=dict(os.environ, MAVLINK20="1"))
    assert dump.returncode == 0, dump.stderr[-2000:]
    seen = Counter(line.split()[2] for line in dump.stdout.splitlines() if len(line.split()) > 2)
    rc, s, _ = run_json("log", "summary", tlog, "--json")
    for mtype in ("HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "STATUSTEXT", "COMMAND_ACK"):
        assert seen[mtype] == s["message_counts"][mtype] > 0, mtype
    assert "Landed, disarmed" in dump.stdout


def test_stock_mavlogdump_decodes_every_dragon_message_of_the_sitl_tlog(flight):
    """After the README's set-up (make install puts the `dragon` dialect where pymavlink finds it), the venv's
    mavlogdump.py decodes every DRAGON_* message the flight logged: none is UNKNOWN, and the counts are ours."""
    from tools import gen_dialect
    tlog, _, _ = flight
    assert gen_dialect.installed_is_current(), "run `make install` (python -m tools.gen_dialect --install)"
    mavlogdump = os.path.join(os.path.dirname(sys.executable), "mavlogdump.py")
    dump = subprocess.run([sys.executable, mavlogdump, "--dialect", "dragon", str(tlog)], capture_output=True,
                          text=True, timeout=120, env={k: v for k, v in os.environ.items() if k != "MAVLINK20"})
    assert dump.returncode == 0, dump.stderr[-2000:]
    seen = Counter(line.split()[2] for line in dump.stdout.splitlines() if len(line.split()) > 2)
    assert not [k for k in seen if k.startswith("UNKNOWN")], seen
    rc, s, _ = run_json("log", "summary", tlog, "--json")
    dragon = {k: v for k, v in s["message_counts"].items() if k.startswith("DRAGON_")}
    assert {"DRAGON_CONTROL_STATUS", "DRAGON_JOINT_STATUS", "DRAGON_LOOP_STATUS"} <= set(dragon)
    for mtype, n in dragon.items():
        assert seen[mtype] == n, mtype
def test_control_status_reports_the_allocation_branch(flight):
    """DRAGON_CONTROL_STATUS.branch is the allocation's own bitmask: the proposed method's TWO_STAGE bit on
    every sample after the first tick (it used to be always 0, so saturation could never be reported)."""
    from pymavlink import mavutil

    from params.mavlink import dragon as d

    from .test_link_support import dragon_dialect
    tlog, _, _ = flight
    with dragon_dialect():
        conn = mavutil.mavlink_connection(str(tlog))
    branches = []
    while (msg := conn.recv_match(type="DRAGON_CONTROL_STATUS")) is not None:
        branches.append(int(msg.branch))
    conn.close()
    assert len(branches) > 10
    with_bits = [b for b in branches if b]
    assert len(with_bits) >= len(branches) - 2
    assert all(b & d.DRAGON_ALLOC_BRANCH_TWO_STAGE and not b & d.DRAGON_ALLOC_BRANCH_CONVENTIONAL for b in with_bits)
