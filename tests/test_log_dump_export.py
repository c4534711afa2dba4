"""`dragon log dump` (pymavlink's mavlogdump with the DRAGON dialect, its output formats) and `dragon log export`
(ENU/FLU columns with units in the header) on a tlog of the real GcsLink with known telemetry; the installed
`dragon` pymavlink dialect (tools/gen_dialect.py --install, run by `make install`) read by the venv's stock
mavlogdump.py gives the same lines."""
import csv
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tools import gen_dialect

from .test_gcs_support import run_cli
from .test_link_support import Vehicle

MAVLOGDUMP = Path(sys.executable).parent / "mavlogdump.py"


@pytest.fixture(scope="module")
def tlog(tmp_path_factory):
    path = tmp_path_factory.mktemp("dump") / "known.tlog"
    vehicle = Vehicle(tlog_path=path)
    # ENU position (1, 2, 3), velocity (0.1, 0.2, 0.3), yaw 0.5 rad from east, external force up 4 N
    vehicle.extra = {"cog_position_enu": (1.0, 2.0, 3.0), "velocity_enu": (0.1, 0.2, 0.3),
                     "attitude_q": (math.cos(0.25), 0.0, 0.0, math.sin(0.25)), "ext_force_enu": (0.0, 0.0, 4.0),
                     "cog_target_enu": (1.0, 2.0, 3.5), "yaw_target": 0.5}
    try:
        for _ in range(150):
            vehicle.step(0.01)
    finally:
        vehicle.close()
    return path


def rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_export_gives_enu_columns_with_units(tlog, tmp_path):
    rc, _, err = run_cli("log", "export", tlog, "--csv", tmp_path)
    assert rc == 0, err
    pos = rows(tmp_path / "LOCAL_POSITION_NED.csv")[-1]
    assert [float(pos[k]) for k in ("x_east [m]", "y_north [m]", "z_up [m]")] == pytest.approx([1.0, 2.0, 3.0])
    assert [float(pos[k]) for k in ("vx_east [m/s]", "vy_north [m/s]", "vz_up [m/s]")] == pytest.approx(
        [0.1, 0.2, 0.3])
    assert "t [s]" in pos and "time_boot_ms [ms]" in pos and "x" not in pos
    att = rows(tmp_path / "ATTITUDE.csv")[-1]
    assert float(att["yaw_enu [rad]"]) == pytest.approx(0.5, abs=1e-6)
    assert float(att["roll [rad]"]) == pytest.approx(0.0, abs=1e-6)
    target = rows(tmp_path / "POSITION_TARGET_LOCAL_NED.csv")[-1]
    assert float(target["z_up [m]"]) == pytest.approx(3.5) and float(target["yaw_enu [rad]"]) == pytest.approx(0.5)
    wrench = rows(tmp_path / "DRAGON_WRENCH_ESTIMATE.csv")[-1]
    assert [float(wrench[f"force_{a} [N]"]) for a in ("east", "north", "up")] == pytest.approx([0, 0, 4.0])
    ctl = rows(tmp_path / "DRAGON_CONTROL_STATUS.csv")[-1]
    assert float(ctl["cog_target_up [m]"]) == pytest.approx(3.5) and float(ctl["yaw_target_enu [rad]"]) == \
        pytest.approx(0.5)


def test_dump_prints_dragon_messages_in_mavlogdump_formats(tlog):
    rc, out, _ = run_cli("log", "dump", tlog, "--types", "DRAGON_*")
    assert rc == 0
    lines = out.splitlines()
    kinds = {line.split()[2] for line in lines}
    assert kinds == {"DRAGON_CONTROL_STATUS", "DRAGON_JOINT_STATUS", "DRAGON_LOOP_STATUS",
                     "DRAGON_WRENCH_ESTIMATE", "DRAGON_GRASP_STATUS", "DRAGON_MANIPULATION_STATUS"}
    assert "UNKNOWN" not in out
    rc, out, _ = run_cli("log", "dump", tlog, "--types", "DRAGON_WRENCH_ESTIMATE", "--format", "json")
    recs = [json.loads(line) for line in out.splitlines()]
    assert recs and all(r["meta"]["type"] == "DRAGON_WRENCH_ESTIMATE" for r in recs)
    assert recs[-1]["data"]["force"][2] == pytest.approx(-4.0)        # the wire is NED
    rc, out, _ = run_cli("log", "dump", tlog, "--types", "DRAGON_LOOP_STATUS", "--format", "csv")
    header, *body = out.splitlines()
    assert rc == 0 and header.startswith("timestamp,") and "DRAGON_LOOP_STATUS.rate_hz" in header and body
    from pymavlink import mavutil
    assert mavutil.current_dialect != "dragon"                         # the process-wide dialect is restored


def test_dump_refuses_bad_arguments_with_one_message(tlog, tmp_path):
    for argv, words in ((("log", "dump", tmp_path / "none.tlog"), "no such file"),
                        (("log", "dump", tlog, "--types", "NO_SUCH_*"), "no message of the DRAGON dialect"),
                        (("log", "dump", tlog, "--format", "csv"), "needs --types"),
                        (("log", "dump", tlog, "--format", "xml"), "one of standard")):
        rc, out, err = run_cli(*argv)
        assert rc == 2 and words in err and "Traceback" not in err, (argv, err)


def test_the_stock_mavlogdump_decodes_dragon_messages_after_make_install(tlog):
    assert gen_dialect.installed_is_current(), "run `make install` (python -m tools.gen_dialect --install)"
    stock = subprocess.run([sys.executable, str(MAVLOGDUMP), "--dialect", "dragon", "--types", "DRAGON_*",
                            str(tlog)], capture_output=True, text=True, timeout=120,
                           env={k: v for k, v in os.environ.items() if k != "MAVLINK20"})
    assert stock.returncode == 0, stock.stderr[-2000:]
    rc, ours, _ = run_cli("log", "dump", tlog, "--types", "DRAGON_*")
    assert stock.stdout == ours and stock.stdout.count("\n") > 10
