"""The commander-facing planning step (planner.manipulation_step): approach -> task -> repeated steps on a
kinematic model (perfect tracking, no physics) pushing a point along n_1 to the goal, with and without object
feedback; the CoG target is the forward kinematics of xi^des and the wrench is eq 177."""
import math

import numpy as np
import pytest

from flightstack.manipulation import feedback as fb
from flightstack.manipulation.approach import PlateGeometry, plan_approach
from flightstack.manipulation.config import ManipulationConfig
from flightstack.manipulation.planner import ManipulationTask, manipulation_step, open_loop_object_position
from flightstack.manipulation.whole_body import Configuration, WholeBodyModel
from flightstack.model.robot_model import RobotModel
from flightstack.parameters import ParameterRegistry
from params.robot_description import load_description

QUAD = load_description()
CFG = ManipulationConfig.from_registry(ParameterRegistry(), QUAD)
WB = WholeBodyModel(QUAD)
NORMAL = np.array([0, math.pi / 2, 0, math.pi / 2, 0, math.pi / 2])
PLATE = PlateGeometry(0.8, 0.8, 0.05)


def _start(style="side", f_eta=0.0):
    xi = Configuration.make(np.eye(3), [0.0, 0.0, 1.0], NORMAL)
    ee = WB.ee_position(xi)
    # the plate placed so that the end effector sits exactly at the planned contact point
    # edge + ball radius behind the plate's trailing edge, or (the pull) edge - margin inside its leading edge
    ahead = 0.4 + 0.03 if style == "side" else -(0.4 - 0.1)
    r_obj = ee[:2] + np.array([0.0, ahead])
    z_top = ee[2] + 0.025 if style == "side" else ee[2] + 0.03 + 0.05
    goal = r_obj + np.array([0.0, 0.3])
    a = plan_approach(r_obj, z_top, 0.0, goal, PLATE, 0.03, style, f_eta=f_eta)
    assert np.allclose(a.contact, ee, atol=1e-9)
    return xi, r_obj, goal, ManipulationTask.from_approach(a, r_obj, goal, 0.0)


@pytest.mark.parametrize("feedback", [True, False], ids=["object-feedback", "previous-planning"])
def test_kinematic_push_reaches_the_goal_along_n1(feedback):
    xi, r_obj, goal, task = _start()
    ee0 = WB.ee_position(xi)
    for _ in range(300):
        out = (manipulation_step(WB, CFG, task, xi, r_obj, 0.0) if feedback
               else manipulation_step(WB, CFG, task, xi))
        assert out.step.ok
        dq = out.xi.q - xi.q
        assert np.all(np.abs(dq) <= CFG.joint_v_max * CFG.dt + 1e-12)
        assert np.all(out.xi.q >= CFG.joint_lower) and np.all(out.xi.q <= CFG.joint_upper)
        xi = out.xi
        ee = WB.ee_position(xi)
        assert abs(ee[2] - ee0[2]) < 0.01                      # the contact height holds
        pushed = ee[:2] + task.contact_offset                  # the plate only moves where it is pushed
        r_obj = r_obj + max(0.0, (pushed - r_obj) @ task.n1[:2]) * task.n1[:2]
        if abs(out.e_r) < 1e-3:
            break
    assert abs(fb.position_error(goal, r_obj, task.n1)) < 2e-3


def test_outputs_are_forward_kinematics_and_eq_177():
    xi, r_obj, goal, task = _start("bottom", f_eta=5.0)
    out = manipulation_step(WB, CFG, task, xi, r_obj, 0.02)
    m = RobotModel(QUAD).update(out.q_des, np.zeros(4), np.zeros(4))
    cog, _ = m.cog_world(out.xi.r_root, out.R_world_root_des)
    assert np.allclose(out.cog_position_des, cog, atol=1e-12)
    expected = -CFG.f_fric * out.delta_r / np.linalg.norm(out.delta_r) + np.array([0, 0, -5.0])
    assert np.allclose(out.external.force, expected)
    assert out.external.link == QUAD.end_effectors[-1].link
    assert out.e_psi == pytest.approx(-0.02)


def test_open_loop_object_is_rigidly_ahead_of_the_end_effector():
    xi, r_obj, _, task = _start()
    assert np.allclose(open_loop_object_position(task, WB.ee_position(xi)), r_obj)


def test_half_an_object_pose_is_refused():
    xi, r_obj, _, task = _start()
    with pytest.raises(ValueError, match="both the object position and yaw"):
        manipulation_step(WB, CFG, task, xi, r_obj, None)
