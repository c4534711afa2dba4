"""`dragon bench control`: cost of the control tick's math over random feasible configurations and targets.

Flight-like sequences: each random joint configuration is flown for a few consecutive ticks with targets that drift
around it, so every allocation starts from the previous tick's command as it does in the loop. After a warm-up that
compiles (or loads) the numba kernels, every stage is timed separately: the model update from measured joints,
pose control, the allocation (both stages), and the whole tick; the numpy reference allocation of the same
algorithm is timed on the same cases as the baseline.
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
    from flightstack.control.two_stage import N_INFO, allocate
    from flightstack.control.reference import ReferenceAllocator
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

    model_ns, pose_ns, alloc_ns, tick_ns, iters = [], [], [], [], []
    residual_max = 0.0
    unsaturated = 0
    done = 0
    ref_cases = []
    for q, rpy in cases:
        phi_m, theta_m = np.zeros(n), np.zeros(n)
        for k in range(TICKS_PER_CONFIG):
            if done >= ticks:
                break
            offset = 0.05 * rng.normal(size=3)
            q_meas = q + 0.002 * rng.normal(size=q.shape)   # joints creep, as measured servo angles do
            t0 = time.perf_counter_ns()
            ctl.update_model(q_meas, phi_m, theta_m)
            st = ctl.cog_state(np.zeros(3), 0.1 * rng.normal(size=3), rot_from_rpy(*rpy), 0.05 * rng.normal(size=3))
            t1 = time.perf_counter_ns()
            m = ctl.model
            a = m.arrays
            tg = Targets(st.position + offset, np.zeros(3), rot_from_rpy(0.0, 0.0, 0.05 * np.sin(k)), np.zeros(3))
            w_des, w_tr, err = np.zeros(6), np.zeros(6), np.zeros(6)
            lam, phi, theta, lam_tr, theta_tr = (np.zeros(n) for _ in range(5))
            info = np.zeros(N_INFO)
            pc.pose_control(ctl.gains, m.mass, m.inertia, desc.gravity, st.position, st.velocity, st.R, st.omega,
                            tg.position, tg.velocity, tg.R, tg.omega, ctl.f_ex_world, ctl.tau_ff, ctl.int_pos,
                            ctl.int_att, 0.01, False, w_des, w_tr, err)
            t2 = time.perf_counter_ns()
            allocate(0, w_des, w_tr, m.link_R_root, m.link_o_root, m.s_fixed, a.total_mass, a.gimbal, m.R_des,
                     phi_m, theta_m, ctl.f_in, ctl.tol, ctl.iter_max, desc.rotor.thrust_min, desc.rotor.thrust_max,
                     ctl.roll_lo, ctl.roll_hi, ctl.pitch_lo, ctl.pitch_hi, lam, phi, theta, lam_tr, theta_tr, info)
            t3 = time.perf_counter_ns()
            model_ns.append(t1 - t0)
            pose_ns.append(t2 - t1)
            alloc_ns.append(t3 - t2)
            tick_ns.append(t3 - t0)
            iters.append(info[0])
            if info[3] == 0:
                unsaturated += 1
                residual_max = max(residual_max, float(info[2]))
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
    alloc = _stats(alloc_ns)
    reference = _stats(ref_ns)
    return {
        "ticks": done,
        "model_update_us": _stats(model_ns),
        "pose_control_us": _stats(pose_ns),
        "allocation_us": alloc,
        "tick_us": _stats(tick_ns),
        "reference_allocation_us": reference,
        "speedup_vs_reference": round(reference["p50"] / alloc["p50"], 2),
        "iterations": {"mean": round(float(it.mean()), 3), "p95": float(np.percentile(it, 95)), "max": int(it.max()),
                       "within_3": round(float(np.mean(it <= 3)), 4)},
        "residual_max": residual_max,
        "unsaturated_ticks": unsaturated,
        "seed": seed,
    }
