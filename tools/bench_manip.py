"""`dragon bench manip`: the QP solvers of the whole-body planning step (Appendix E, eqs 173-176) on our problem.

Cases are real planning QPs of the robot description (12 variables and 10 general rows for the quad), in four
families: `interior` (small end-effector steps, no bound active), `active` (saturated steps of eq 170: joint and
root speed bounds active), `violated_start` (joint torque bound tightened below the current static torque and a
joint past its range: the relaxed rows and the driven-back joint), `near_singular` (straight chain, rolled root: the
damped statics give large, badly scaled rows). Each solver solves every case; reported per solver: solve time
p50/p99/max (us, the solver call alone, same cases, same run), success per family, the largest distance from the
quadprog active-set solution (the reference; daqp if quadprog is not installed) and the largest bound violation. The numpy baseline is the dense solve of the same
problem without its inequalities (H x = -g by Cholesky), timed on the same cases. Then the whole planning step
(Jacobians + QP + eq 176) with the default solver, against the 10 and 20 Hz planning budgets.
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

FAMILIES = ("interior", "active", "violated_start", "near_singular")


def _stats(samples_ns) -> dict:
    a = np.asarray(samples_ns, dtype=float) / 1000.0
    return {"p50": round(float(np.percentile(a, 50)), 2), "p99": round(float(np.percentile(a, 99)), 2),
            "max": round(float(a.max()), 2)}


def _cases(wb, cfg, rng, per_family):
    from flightstack.manipulation.whole_body import Configuration, build_step_qp, rotation_exp
    nj = wb.nj
    lo, hi = cfg.joint_lower, cfg.joint_upper
    out = []
    for fam in FAMILIES:
        for _ in range(per_family):
            rpy = rng.uniform(-0.3, 0.3, 3)
            q = rng.uniform(lo + 0.05, hi - 0.05)
            c = cfg
            f_ee = rng.uniform(-5.0, 5.0, 3)
            if fam == "interior":
                d_r = rng.normal(size=3) * 1e-3
            elif fam == "active":
                d_r = rng.normal(size=3) * 0.3
            elif fam == "violated_start":
                d_r = rng.normal(size=3) * 0.1
                k = rng.integers(nj)
                q[k] = hi[k] + rng.uniform(0.0, 0.1)
                st = wb.statics(rotation_exp(rpy), q, f_ee)
                c = dataclasses.replace(cfg, tau_max=max(0.5 * float(np.abs(st.torque).max()), 1e-3))
            else:
                q = rng.normal(size=nj) * 1e-4
                rpy = np.array([rng.uniform(0.05, 0.3), 0.0, rng.uniform(-1, 1)])
                d_r = rng.normal(size=3) * 0.05
            xi = Configuration.make(rotation_exp(rpy), rng.uniform(-1, 1, 3), q)
            prob, _, _ = build_step_qp(wb, xi, d_r, f_ee, c)
            out.append((fam, xi, d_r, f_ee, c, prob))
    return out


def bench_manip(args) -> dict:
    from flightstack.manipulation.config import ManipulationConfig
    from flightstack.manipulation.qp import DEFAULT_SOLVER, SOLVERS, solve_qp
    from flightstack.manipulation.whole_body import WholeBodyModel, plan_step
    from flightstack.parameters import ParameterRegistry
    from params.robot_description import load_description

    seed = int(getattr(args, "seed", 0) or 0)
    per_family = max(int(getattr(args, "cases", 50) or 50), 5)
    desc = load_description(getattr(args, "robot", None))
    cfg = ManipulationConfig.from_registry(ParameterRegistry(), desc)
    wb = WholeBodyModel(desc)
    rng = np.random.default_rng(seed)
    cases = _cases(wb, cfg, rng, per_family)
    available = []
    for s in SOLVERS:                                   # warm-up: imports, first-call setup
        try:
            solve_qp(cases[0][5], s)
            available.append(s)
        except ImportError:
            pass                                        # reported as not installed (the test extras pin them)
    ref_solver = "quadprog" if "quadprog" in available else DEFAULT_SOLVER
    reference = [solve_qp(c[5], ref_solver) for c in cases]
    solvers = {s: {"installed": False} for s in SOLVERS if s not in available}
    for s in available:
        times, ok_by, dev, viol = [], {f: 0 for f in FAMILIES}, 0.0, 0.0
        for (fam, *_, prob), ref in zip(cases, reference):
            t0 = time.perf_counter_ns()
            r = solve_qp(prob, s)
            times.append(time.perf_counter_ns() - t0)
            if r.ok:
                ok_by[fam] += 1
                viol = max(viol, prob.violation(r.x))
                if ref.ok:
                    dev = max(dev, float(np.abs(r.x - ref.x).max()))
        solvers[s] = {"installed": True, "solve_us": _stats(times),
                      "solved": {f: f"{ok_by[f]}/{per_family}" for f in FAMILIES},
                      "max_dev_from_reference": float(f"{dev:.3g}"), "max_violation": float(f"{viol:.3g}")}

    base = []
    for *_, prob in cases:
        t0 = time.perf_counter_ns()
        L = np.linalg.cholesky(prob.H)
        np.linalg.solve(L.T, np.linalg.solve(L, -prob.g))
        base.append(time.perf_counter_ns() - t0)

    step_ns, build_ns = [], []
    from flightstack.manipulation.whole_body import build_step_qp
    for fam, xi, d_r, f_ee, c, _ in cases:
        t0 = time.perf_counter_ns()
        build_step_qp(wb, xi, d_r, f_ee, c)
        build_ns.append(time.perf_counter_ns() - t0)
        t0 = time.perf_counter_ns()
        plan_step(wb, xi, d_r, f_ee, c, solver=DEFAULT_SOLVER)
        step_ns.append(time.perf_counter_ns() - t0)
    step = _stats(step_ns)
    return {
        "robot": desc.name,
        "variables": int(cases[0][5].g.shape[0]),
        "general_rows": int(cases[0][5].A.shape[0]),
        "cases": len(cases),
        "reference_solver": ref_solver,
        "solvers": solvers,
        "numpy_unconstrained_solve_us": _stats(base),
        "default_solver": DEFAULT_SOLVER,
        "build_qp_us": _stats(build_ns),
        "plan_step_us": step,
        "plan_step_p99_share_of_10hz": round(step["p99"] / 1e5, 4),
        "plan_step_p99_share_of_20hz": round(step["p99"] / 5e4, 4),
        "seed": seed,
    }
