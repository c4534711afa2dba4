"""The controller's tick kernel (flightstack.control.tick_kernel, issue 11 item 4) against the numpy forms it
replaced, bit for bit: numpy's 3 x 3 matrix-vector product, np.clip, the torque observer's update
(TorqueObserver.update), the observer's clamp, and the whole chain observer -> pose control -> allocation -> the
degraded / thrust-capped decision of the previous Controller.step, over random hover-like ticks of every robot."""
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from flightstack.control import pose_control as pc, tick_kernel as tk, two_stage as ts
from flightstack.control.controller import allocation_config, pose_gains
from flightstack.control.joint_load import tick_joint_rows
from flightstack.control.torque_observer import TorqueObserver
from flightstack.model.robot_model import RobotModel
from flightstack.parameters import ParameterRegistry
from params.frames import rot_from_rpy
from params.robot_description import load_description

ROBOTS = sorted(str(p) for p in (Path(__file__).resolve().parents[1] / "params" / "robots").glob("*.yaml"))
_f = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False)


def _same(a, b) -> bool:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return a.shape == b.shape and np.array_equal(a.view(np.uint64), b.view(np.uint64))


@settings(max_examples=500, deadline=None)
@given(arrays(np.float64, (3, 3), elements=_f), arrays(np.float64, 3, elements=_f))
def test_blas_mv3_is_numpy_matmul_bit_for_bit(A, w):
    out = np.empty(3)
    tk.blas_mv3(A, w, out)
    assert _same(out, A @ w)


def test_blas_mv3_on_model_inertias():
    rng = np.random.default_rng(0)
    for path in ROBOTS:
        m = RobotModel(load_description(path))
        for _ in range(300):
            m.update(rng.uniform(-1.5, 1.5, m.q.size), rng.uniform(-1, 1, m.n), rng.uniform(-1, 1, m.n),
                     rot_from_rpy(*rng.uniform(-0.5, 0.5, 3)))
            w = rng.normal(0, 2, 3)
            out = np.empty(3)
            tk.blas_mv3(m.inertia, w, out)
            assert _same(out, m.inertia @ w)


@settings(max_examples=300, deadline=None)
@given(st.floats(allow_nan=True), st.floats(0.0, 1e6))
def test_np_clip_is_numpy_clip(x, lim):
    assert _same(tk.np_clip(x, -lim, lim), np.clip(np.array([x]), np.array([-lim]), np.array([lim]))[0])


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.booleans())
def test_observer_update_is_torque_observer_update_bit_for_bit(seed, with_h):
    """A run of steps from the unanchored start, the clamp active on some (small limits), h on or off."""
    rng = np.random.default_rng(seed)
    ref = TorqueObserver()
    tau_hat, p, l0 = np.zeros(3), np.zeros(3), np.zeros(3)
    anchored = False
    I = rng.normal(0, 0.3, (3, 3))
    I = I @ I.T + np.diag(rng.uniform(0.05, 1.0, 3))
    for _ in range(40):
        omega, tau_cmd = rng.normal(0, 1, 3), rng.normal(0, 2, 3)
        limit = rng.uniform(0.0, 2.0, 3) if rng.random() < 0.5 else np.full(3, 1e3)
        h = rng.normal(0, 0.2, 3) if with_h else None
        dt, gain = float(rng.uniform(1e-3, 0.02)), float(rng.uniform(0.1, 5.0))
        ref.update(I, omega, tau_cmd, dt, gain, limit, h)
        tk.observer_update(I, omega, tau_cmd, dt, gain, limit, np.zeros(3) if h is None else h, h is not None,
                           anchored, tau_hat, p, l0)
        anchored = True
        assert _same(tau_hat, ref.tau_hat) and _same(p, ref._p) and _same(l0, ref._l0)


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, 6, elements=st.floats(-1.0, 1.0)), arrays(np.float64, 6, elements=st.floats(-1.0, 1.0)),
       st.sampled_from([0, 1, 2, 3]))
def test_joints_moved_is_the_python_rule(q, q0, nan_at):
    if nan_at < 3:
        q = q.copy()
        q[nan_at] = math.nan
    change = [abs(a - b) for a, b in zip(q.tolist(), q0.tolist())]
    moved = not (max(change) < 0.02 and sum(change) == sum(change))   # the previous _rescale_attitude_gains test
    assert tk.joints_moved(q, q0, 0.02) == moved
    assert not tk.joints_moved(np.zeros(0), np.zeros(0), 0.02)


def reference_tick(obs, k_obs, obs_cog_max, tau_cmd, tau_ext, delta, h, gains, m, gravity, state, targets, f_ff,
                   tau_ff, int_pos, int_att, dt, integrate, method, f_ex_cog, phi_guess, theta_guess, f_in, cfg,
                   lims, sing, module_cap, out, joint_rows, tau_s2=None):
    """The previous Controller.step from the observer's update to the post-allocation decision (numpy)."""
    r, v, R, omega = state
    r_des, v_des, R_des, omega_des = targets
    w_des, w_tr, err, lam, phi, theta, lam_tr, theta_tr, info = out
    if obs is not None:
        limit = gains[pc.I_MAX_ATT] * np.diag(m.inertia)
        cog_torque = obs_cog_max * m.mass * gravity
        limit[0], limit[1] = max(limit[0], cog_torque), max(limit[1], cog_torque)
        obs.update(m.inertia, omega, tau_cmd - tau_ext + delta, float(dt), k_obs, limit, h)
        tau_ff = tau_ff - obs.tau_hat - delta
    pc.pose_control(gains, m.mass, m.inertia, gravity, r, v, R, omega, r_des, v_des, R_des, omega_des, f_ff, tau_ff,
                    int_pos, int_att, float(dt), bool(integrate), w_des, w_tr, err)
    if tau_s2 is not None:     # ATT_JOINT_FF_S2: the joint reaction out of w_tr again, stage 2 realises it
        w_tr[3:] = w_tr[3:] - tau_s2
    tau_cmd[:] = w_des[3:]
    a = m.arrays
    ts.allocate(method, w_des, w_tr, f_ex_cog, m.cog_root, m.link_R_root, m.link_o_root, m.s_fixed, a.total_mass,
                a.gimbal, m.R_des, phi_guess, theta_guess, f_in, cfg, *lims, sing, lam, phi, theta, lam_tr, theta_tr,
                info, joint_rows)
    if min(module_cap.tolist(), default=math.inf) < cfg[ts.CFG_THRUST_MAX]:
        return 1
    if info[ts.INFO_SATURATED] > 0.5 and float(lam.max()) >= cfg[ts.CFG_THRUST_MAX] - 1e-9:
        return 2
    return 0


@pytest.mark.parametrize("path", ROBOTS)
@pytest.mark.parametrize("method", [ts.METHOD_PROPOSED, ts.METHOD_CONVENTIONAL])
def test_control_tick_is_the_previous_step_chain_bit_for_bit(path, method):
    desc = load_description(path)
    reg = ParameterRegistry()
    gains, n = pose_gains(reg), desc.n_links
    rng = np.random.default_rng(len(path) * 7 + method)
    m = RobotModel(desc)
    lims = (np.array([l.gimbal.roll_limit[0] for l in desc.links]), np.array([l.gimbal.roll_limit[1] for l in desc.links]),
            np.array([l.gimbal.pitch_limit[0] for l in desc.links]), np.array([l.gimbal.pitch_limit[1] for l in desc.links]))
    posts = set()
    for episode in range(12):
        cfg = allocation_config(reg, desc, 0.01)
        if episode % 3 == 2:       # a low thrust bound: saturation, the thrust-capped decision
            cfg[ts.CFG_THRUST_MAX] = 0.3 * cfg[ts.CFG_THRUST_MAX]
        module_cap = np.full(n, cfg[ts.CFG_THRUST_MAX])
        if episode % 4 == 3:       # a degraded module
            module_cap[rng.integers(n)] *= 0.5
        # stage 2's joint-load-aware increment (ALLOC_S2_JOINT, s2joint) on in half the episodes, off in the others
        cfg[ts.CFG_S2_JOINT] = 100.0 if episode % 2 == 1 else 0.0
        m.update(rng.uniform(-1.2, 1.2, desc.n_joints), rng.uniform(-0.3, 0.3, n), rng.uniform(-0.3, 0.3, n),
                 rot_from_rpy(*rng.uniform(-0.3, 0.3, 3)))
        ref_obs, obs = TorqueObserver(), TorqueObserver()
        use_obs = episode % 5 != 4
        ref_state = {k: np.zeros(3) for k in ("tau_cmd", "int_pos", "int_att")}
        state_k = {k: np.zeros(3) for k in ("tau_cmd", "int_pos", "int_att")}
        ref_sing, sing = np.zeros(ts.N_SING), np.zeros(ts.N_SING)
        phi_g, theta_g = np.zeros(n), np.zeros(n)
        ref_phi_g, ref_theta_g = np.zeros(n), np.zeros(n)
        for _ in range(15):
            st_ = (rng.normal(0, 0.1, 3), rng.normal(0, 0.2, 3), rot_from_rpy(*rng.normal(0, 0.1, 3)),
                   rng.normal(0, 0.3, 3))
            tg = (rng.normal(0, 0.1, 3), np.zeros(3), rot_from_rpy(0, 0, rng.normal(0, 0.2)), np.zeros(3))
            f_ff, tau_ff, tau_ext = rng.normal(0, 0.5, 3), rng.normal(0, 0.2, 3), rng.normal(0, 0.2, 3)
            delta = rng.normal(0, 0.1, 3) if rng.random() < 0.5 else np.zeros(3)
            h = rng.normal(0, 0.05, 3) if rng.random() < 0.3 else None
            f_in = rng.normal(0, 0.3, (n, 3)) if rng.random() < 0.2 else np.zeros((n, 3))
            f_ex_cog = rng.normal(0, 0.5, 3)
            integrate = bool(rng.random() < 0.8)
            tau_s2 = rng.normal(0, 0.1, 3) if h is not None and rng.random() < 0.7 else None
            k_obs, cog_max = float(rng.uniform(0.5, 3.0)), float(rng.uniform(0.0, 0.05))
            ref_out = [np.zeros(6), np.zeros(6), np.zeros(6)] + [np.zeros(n) for _ in range(5)] + [np.zeros(ts.N_INFO)]
            out = [np.zeros(6), np.zeros(6), np.zeros(6)] + [np.zeros(n) for _ in range(5)] + [np.zeros(ts.N_INFO)]
            ref_post = reference_tick(ref_obs if use_obs else None, k_obs, cog_max, ref_state["tau_cmd"], tau_ext,
                                      delta, h, gains, m, desc.gravity, st_, tg, f_ff, tau_ff, ref_state["int_pos"],
                                      ref_state["int_att"], 0.01, integrate, method, f_ex_cog, ref_phi_g,
                                      ref_theta_g, f_in, cfg, lims, ref_sing, module_cap, ref_out,
                                      tick_joint_rows(m, cfg, ts.CFG_S2_JOINT), tau_s2)
            a = m.arrays
            joint_rows = tick_joint_rows(m, cfg, ts.CFG_S2_JOINT)
            post = tk.control_tick(
                tk.OBS_UPDATE if use_obs else tk.OBS_NONE, k_obs, cog_max * m.mass * desc.gravity,
                state_k["tau_cmd"], tau_ext, delta, np.zeros(3) if h is None else h, h is not None, obs.anchored,
                obs.tau_hat, obs._p, obs._l0, gains, m.mass, m.inertia, desc.gravity, *st_, *tg, f_ff, tau_ff,
                state_k["int_pos"], state_k["int_att"], 0.01, integrate, *out[:3], method, f_ex_cog, m.cog_root,
                m.link_R_root, m.link_o_root, m.s_fixed, a.total_mass, a.gimbal, m.R_des, phi_g, theta_g, f_in, cfg,
                *lims, sing, module_cap, *out[3:], joint_rows, np.zeros(3) if tau_s2 is None else tau_s2,
                tau_s2 is not None)
            obs.anchored = obs.anchored or use_obs
            assert post == ref_post
            posts.add(post)
            for x, y in zip(out, ref_out):
                assert _same(x, y)
            for k in ref_state:
                assert _same(state_k[k], ref_state[k])
            assert _same(sing, ref_sing)
            assert _same(obs.tau_hat, ref_obs.tau_hat) and _same(obs._p, ref_obs._p)
            ref_phi_g, ref_theta_g, phi_g, theta_g = ref_out[4], ref_out[5], out[4], out[5]
    assert posts == {0, 1, 2}      # the nominal, the degraded and the thrust-capped decision all met
