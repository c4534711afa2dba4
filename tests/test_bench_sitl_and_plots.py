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
    # self-referenced figures: ratios to MuJoCo's bare step for the robot in the air, measured in the same run
    # (1 s: one block, so the ratio is exactly that block's bridge step over its bare step)
    assert out["mj_step_us_air"] > 0 and out["mj_step_us_air_runs"] == [out["mj_step_us_air"]]
    assert out["bridge_vs_mj_step_runs"] == [out["bridge_vs_mj_step"]]
    assert abs(out["bridge_step_us"] - 1e3 / out["physics_rtf"]) <= 0.01 * out["bridge_step_us"]
    assert abs(out["bridge_vs_mj_step"] - out["bridge_step_us"] / out["mj_step_us_air"]) \
        <= 0.01 * out["bridge_vs_mj_step"]
    # that the bridge costs more than its bare steps is checked on CPU time only: the wall-time ratio divides two
    # blocks measured at different moments, and under load (CI, other processes) it was measured 0.89
    assert len(out["bridge_vs_mj_step_cpu_runs"]) == 1 and out["bridge_vs_mj_step_cpu_runs"][0] > 1.0  # CPU time
    # the JSBSim backend's in-air run, referenced to the same bare MuJoCo step (issue 18)
    assert out["jsbsim_physics_rtf"] > 0 and out["jsbsim_bridge_vs_mj_step_runs"] == [out["jsbsim_bridge_vs_mj_step"]]
    assert out["hover_vs_bare_physics_runs"] == [out["hover_vs_bare_physics"]]
    # the machine's state of the run: its load before it, its wall time per loop period (the flight's ticks)
    assert len(out["hover_load_1min_runs"]) == 1 and out["hover_load_1min_runs"][0] >= 0
    assert out["hover_wall_us_per_tick_runs"][0] > 0
    assert 0 <= out["hover_lockstep_blocked_waits_runs"][0] <= out["hover_sim_s"] * 100 + 10   # at most ~1 a tick
    # every hover run is referenced to the least disturbed bare step of the sitting (around the flights, the air runs)
    assert out["hover_mj_step_us_air"] == min(out["hover_mj_step_us_air_runs"] + [out["mj_step_us_air"]])
    bare_s = out["hover_sim_s"] * 1000 * out["hover_mj_step_us_air"] * 1e-6
    assert abs(out["hover_vs_bare_physics"] - out["hover_wall_s"] / bare_s) <= 0.01 * out["hover_vs_bare_physics"]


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
