"""`dragon analyze volume`: hover controllability of a pose, before/after singularity avoidance, and its plot."""
import json

import pytest

from tools.cli import main


def _json(capsys, *argv):
    assert main(["analyze", "volume", *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_normal_form_needs_no_avoidance(capsys):
    rep = _json(capsys, "--pose", "normal")
    assert rep["f_min"] == 4.0 and rep["tau_min"] > 0.3
    assert rep["avoidance_active"] is False
    assert rep["tau_min_after_avoidance"] == rep["tau_min_fixed_roll"] >= rep["bounds"]["tau_min"]
    assert sum(rep["hover_thrust"]) == pytest.approx(rep["mass_kg"] * 9.80665)


def test_rhombus_avoidance_multiplies_tau_min_and_plots(capsys, tmp_path):
    png = tmp_path / "rhombus.png"
    rep = _json(capsys, "--pose", "rhombus", "--plot", str(png))
    assert rep["tau_min_fixed_roll"] < rep["bounds"]["tau_min"]                 # singular with hover rolls (Fig. 7)
    assert rep["tau_min_after_avoidance"] >= 3 * rep["tau_min_fixed_roll"]      # Fig. 8
    assert rep["tau_min_after_avoidance"] >= rep["bounds"]["tau_min"]
    assert rep["avoidance_active"] and abs(rep["avoidance_roll_offset"]) >= 0.5
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_given_rolls_and_bad_input(capsys):
    rep = _json(capsys, "--pose", "rhombus", "--gimbal-roll", "1.5708,-1.5708,-1.5708,1.5708")
    assert rep["f_min_given_roll"] < 1e-6 and rep["tau_min_given_roll"] < rep["tau_min"]
    assert main(["analyze", "volume", "--pose", "rhombus", "--gimbal-roll", "1,2"]) == 2
    assert "expected 4 values" in capsys.readouterr().err
    assert main(["analyze", "volume", "--pose", "banana"]) == 2
    assert "known poses" in capsys.readouterr().err
