"""`dragon bench control --json` prints the contract object (times are reported, never asserted)."""
import json

from tools.cli import main


def test_bench_control_json_contract(capsys):
    assert main(["bench", "control", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ticks"] >= 10000
    for key in ("model_update_us", "pose_control_us", "allocation_us", "allocation_with_strategies_us",
                "joint_rows_us", "tick_us", "reference_allocation_us"):
        assert set(out[key]) == {"p50", "p99", "max"} and 0 < out[key]["p50"] <= out[key]["p99"] <= out[key]["max"]
    assert out["speedup_vs_reference"] > 0
    assert set(out["iterations"]) >= {"mean", "p95", "max"}
    # convergence is a property of the algorithm, not of the machine: most hover-like cases need <= 3 steps
    assert out["iterations"]["within_3"] >= 0.95
    assert out["residual_max"] < 1e-5
    # the flown allocation: the default stage 2 is joint-load aware, so its per-tick joint rows are in the figure
    assert out["joint_aware_stage2"] is True
    assert out["allocation_with_strategies_us"]["p50"] > out["joint_rows_us"]["p50"]
