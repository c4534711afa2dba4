"""Appendix E feedback (eqs 169-172), the contact wrench (eq 177), the approach from the plate pose and the
MANIP_* configuration: hand-computed cases, closed forms and refusals."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from flightstack.control.external import external_feedforward
from flightstack.manipulation import feedback as fb
from flightstack.manipulation.approach import PlateGeometry, edge_distance, plan_approach
from flightstack.manipulation.config import ManipulationConfig
from flightstack.model.robot_model import RobotModel
from flightstack.parameters import ParameterRegistry
from params.robot_description import load_description

QUAD = load_description()
CFG = ManipulationConfig.from_registry(ParameterRegistry(), QUAD)


def test_config_defaults_are_table_2_and_the_description():
    assert (CFG.e_r_max, CFG.e_psi_max, CFG.k_psi, CFG.w1, CFG.w2) == (0.32, 0.5, 1.0, 0.001, 1.0)
    assert CFG.f_fric == 3.5 and CFG.f_eta == 0.0                # sec. 5.3
    assert CFG.joint_v_max == 0.31 and CFG.tau_max == 7.0 and CFG.thrust_max == 30.0   # Table 1
    assert CFG.joint_lower.shape == (QUAD.n_joints,) and np.all(CFG.joint_lower == -1.58)
    assert CFG.dt == pytest.approx(1.0 / CFG.rate_hz)


def test_config_follows_the_registry():
    reg = ParameterRegistry()
    reg.set("MANIP_K_PSI", 2.5)
    reg.set("MANIP_F_ETA", 5.0)
    c = ManipulationConfig.from_registry(reg, QUAD)
    assert c.k_psi == 2.5 and c.f_eta == 5.0


def test_config_refuses_bad_values():
    import dataclasses
    with pytest.raises(ValueError, match="rate_hz"):
        dataclasses.replace(CFG, rate_hz=0.0)
    with pytest.raises(ValueError, match="thrust range"):
        dataclasses.replace(CFG, thrust_min=40.0)
    with pytest.raises(ValueError, match="joint range"):
        dataclasses.replace(CFG, joint_lower=CFG.joint_upper)


def test_saturation():
    assert fb.saturate(0.5, 0.32) == 0.32
    assert fb.saturate(-0.5, 0.32) == -0.32
    assert fb.saturate(0.1, 0.32) == 0.1
    with pytest.raises(ValueError, match="saturation limit"):
        fb.saturate(0.1, -1.0)
    with pytest.raises(ValueError, match="saturated value"):
        fb.saturate(float("nan"), 1.0)


def test_travel_directions_are_horizontal_orthonormal_and_n2_is_n1_cross_ez():
    n1, n2 = fb.travel_directions([0.07, 0.0], [0.07, 1.15])     # sec. 5.3.1: along +y
    assert np.allclose(n1, [0, 1, 0]) and np.allclose(n2, [1, 0, 0])
    with pytest.raises(ValueError, match="already at its goal"):
        fb.travel_directions([1.0, 1.0], [1.0, 1.0])


def test_errors_eqs_171_172_hand_computed():
    n1 = np.array([0.0, 1.0, 0.0])
    assert fb.position_error([0.07, 1.15], [0.10, 0.40], n1) == pytest.approx(0.75)
    assert fb.yaw_error(0.0, 0.08) == pytest.approx(-0.08)
    assert fb.yaw_error(math.pi - 0.1, -math.pi + 0.1) == pytest.approx(-0.2)       # wrapped, not 2 pi - 0.2


def test_step_eq_170_hand_computed():
    n1, n2 = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])
    # e_r = 0.75 saturates at 0.32; e_psi = -0.08 passes, times k_psi = 1
    d = fb.end_effector_step(0.75, -0.08, n1, n2, 0.32, 0.5, 1.0)
    assert np.allclose(d, [-0.08, 0.32, 0.0])
    d2, e_r, e_psi = fb.object_feedback([0.10, 0.40], 0.08, [0.07, 1.15], 0.0, n1, n2, CFG)
    assert np.allclose(d2, d) and e_r == pytest.approx(0.75) and e_psi == pytest.approx(-0.08)
    assert np.allclose(fb.end_effector_target([1, 2, 3], d), [0.92, 2.32, 3.0])   # eq 169


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.floats(-5, 5), st.floats(-3, 3), st.floats(0, 2 * math.pi))
def test_step_is_bounded_by_the_saturations(e_r, e_psi, heading):
    n1 = np.array([math.cos(heading), math.sin(heading), 0.0])
    n2 = np.cross(n1, fb.E_Z)
    d = fb.end_effector_step(e_r, e_psi, n1, n2, CFG.e_r_max, CFG.e_psi_max, CFG.k_psi)
    assert abs(d @ n1) <= CFG.e_r_max + 1e-12
    assert abs(d @ n2) <= CFG.k_psi * CFG.e_psi_max + 1e-12
    assert d[2] == 0.0


def test_mocap_pose_to_se2():
    psi = 0.7
    q = [math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)]
    r, yaw = fb.object_pose_from_mocap([1.2, -0.3, 0.05], q)
    assert np.allclose(r, [1.2, -0.3]) and yaw == pytest.approx(psi)
    with pytest.raises(ValueError, match="quaternion"):
        fb.object_pose_from_mocap([0, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match="zero norm"):
        fb.object_pose_from_mocap([0, 0, 0], [0, 0, 0, 0])


def test_eq_177_hand_computed():
    # Delta r along (0.6, 0.8), friction 3.5 N opposes it; f_eta = 5 N down (the plate's bottom pushes back)
    f = fb.contact_force([0.3, 0.4, 0.0], 3.5, [0.0, 0.0, -5.0])
    assert np.allclose(f, [-2.1, -2.8, -5.0])
    assert np.allclose(fb.contact_force([0.0, 0.0, 0.0], 3.5, [0, 0, -5.0]), [0, 0, -5.0])   # at rest: no sliding
    with pytest.raises(ValueError, match="f_fric"):
        fb.contact_force([1, 0, 0], -1.0, [0, 0, 0])


def test_eq_177_enters_eqs_25_and_29_as_an_external_wrench():
    """The contact force, as an ExternalWrench at the tail ball, gives the feed-forward f_ff = m g - f_ex (eq 25)
    and tau_ff = -p_ex x f_ex (eq 29) by hand."""
    model = RobotModel(QUAD).update([0, math.pi / 2, 0, math.pi / 2, 0, math.pi / 2], np.zeros(4), np.zeros(4))
    tail = QUAD.end_effectors[-1]
    w = fb.contact_wrench(tail.link, tail.position, [0.0, 0.2, 0.0], 3.5, [0.0, 0.0, 0.0])
    assert np.allclose(w.force, [0.0, -3.5, 0.0]) and w.link == tail.link
    f_world, tau_ff, _ = external_feedforward(model, np.eye(3), [w])
    assert np.allclose(f_world, [0.0, -3.5, 0.0])
    p = model.point_cog(tail.link, tail.position)
    assert np.allclose(tau_ff, -np.cross(p, [0.0, -3.5, 0.0]))


PLATE = PlateGeometry(width=0.8, depth=0.8, thickness=0.05)


def test_side_approach_hand_computed():
    a = plan_approach([1.2, 0.0], 0.10, 0.0, [1.2, 1.15], PLATE, ee_radius=0.03, contact_style="side", standoff=0.1)
    assert np.allclose(a.n1, [0, 1, 0])
    assert np.allclose(a.contact, [1.2, -0.43, 0.075])          # trailing edge at y = -0.4, ball radius 0.03
    assert np.allclose(a.pre_contact, [1.2, -0.53, 0.075])
    assert np.allclose(a.surface_normal, [0, -1, 0]) and np.allclose(a.reaction, 0.0)


def test_bottom_approach_hand_computed():
    a = plan_approach([1.2, 0.0], 0.10, 0.0, [1.2, 0.6], PLATE, 0.03, contact_style="bottom", standoff=0.1,
                      f_eta=5.0, edge_margin=0.1)
    # the pull of sec. 5.3.2 (plate3): 0.1 inside the leading edge (y = +0.4 towards the goal), under the bottom face
    assert np.allclose(a.contact, [1.2, 0.3, 0.05 - 0.03])
    assert np.allclose(a.pre_contact, [1.2, 0.3, -0.08])
    assert np.allclose(a.reaction, [0, 0, -5.0])                 # f_eta of eq 177 for sec. 5.3.2
    assert np.allclose(a.n1, [0, 1, 0]) and np.allclose(a.n2, [-1, 0, 0])   # n_2 = e_z x n_1 for the pull
    side = plan_approach([1.2, 0.0], 0.10, 0.0, [1.2, 0.6], PLATE, 0.03, contact_style="side")
    assert np.allclose(side.n2, [1, 0, 0])                       # n_2 = n_1 x e_z for the push


def test_rotated_plate_edge_distance():
    assert edge_distance([1.0, 0.0, 0.0], math.pi / 4, 0.4, 0.4) == pytest.approx(0.4 * math.sqrt(2))
    assert edge_distance([0.0, 1.0, 0.0], 0.0, 0.4, 0.2) == pytest.approx(0.2)


def test_approach_refuses_bad_input():
    with pytest.raises(ValueError, match="unknown contact style"):
        plan_approach([0, 0], 0.1, 0.0, [0, 1], PLATE, 0.03, contact_style="top")
    with pytest.raises(ValueError, match="already at its goal"):
        plan_approach([0, 0], 0.1, 0.0, [0, 0], PLATE, 0.03)
    with pytest.raises(ValueError, match="radius"):
        plan_approach([0, 0], 0.1, 0.0, [0, 1], PLATE, -0.03)
    with pytest.raises(ValueError, match="edge margin"):
        plan_approach([0, 0], 0.1, 0.0, [0, 1], PLATE, 0.03, contact_style="bottom", edge_margin=0.5)
    with pytest.raises(ValueError, match="plate width"):
        PlateGeometry(width=0.0, depth=0.8, thickness=0.05)
