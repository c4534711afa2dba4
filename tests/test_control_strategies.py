"""Sec. 3.5-3.6: large thrust force avoidance (Alg. 1), singularity avoidance, external and internal wrenches."""
import numpy as np

from flightstack.control import two_stage as ts
from flightstack.control.controller import Controller, Targets, allocation_config
from flightstack.control.external import ExternalWrench, internal_forces_from
from flightstack.model import jacobians as jac
from flightstack.model.robot_model import RobotModel
from flightstack.parameters import ParameterRegistry
from params.robot_description import load_description

from .test_control_allocation import achieved, run

QUAD = load_description()


def pose_model(name, phi=None):
    p = QUAD.pose(name)
    m = RobotModel(QUAD).update(p.q, np.zeros(4) if phi is None else phi, np.zeros(4))
    m.set_pose_attitude(p.body_rpy)
    return m


def default_cfg(**overrides):
    reg = ParameterRegistry()
    for k, v in overrides.items():
        reg.set(k, v)
    return allocation_config(reg, QUAD, 0.01)


def hover(m):
    return np.array([0, 0, m.mass * QUAD.gravity, 0, 0, 0.0])


def test_sr_inverse_bounds_the_thrust_gap_with_bounded_wrench_error():
    """Alg. 1 on a low-controllability case: the vertical square asked for an out-of-plane D-term force."""
    m = pose_model("vertical")
    w_tr = hover(m)
    w_des = w_tr + np.array([0.0, 6.0, 0.0, 0.3, 0.0, 0.2])   # lateral push out of the robot's plane
    # Alg. 1 on the paper's stage 2 (ALLOC_S2_GAIN=0): the bounded stage 2 (its default) withholds most of this
    # out-of-plane push itself and keeps the gap below 1.5 N (test_control_stage2_bound)
    cfg_off = default_cfg(ALLOC_SR_ENABLE=0, SING_ENABLE=0, ALLOC_S2_GAIN=0)
    cfg_on = default_cfg(ALLOC_SR_ENABLE=1, SING_ENABLE=0, ALLOC_S2_GAIN=0)
    lam0, phi0, th0, lam_tr0, _, info0 = run(ts.METHOD_PROPOSED, m, w_des, w_tr, cfg=cfg_off)
    assert np.max(np.abs(lam0 - lam_tr0)) > 1.5            # the plain refined allocation needs a big thrust change
    lam, phi, th, lam_tr, _, info = run(ts.METHOD_PROPOSED, m, w_des, w_tr, cfg=cfg_on)
    assert int(info[ts.INFO_BRANCH]) & ts.BRANCH_SR_INVERSE
    # Alg. 1 gives the wrench priority: the gap may pass Delta-lambda but never 2 Delta-lambda (the lab's exit)
    assert np.max(np.abs(lam - lam_tr)) <= 2 * 1.5 + 1e-9
    assert np.array_equal(phi, phi0)                        # Alg. 1 never touches the rolls
    err = np.linalg.norm(w_des - achieved(m, lam, phi, th))
    assert err <= np.linalg.norm(w_des - w_tr) + 1e-6       # bounded: never worse than dropping the D terms
    assert err < 0.1 * np.linalg.norm(w_des - w_tr)         # and it realises most of them (0.18 of 6.0 N)
    assert info[ts.INFO_SR_EPS] > 0


def test_sr_inverse_not_triggered_for_small_d_terms():
    m = pose_model("normal")
    w_tr = hover(m)
    w_des = w_tr + np.array([0.3, -0.2, 0.1, 0.01, 0.01, 0.0])
    *_, info = run(ts.METHOD_PROPOSED, m, w_des, w_tr, cfg=default_cfg(SING_ENABLE=0))
    assert not int(info[ts.INFO_BRANCH]) & ts.BRANCH_SR_INVERSE


def _settle(m, cfg, ticks, sing=None):
    """Run the proposed allocation tick after tick at hover; returns the per-tick rolls and infos."""
    sing = np.zeros(ts.N_SING) if sing is None else sing
    w = hover(m)
    phi_hist, infos = [], []
    phi, theta = np.zeros(4), np.zeros(4)
    for _ in range(ticks):
        lam, phi, theta, _, _, info = run(ts.METHOD_PROPOSED, m, w, w, phi0=phi, theta0=theta, cfg=cfg, sing=sing)
        phi_hist.append(phi.copy())
        infos.append(info.copy())
    return np.array(phi_hist), infos, sing


def test_singularity_avoidance_lifts_rhombus_torque_controllability():
    m = pose_model("rhombus")
    cfg = default_cfg(ALLOC_SR_ENABLE=0)
    phis, infos, sing = _settle(m, cfg, 200)
    before = infos[0][ts.INFO_TAU_FIXED_TR]
    after = infos[-1][ts.INFO_TAU_FIXED]
    assert before < cfg[ts.CFG_SING_TAU_MIN]                # the rhombus is singular with its hover rolls
    assert after >= cfg[ts.CFG_SING_TAU_MIN]                 # eq 83 holds after avoidance
    assert after > 3 * before
    assert int(infos[-1][ts.INFO_BRANCH]) & ts.BRANCH_SINGULARITY
    # the command still realises the hover wrench exactly
    assert infos[-1][ts.INFO_RESIDUAL] < 1e-6


def test_singularity_avoidance_leaves_the_normal_form_alone():
    m = pose_model("normal")
    phis, infos, sing = _settle(m, default_cfg(ALLOC_SR_ENABLE=0), 30)
    assert all(not int(i[ts.INFO_BRANCH]) & ts.BRANCH_SINGULARITY for i in infos)
    assert sing[ts.SING_OFFSET] == 0.0


def test_roll_offset_ramps_in_and_out_without_jumps():
    cfg = default_cfg(ALLOC_SR_ENABLE=0)
    step = cfg[ts.CFG_SING_STEP]
    m = pose_model("rhombus")
    phis_in, infos, sing = _settle(m, cfg, 120)
    assert np.max(np.abs(np.diff(phis_in, axis=0))) < 4 * step + 1e-3   # bounded change per tick while ramping in
    offsets = [abs(i[ts.INFO_SING_OFFSET]) for i in infos]
    assert max(np.diff(offsets)) <= step + 1e-12 and offsets[-1] > 0
    # now the need disappears (bounds lowered): the offset ramps out at the same rate, after the hysteresis
    cfg_out = cfg.copy()
    cfg_out[ts.CFG_SING_TAU_MIN] = 0.0
    cfg_out[ts.CFG_SING_F_MIN] = 0.0
    phis_out, infos_out, sing = _settle(m, cfg_out, 120, sing=sing)
    offsets = [abs(i[ts.INFO_SING_OFFSET]) for i in infos_out]
    assert offsets[0] > 0 and offsets[-1] == 0.0
    assert max(np.abs(np.diff(offsets))) <= step + 1e-12
    assert np.max(np.abs(np.diff(np.vstack([phis_in[-1:], phis_out]), axis=0))) < 4 * step + 1e-3


def test_internal_forces_keep_net_wrench_and_load_the_joints():
    """Eqs 70-72: forces in the null space of [E; p x] leave the CoG wrench unchanged but change the joint torques."""
    p = QUAD.pose("grasp_open")
    m = RobotModel(QUAD).update(p.q, np.zeros(4), np.zeros(4))
    raw = np.zeros((4, 3))
    ee = m.end_effector_points_cog()
    squeeze = (ee[1] - ee[0]) / np.linalg.norm(ee[1] - ee[0])
    raw[0], raw[3] = 3.0 * squeeze, -3.0 * squeeze           # push the chain ends towards each other
    f_in_link = internal_forces_from(m, raw)
    f_in_cog = np.array([m.link_R[i] @ f_in_link[i] for i in range(4)])
    assert np.allclose(f_in_cog.sum(0), 0, atol=1e-12)                                        # eq 70
    assert np.allclose(sum(np.cross(m.rotor_p[i], f_in_cog[i]) for i in range(4)), 0, atol=1e-12)  # eq 71
    w = hover(m)
    base = run(ts.METHOD_PROPOSED, m, w, w)
    lam, phi, th, *_ , info = run(ts.METHOD_PROPOSED, m, w, w, f_in=f_in_link)
    assert np.linalg.norm(achieved(m, lam, phi, th) - w) < 1e-6           # net wrench unchanged
    m0 = RobotModel(QUAD).update(p.q, base[1], base[2])
    m1 = RobotModel(QUAD).update(p.q, phi, th)
    tau0 = jac.static_joint_torques(m0, base[0])
    tau1 = jac.static_joint_torques(m1, lam)
    assert np.max(np.abs(tau1 - tau0)) > 0.1                               # eq 72: the joints feel it


def test_external_force_at_end_effector_is_compensated():
    """Convention (flightstack/control/external.py): the force the environment exerts on the robot; the allocated
    net wrench equals the PID wrench plus f_ff = m g - f_ex and tau_ff = -(p_ex x f_ex)."""
    desc = QUAD
    reg = ParameterRegistry()
    reg.set("ALLOC_SR_ENABLE", 0)
    reg.set("SING_ENABLE", 0)
    ctl = Controller(desc, reg)
    p = desc.pose("normal")
    ctl.update_model(p.q, np.zeros(4), np.zeros(4))
    st = ctl.cog_state(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3))
    tg = Targets(st.position.copy(), np.zeros(3), st.R.copy(), np.zeros(3))
    free = ctl.step(st, tg, 0.01, integrate=False)
    tail = desc.end_effectors[1]
    f_ex = np.array([4.5, 0.0, -3.5])                    # e.g. a contact reaction and a downward drag
    ctl.set_external_wrenches([ExternalWrench(tail.link, tail.position, tuple(f_ex))])
    ctl.update_model(p.q, free.phi, free.theta)
    st = ctl.cog_state(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3))
    out = ctl.step(st, tg, 0.01, integrate=False)
    p_ex = ctl.model.point_cog(tail.link, tail.position)
    expected = free.w_des + np.r_[-f_ex, -np.cross(p_ex, f_ex)]
    assert np.allclose(out.w_des, expected, atol=1e-9)   # eqs 25 and 29 (the hover model barely moves the CoG)
    m = RobotModel(desc).update(p.q, out.phi, out.theta)
    realised = m.wrench(out.thrust)
    # the rotors push against the environment: net force = m g - f_ex, and the torque cancels p_ex x f_ex at the
    # CoG of the commanded gimbal angles (the d p_ex/d(phi, theta) terms of sec. 3.5.1)
    p_ex_new = m.point_cog(tail.link, tail.position)
    assert np.allclose(realised[:3], [0, 0, m.mass * desc.gravity] - f_ex, atol=1e-6)
    assert np.allclose(realised[3:] + np.cross(p_ex_new, f_ex), free.w_des[3:], atol=1e-6)
    assert out.residual < 1e-6
