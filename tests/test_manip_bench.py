"""`dragon bench manip --json` prints the solver comparison object (times are reported, never asserted)."""
import json

from tools.cli import main


def test_bench_manip_json_contract(capsys):
    assert main(["bench", "manip", "--json", "--cases", "5"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["variables"] == 12 and out["general_rows"] == 10 and out["cases"] == 20
    assert set(out["solvers"]) == {"daqp", "proxsuite", "osqp", "quadprog"}
    assert out["solvers"][out["default_solver"]]["installed"]
    for s in out["solvers"].values():
        if not s["installed"]:
            continue
        t = s["solve_us"]
        assert set(t) == {"p50", "p99", "max"} and 0 < t["p50"] <= t["p99"] <= t["max"]
        assert set(s["solved"]) == {"interior", "active", "violated_start", "near_singular"}
    # the default solver's answers are the active-set reference's, on every family (a property, not a timing)
    d = out["solvers"][out["default_solver"]]
    assert all(v == "5/5" for v in d["solved"].values())
    assert d["max_dev_from_reference"] < 1e-6 and d["max_violation"] < 1e-8
    for key in ("numpy_unconstrained_solve_us", "build_qp_us", "plan_step_us"):
        assert 0 < out[key]["p50"] <= out[key]["p99"]
