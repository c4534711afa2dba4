"""Lockstep `dragon sitl --scenario hover` under the default (realistic) simulation profile: the flight stack
flies the robot as built (sim_bridge/profiles/realistic.yaml), not its description. Short in simulated time."""
import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.sitl


def test_realistic_hover_completes(tmp_path):
    report = tmp_path / "report.json"
    cmd = [sys.executable, "-m", "tools.cli", "sitl", "--scenario", "hover", "--duration", "4", "--seed", "1",
           "--report", str(report), "--quiet"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=400, env=dict(os.environ, MAVLINK20="1"))
    assert p.returncode in (0, 1), p.stdout[-3000:] + p.stderr[-3000:]  # 1: a criterion missed (reported)
    r = json.loads(report.read_text())
    assert r["profile"] == "realistic" and r["seed"] == 1
    assert r["completed"] and not r["crashed"] and r["error"] is None
    # it hovers: within a few cm / a few degrees (the robot as built is not the controller's model)
    truth = r["truth"]
    assert all(v < 0.1 for v in truth["rms_pos_err_m"]) and all(v < 0.1 for v in truth["rms_att_err_rad"])
    assert r["max_true_tilt_rad"] < 0.2
