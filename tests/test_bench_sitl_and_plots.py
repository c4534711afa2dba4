"""`dragon bench sitl --json` prints its figures (reported, never asserted as speeds), and `dragon sitl --plots`
writes the log plots of its own flight."""
import json
from pathlib import Path

from tools.cli import main


def test_bench_sitl_json_contract(capsys):
    assert main(["bench", "sitl", "--json", "--seconds", "1", "--repeats", "1", "--hover-seconds", "2"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("physics_rtf", "physics_contacts_rtf", "lockstep_link_rtf", "hover_rtf"):
        assert out[key] > 0, key
    assert out["hover_tick_us_p50"] > 0 and out["hover_sim_s"] > 2
    assert out["hover_rtf_runs"] == [out["hover_rtf"]]          # one run: the best is that run


def test_sitl_plots_its_own_log(capsys, tmp_path):
    plots = tmp_path / "plots"
    assert main(["sitl", "--scenario", "hover", "--duration", "2", "--plots", str(plots), "--quiet", "--profile", "ideal"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["completed"] and report["passed"]
    names = {Path(p).name for p in report["plots"]}
    assert {"position.png", "attitude.png", "rotors.png", "gyro.png", "joints.png"} <= names
    for p in report["plots"]:
        data = Path(p).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert Path(report["log"]).stat().st_size > 0


def test_machine_stall_floor_contract():
    from tools.bench_hover import machine_stalls
    out = machine_stalls(0.2, 0.0025)
    assert out["machine_stall_threshold_us"] == 2500 and out["machine_stall_seconds"] == 0.2
    assert out["machine_stalls"] >= 0 and out["machine_stall_max_us"] > 0


def test_bench_loop_is_a_dragon_bench_command(capsys):
    import pytest
    with pytest.raises(SystemExit):
        main(["bench", "loop", "--help"])
    text = capsys.readouterr().out
    assert "--rates" in text and "--seconds" in text
