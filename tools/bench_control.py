"""`dragon bench control`: cost of the control tick's math over random feasible configurations and targets.

Flight-like sequences: each random joint configuration is flown for a few consecutive ticks with targets that drift
around it, so every allocation starts from the previous tick's command as it does in the loop. After a warm-up that
compiles (or loads) the numba kernels, every stage is timed separately: the model update from measured joints,
pose control, the allocation as the loop flies it (both stages, Alg. 1, singularity avoidance, and the per-tick joint
rows of the joint-load-aware stage 2 when ALLOC_S2_JOINT > 0, as Controller.step computes them), and the whole tick;
the two stages alone (the paper's algorithm, no joint rows) and the numpy reference allocation of the same algorithm
are timed on the same cases as the baseline.
"""
from __future__ import annotations

import time

import numpy as np

TICKS_PER_CONFIG = 20


def _stats(samples_ns) -> dict:
    a = np.asarray(samples_ns, dtype=float) / 1000.0
    return {"p50": round(float(np.percentile(a, 50)), 2), "p99": round(float(np.percentile(a, 99)), 2),
            "max": round(float(a.max()), 2)}


def _flight_cases(desc, rng, n_configs):
    """(q, body attitude rpy) per configuration."""
    cases = []
    for _ in range(n_configs):
        q = rng.uniform(-1.2, 1.2, desc.n_joints)
        cases.append((q, rng.uniform(-0.2, 0.2, 3)))
    return cases


def bench_control(args) -> dict:
    from flightstack.control import pose_control as pc
    from flightstack.control.controller import Controller, Targets
    from flightstack.control.joint_load import tick_joint_rows
    from flightstack.control.reference import ReferenceAllocator
    from flightstack.control.two_stage import (
        BRANCH_SINGULARITY,
        BRANCH_SR_INVERSE,
        CFG_S2_JOINT,
        CFG_SING_ENABLE,
        CFG_SR_ENABLE,
        INFO_BRANCH,
        INFO_RESIDUAL_REFINED,
        INFO_SATURATED,
        N_INFO,
        N_SING,
        allocate,
    )
    from flightstack.parameters import ParameterRegistry
    from params.frames import rot_from_rpy
    from params.robot_description import load_description

    ticks = max(int(getattr(args, "ticks", 10000) or 10000), 10000)
    seed = int(getattr(args, "seed", 0) or 0)
    desc = load_description(getattr(args, "robot", None))
    registry = ParameterRegistry()
    ctl = Controller(desc, registry)
    rng = np.random.default_rng(seed)
    n = desc.n_links
    n_configs = ticks // TICKS_PER_CONFIG + 1
    cases = _flight_cases(desc, rng, n_configs)

    # warm-up: compile (or load from the cache) the kernels of both methods
    for method in (1, 0):
        registry.set("CTRL_METHOD", method)
        for q, rpy in cases[:3]:
            ctl.update_model(q, np.zeros(n), np.zeros(n))
            st = ctl.cog_state(np.zeros(3), np.zeros(3), rot_from_rpy(*rpy), np.zeros(3))
            ctl.step(st, Targets.hold(st.position), 0.01, integrate=False)

    model_ns, pose_ns, alloc_ns, tick_ns, iters, plain_ns, rows_ns = [], [], [], [], [], [], []
    plain_cfg = ctl.cfg.copy()
    plain_cfg[CFG_SING_ENABLE] = 0.0
    plain_cfg[CFG_SR_ENABLE] = 0.0
    plain_sing = np.zeros(N_SING)
    lam2, phi2, theta2, lam_tr2, theta_tr2 = (np.zeros(n) for _ in range(5))
    info2 = np.zeros(N_INFO)
    residual_max = 0.0
    unsaturated = sr_ticks = sing_ticks = 0
    done = 0
    ref_cases = []
    zero3 = np.zeros(3)
    for q, rpy in cases:
        phi_m, theta_m = np.zeros(n), np.zeros(n)
        for k in range(TICKS_PER_CONFIG):
            if done >= ticks:
                break
            offset = 0.05 * rng.normal(size=3)
            q_meas = q + 0.002 * rng.normal(size=q.shape)   # joints creep, as measured servo angles do
            v_root, w_root, R_root = 0.1 * rng.normal(size=3), 0.05 * rng.normal(size=3), rot_from_rpy(*rpy)
            R_target = rot_from_rpy(0.0, 0.0, 0.05 * np.sin(k))
            t0 = time.perf_counter_ns()
            ctl.update_model(q_meas, phi_m, theta_m)
            st = ctl.cog_state(zero3, v_root, R_root, w_root)
            t1 = time.perf_counter_ns()
            m = ctl.model
            a = m.arrays
            tg = Targets(st.position + offset, zero3, R_target, zero3)
            w_des, w_tr, err = np.zeros(6), np.zeros(6), np.zeros(6)
            lam, phi, theta, lam_tr, theta_tr = (np.zeros(n) for _ in range(5))
            info = np.zeros(N_INFO)
            pc.pose_control(ctl.gains, m.mass, m.inertia, desc.gravity, st.position, st.velocity, st.R, st.omega,
                            tg.position, tg.velocity, tg.R, tg.omega, ctl.f_ex_world, ctl.tau_ff, ctl.int_pos,
                            ctl.int_att, 0.01, False, w_des, w_tr, err)
            t2 = time.perf_counter_ns()
            # the flown allocation: the joint rows are per-tick work of the default stage 2 (Controller.step)
            rows = tick_joint_rows(m, ctl.cfg, CFG_S2_JOINT)
            t2r = time.perf_counter_ns()
            allocate(0, w_des, w_tr, ctl.f_ex_cog, m.cog_root, m.link_R_root, m.link_o_root, m.s_fixed,
                     a.total_mass, a.gimbal, m.R_des, phi_m, theta_m, ctl.f_in, ctl.cfg, ctl.roll_lo, ctl.roll_hi,
                     ctl.pitch_lo, ctl.pitch_hi, ctl.sing_state, lam, phi, theta, lam_tr, theta_tr, info, rows)
            t3 = time.perf_counter_ns()
            rows_ns.append(t2r - t2)
            # the same tick with only the two stages (Alg. 1 and singularity avoidance off), for issue-3's figure
            allocate(0, w_des, w_tr, ctl.f_ex_cog, m.cog_root, m.link_R_root, m.link_o_root, m.s_fixed,
                     a.total_mass, a.gimbal, m.R_des, phi_m, theta_m, ctl.f_in, plain_cfg, ctl.roll_lo, ctl.roll_hi,
                     ctl.pitch_lo, ctl.pitch_hi, plain_sing, lam2, phi2, theta2, lam_tr2, theta_tr2, info2)
            t4 = time.perf_counter_ns()
            plain_ns.append(t4 - t3)
            iters.append(info2[0])
            model_ns.append(t1 - t0)
            pose_ns.append(t2 - t1)
            alloc_ns.append(t3 - t2)
            tick_ns.append(t3 - t0)
            if info[INFO_SATURATED] == 0:
                unsaturated += 1
                residual_max = max(residual_max, float(info[INFO_RESIDUAL_REFINED]))
            sr_ticks += int(info[INFO_BRANCH]) & BRANCH_SR_INVERSE != 0
            sing_ticks += int(info[INFO_BRANCH]) & BRANCH_SINGULARITY != 0
            if len(ref_cases) < 1000 and k > 0:
                ref_cases.append((q_meas.copy(), rpy, w_des.copy(), w_tr.copy(), phi_m.copy(), theta_m.copy()))
            phi_m, theta_m = phi, theta   # the servos follow the command by the next tick
            done += 1
        if done >= ticks:
            break

    ref_ns = []
    for q, rpy, w_des, w_tr, phi_m, theta_m in ref_cases:
        ctl.update_model(q, phi_m, theta_m)
        ref = ReferenceAllocator(ctl.model)
        t0 = time.perf_counter_ns()
        ref.two_stage(w_des, w_tr, phi_m, theta_m, tol=ctl.tol, iter_max=ctl.iter_max)
        ref_ns.append(time.perf_counter_ns() - t0)

    it = np.asarray(iters)
    alloc = _stats(plain_ns)
    reference = _stats(ref_ns)
    return {
        "ticks": done,
        "model_update_us": _stats(model_ns),
        "pose_control_us": _stats(pose_ns),
        "allocation_us": alloc,
        "allocation_with_strategies_us": _stats(alloc_ns),
        "joint_rows_us": _stats(rows_ns),
        "joint_aware_stage2": bool(ctl.cfg[CFG_S2_JOINT] > 0.0 and n >= 2),
        "tick_us": _stats(tick_ns),
        "reference_allocation_us": reference,
        "speedup_vs_reference": round(reference["p50"] / alloc["p50"], 2),
        "iterations": {"mean": round(float(it.mean()), 3), "p95": float(np.percentile(it, 95)), "max": int(it.max()),
                       "within_3": round(float(np.mean(it <= 3)), 4)},
        "residual_max": residual_max,
        "unsaturated_ticks": unsaturated,
        "sr_inverse_ticks": sr_ticks,
        "singularity_avoidance_ticks": sing_ticks,
        "seed": seed,
    }
