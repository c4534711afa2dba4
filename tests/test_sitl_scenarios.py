"""End-to-end lockstep SITL: `dragon sitl` launches the bridge and the flight stack as separate processes and flies
the scenarios as a ground station over MAVLink. Hover (with commands in the wrong state, which must be DENIED and
change nothing), transform (paper 5.2.1), the report contract of DESIGN.md, the tlog, and determinism (same seed,
same report). Kept short in simulated time."""
import json
import os
import subprocess
import sys

import pytest

from tools.sitl.runner import SitlError, SitlOptions, physics_hz_for, run_scenario
from tools.sitl.scenarios import SCENARIOS, Accumulator, criteria

pytestmark = pytest.mark.sitl

HOVER_S = 8.0
WALL_CLOCK_KEYS = ("wall_time_s", "realtime_factor", "startup_s", "logs", "log_tail")
REQUIRED = ("scenario", "method", "completed", "crashed", "sim_time_s", "wall_time_s", "realtime_factor",
            "rms_pos_err_m", "rms_att_err_rad", "max_att_err_rad", "loop", "events")


@pytest.fixture(scope="module")
def hover_cli(tmp_path_factory):
    """`dragon sitl --scenario hover` through the real CLI (exit status, stdout, --report, --log)."""
    d = tmp_path_factory.mktemp("hover")
    report, tlog = d / "report.json", d / "flight.tlog"
    cmd = [sys.executable, "-m", "tools.cli", "sitl", "--scenario", "hover", "--duration", str(HOVER_S),
           "--seed", "3", "--report", str(report), "--log", str(tlog), "--profile", "ideal"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=240, env=dict(os.environ, MAVLINK20="1"))
    return p, report, tlog


def deterministic_part(report: dict) -> dict:
    r = {k: v for k, v in report.items() if k not in WALL_CLOCK_KEYS}
    r["loop"] = {"ticks": report["loop"]["ticks"], "rate_hz": report["loop"]["rate_hz"]}  # the rest is wall time
    return r


def test_hover_scenario_passes_and_prints_the_report(hover_cli):
    p, report_path, _ = hover_cli
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    report = json.loads(p.stdout)
    assert report == json.loads(report_path.read_text())
    for key in REQUIRED:
        assert key in report, key
    assert report["completed"] and not report["crashed"] and report["passed"] and report["error"] is None
    assert report["profile"] == "ideal" and report["seed"] == 3
    for k in ("ticks", "overruns", "tick_us_p50", "tick_us_p99"):
        assert k in report["loop"]
    assert report["loop"]["ticks"] >= report["sim_time_s"] * 100 - 1
    assert report["rms_phases"] == ["hover"]
    hover = report["phases"]["hover"]
    assert hover["ticks"] == pytest.approx(HOVER_S * 100, abs=10)
    assert all(v <= 0.03 for v in report["rms_pos_err_m"]) and all(v <= 0.03 for v in report["rms_att_err_rad"])
    truth = report["truth"]
    assert truth is not None and all(v <= 0.03 for v in truth["rms_pos_err_m"] + truth["rms_att_err_rad"])
    assert [c["ok"] for c in report["criteria"]] == [True] * 6
    assert report["max_true_tilt_rad"] < 0.1


def test_commands_in_the_wrong_state_are_denied_and_change_nothing(hover_cli):
    report = json.loads(hover_cli[0].stdout)
    commands = [(e["command"], e["result"]) for e in report["events"] if e["event"] == "command"]
    assert commands[:2] == [("takeoff 1 m", "DENIED"), ("transform transformed", "DENIED")]
    assert commands[2:] == [("arm", "ACCEPTED"), ("takeoff 1 m", "ACCEPTED"), ("land", "ACCEPTED")]
    assert report["wrong_state_unchanged"] is True
    texts = [e["text"] for e in report["events"] if e["event"] == "text"]
    assert "Takeoff: not armed" in texts and "Transform: only while hovering (mode DISARMED)" in texts
    assert texts.index("Armed") > texts.index("Takeoff: not armed")
    assert "Landed, disarmed" in texts


def test_the_tlog_records_the_flight(hover_cli):
    _, _, tlog = hover_cli
    from pymavlink import mavutil
    mlog = mavutil.mavlink_connection(str(tlog), dialect="common")
    types, modes = {}, []
    while True:
        m = mlog.recv_match()
        if m is None:
            break
        types[m.get_type()] = types.get(m.get_type(), 0) + 1
        if m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1:
            modes.append(m.custom_mode)
    for kind in ("HEARTBEAT", "SYS_STATUS", "ATTITUDE", "LOCAL_POSITION_NED", "COMMAND_LONG", "COMMAND_ACK",
                 "STATUSTEXT", "DEBUG_FLOAT_ARRAY"):
        assert types.get(kind, 0) > 0, (kind, types)
    assert {0, 2, 3, 5} <= set(modes)               # DISARMED, TAKEOFF, HOVER, LAND went out in the heartbeat


def test_same_seed_gives_the_same_report(hover_cli):
    first = json.loads(hover_cli[0].stdout)
    again = run_scenario(SitlOptions("hover", duration=HOVER_S, seed=3, profile="ideal"))
    assert deterministic_part(again) == deterministic_part(first)
    other = run_scenario(SitlOptions("hover", duration=HOVER_S, seed=4, profile="ideal"))
    assert other["passed"]
    assert other["rms_pos_err_m"] != first["rms_pos_err_m"]          # the seed matters (noise streams)


def test_transform_scenario_beats_the_paper_figures():
    report = run_scenario(SitlOptions("transform", duration=4.0, seed=1, profile="ideal"))
    assert report["completed"] and not report["crashed"], report.get("error")
    assert report["passed"], report["criteria"]
    assert report["rms_phases"] == ["transform", "hover_transformed", "transform_back"]
    for v, lim in zip(report["rms_pos_err_m"], (0.07, 0.05, 0.03)):
        assert v <= lim
    for v, lim in zip(report["rms_att_err_rad"], (0.04, 0.03, 0.04)):
        assert v <= lim
    # quasi-static: pi rad of q1_yaw at <= 0.31 rad/s takes >= 10.1 s, and the joints end at the pose
    assert report["transform_time_s"] >= 3.1416 / 0.31 and report["transform_back_time_s"] >= 3.1416 / 0.31
    assert report["transform_joint_err_rad"] < 0.05 and report["transform_back_joint_err_rad"] < 0.05
    texts = [e["text"] for e in report["events"] if e["event"] == "text"]
    assert "Transform to 'transformed' complete" in texts and "Transform to 'normal' complete" in texts
    _check_flight_figures(report)


def _check_flight_figures(report):
    """The Fig. 13-16 figures: measured gimbal roll rates, the IMU gyro at the bridge's 200 Hz, its PSD and bands."""
    assert 0 < report["gimbal_roll_rate_rms_rad_s"] < 0.5
    assert report["gyro_sample_rate_hz"] == 200.0
    bands = report["gyro_band_power"]
    assert [b["band_hz"] for b in bands] == [[0.1, 1.0], [1.0, 3.0], [3.0, 10.0], [10.0, 30.0], [30.0, 50.0]]
    assert all(b["power"] > 0 for b in bands)
    axes = report["gyro_band_power_axes"]     # per IMU axis: they add up to the band (5 significant digits)
    for i, b in enumerate(bands):
        assert sum(axes[a][i] for a in "xyz") == pytest.approx(b["power"], rel=1e-3)
    psd = report["gyro_psd"]
    assert len(psd["freq_hz"]) == len(psd["psd_rad2_s2_hz"]) and psd["freq_hz"][-1] <= 50.0
    assert 0 <= report["max_true_tilt_rad"] < 0.3


def test_singular_scenario_proposed_method_hovers_the_rhombus(tmp_path):
    """Paper 5.2.2: the rhombus is singular for the conventional method; the proposed one hovers it (Fig. 15)."""
    tlog = tmp_path / "singular.tlog"
    report = run_scenario(SitlOptions("singular", duration=8.0, seed=2, log=str(tlog)))
    assert report["completed"] and not report["crashed"], report.get("error")
    assert report["passed"], report["criteria"]
    assert report["rms_phases"] == ["hover_rhombus"]
    for v, lim in zip(report["rms_pos_err_m"], (0.06, 0.08, 0.02)):
        assert v <= lim
    for v, lim in zip(report["rms_att_err_rad"], (0.05, 0.03, 0.07)):
        assert v <= lim
    assert report["oscillation"] is None
    _check_flight_figures(report)
    texts = [e["text"] for e in report["events"] if e["event"] == "text"]
    assert "Transform to 'rhombus' complete" in texts
    _check_stage2_and_avoidance_telemetry(tlog)


def _check_stage2_and_avoidance_telemetry(tlog):
    """DRAGON_CONTROL_STATUS's extensions in the rhombus: the roll offset of eq 86 on a valid rotor, and the share
    of the D terms the bounded stage 2 withholds there (ALLOC_S2_GAIN 3 against 1/s_min far above it)."""
    from pymavlink import mavutil

    from .test_link_support import dragon_dialect
    with dragon_dialect():
        conn = mavutil.mavlink_connection(str(tlog))
    rows = []
    while (msg := conn.recv_match(type="DRAGON_CONTROL_STATUS")) is not None:
        rows.append((msg.sing_offset, msg.sing_rotor, msg.s2_withheld, msg.s2_joint_load, msg.n_rotors))
    conn.close()
    last = rows[-10:]                      # the hover in the rhombus (the scenario lands by descending in it)
    assert len(rows) > 20 and all(0 <= r[1] < r[4] for r in last)
    assert all(abs(r[0]) > 0.1 for r in last), last     # avoidance holds an offset throughout that hover
    assert all(r[2] > 0.0 and r[3] > 0.0 for r in last), last
    # and `dragon log summary` of the same tlog reports them
    from .test_gcs_support import run_json
    rc, summary, _ = run_json("log", "summary", tlog, "--json")
    a = summary["allocation"]
    assert rc == 0 and a["sing_offset_samples"] >= 10 and a["sing_offset_max_abs_rad"] > 0.1
    assert a["s2_withheld_max"] >= max(r[2] for r in last) * 0.999 and a["s2_withheld_mean"] > 0.0


def test_criteria_and_physics_rate_helpers():
    acc = Accumulator()
    d = [0.0] * 58
    d[0] = 100
    d[1:4] = [100 * 0.02 ** 2, 100 * 0.04 ** 2, 100 * 0.01 ** 2]
    d[4:7] = [100 * 0.01 ** 2] * 3
    acc.add(d, 1.0)
    res = {c.name: (c.value, c.ok) for c in criteria(SCENARIOS["hover"], acc)}
    assert res["rms_pos_err_m.x"] == (0.02, True) and res["rms_pos_err_m.y"] == (0.04, False)
    assert res["rms_att_err_rad.yaw"] == (0.01, True)
    assert [physics_hz_for(r) for r in (100, 200, 400, 250, 150, 50)] == [1000, 1000, 1200, 1000, 1200, 1000]
    with pytest.raises(SitlError):
        physics_hz_for(333)
