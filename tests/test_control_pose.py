"""Pose control (eqs 23-29, 40-44) on closed-form cases."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from flightstack.control import pose_control as pc
from flightstack.control.controller import Controller, Targets, pose_gains
from flightstack.parameters import ParameterRegistry
from params.frames import rot_from_rpy
from params.robot_description import load_description

GAINS = pose_gains(ParameterRegistry())
I = np.diag([0.27, 0.27, 0.52])


def _run(r=np.zeros(3), v=np.zeros(3), R=np.eye(3), w=np.zeros(3), r_des=np.zeros(3), v_des=np.zeros(3),
         R_des=np.eye(3), w_des=np.zeros(3), f_ex=np.zeros(3), tau_ff=np.zeros(3), gains=GAINS, integrate=False,
         int_pos=None, int_att=None, dt=0.01, mass=7.6):
    int_pos = np.zeros(3) if int_pos is None else int_pos
    int_att = np.zeros(3) if int_att is None else int_att
    wd, wt, e = np.zeros(6), np.zeros(6), np.zeros(6)
    pc.pose_control(gains, mass, I, 9.80665, r, v, R, w, r_des, v_des, R_des, w_des, f_ex, tau_ff, int_pos, int_att,
                    dt, integrate, wd, wt, e)
    return wd, wt, e


@settings(max_examples=30, deadline=None)
@given(st.floats(-3.0, 3.0))
def test_so3_error_closed_form_yaw(a):
    e = pc.attitude_error(np.eye(3), rot_from_rpy(0, 0, a))
    assert np.allclose(e, [0, 0, np.sin(a)], atol=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-1.5, 1.5))
def test_so3_error_small_angle_and_antisymmetry(r, p, y):
    R = rot_from_rpy(r, p, y)
    d = np.array([1e-4, -2e-4, 3e-4])
    Rd = R @ rot_from_rpy(*d)
    assert np.allclose(pc.attitude_error(R, Rd), d, atol=1e-7)       # first order: body-frame rotation vector
    assert np.allclose(pc.attitude_error(Rd, R), -pc.attitude_error(R, Rd), atol=1e-12)


def test_hover_at_target_is_pure_gravity_feedforward():
    R = rot_from_rpy(0.1, -0.05, 0.7)
    wd, wt, e = _run(R=R, R_des=R)
    assert np.allclose(wd, wt)
    assert np.allclose(wd[:3], R.T @ [0, 0, 7.6 * 9.80665])   # eq 25 f_ff rotated into {CoG}
    assert np.allclose(wd[3:], 0) and np.allclose(e, 0)


def test_velocity_error_only_changes_full_wrench():
    wd, wt, _ = _run(v=np.array([0.1, -0.2, 0.05]))
    assert np.allclose(wt[:3], [0, 0, 7.6 * 9.80665])
    assert np.allclose(wd[:3] - wt[:3], 7.6 * np.array([4.0, 4.0, 2.8]) * np.array([-0.1, 0.2, -0.05]))


def test_rate_error_and_gyroscopic_term_only_in_full_wrench():
    w = np.array([0.3, -0.1, 0.2])
    wd, wt, _ = _run(w=w)
    assert np.allclose(wt[3:], 0)
    assert np.allclose(wd[3:], I @ (5.0 * -w) + np.cross(w, I @ w))   # eq 42


def test_position_error_p_term_and_external_force_feedforward():
    f_ex = np.array([1.0, 0.0, -3.0])                                  # e.g. a push and a hanging weight
    wd, wt, e = _run(r_des=np.array([0.1, 0, 0]), f_ex=f_ex)
    assert np.allclose(wt[:3], 7.6 * np.array([3.6 * 0.1, 0, 0]) + np.array([0, 0, 7.6 * 9.80665]) - f_ex)


def test_integrator_clamped_and_frozen_when_not_integrating():
    ip = np.zeros(3)
    for _ in range(100000):
        _run(r_des=np.array([0.5, 0, 0.5]), integrate=True, int_pos=ip, dt=0.01)
    assert ip[0] * GAINS[pc.KI_POS] == pytest.approx(GAINS[pc.I_MAX_POS])
    assert ip[2] * GAINS[pc.KI_POS + 2] == pytest.approx(GAINS[pc.I_MAX_POS + 1])
    before = ip.copy()
    _run(r_des=np.array([0.5, 0, 0.5]), integrate=False, int_pos=ip)
    assert np.array_equal(ip, before)


def test_controller_hover_tick_end_to_end():
    desc = load_description()
    reg = ParameterRegistry()
    ctl = Controller(desc, reg)
    p = desc.pose("normal")
    ctl.update_model(p.q, np.zeros(4), np.zeros(4), p.body_rpy)
    st = ctl.cog_state(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3))
    out = ctl.step(st, Targets(st.position.copy(), np.zeros(3), st.R.copy(), np.zeros(3)), 0.01, integrate=False)
    assert out.thrust.sum() == pytest.approx(7.6 * 9.80665, rel=1e-9)
    assert out.residual < 1e-6 and not out.saturated
    # a gain change through the registry reaches the next tick
    reg.set("POS_KP_X", 1.0)
    out2 = ctl.step(st, Targets(st.position + [0.1, 0, 0], np.zeros(3), st.R.copy(), np.zeros(3)), 0.01, False)
    assert out2.w_tr[:3] @ (st.R.T @ [1, 0, 0]) == pytest.approx(7.6 * 1.0 * 0.1, rel=1e-6)


def test_cog_velocity_includes_the_joint_motion():
    """While transforming the CoG moves inside the root frame: v_CoG = v_root + R (omega x c + dc/dq q_dot)."""
    desc = load_description()
    ctl = Controller(desc, ParameterRegistry())
    q = np.array(desc.pose("normal").q)
    qd = np.array([0.0, -0.31, 0.0, 0.2, 0.1, 0.0])
    R = rot_from_rpy(0.1, 0.0, 0.5)
    ctl.update_model(q, np.zeros(4), np.zeros(4))
    c0 = R @ ctl.model.cog_root
    still = ctl.cog_state(np.zeros(3), np.zeros(3), R, np.zeros(3))
    moving = ctl.cog_state(np.zeros(3), np.zeros(3), R, np.zeros(3), (qd, np.zeros(4), np.zeros(4)))
    h = 1e-6
    ctl2 = Controller(desc, ParameterRegistry())
    ctl2.update_model(q + h * qd, np.zeros(4), np.zeros(4))
    fd = (R @ ctl2.model.cog_root - c0) / h
    assert np.allclose(still.velocity, 0.0)
    assert np.linalg.norm(fd) > 0.02
    assert np.allclose(moving.velocity, fd, atol=2e-3 * np.linalg.norm(fd) + 1e-6)
    # the snapshot itself is untouched by the rate evaluation
    assert np.allclose(R @ ctl.model.cog_root, c0)
