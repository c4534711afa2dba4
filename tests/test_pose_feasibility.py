"""XFORM_CHECK: a transform to a pose the rotors cannot hold at hover within the description's limits, or through
one, is refused and changes nothing (flightstack/control/pose_feasibility.py; the vehicle's check, the commander's
refusal). The shipped robots' own transforms pass it; a quad whose gimbals pitch at most 0.5 rad cannot hold
`transformed` (its links pitch 0.6 rad) and fell out of it before."""
import copy

import numpy as np
import pytest

from flightstack.control.controller import allocation_config
from flightstack.control.pose_feasibility import hover_allocation, hover_shortfall, path_shortfall, static_config
from flightstack.link.api import MAV_RESULT_DENIED
from flightstack.link.modes import FlightMode
from flightstack.model.robot_model import RobotModel
from flightstack.parameters import ParameterRegistry
from params.frames import rot_from_rpy
from params.robot_description import description_from_dict, load_description, raw_description

from .test_runtime_commander import Plant, fly_to_hover


def narrow_quad():
    raw = copy.deepcopy(raw_description())
    raw["link_defaults"]["gimbal"]["roll_limit"] = [-0.6, 0.6]
    raw["link_defaults"]["gimbal"]["pitch_limit"] = [-0.5, 0.5]
    return description_from_dict(raw, "<narrow-gimbal quad>")


def shortfall(desc, pose):
    p = desc.pose(pose)
    return hover_shortfall(RobotModel(desc), p.q, rot_from_rpy(*p.body_rpy),
                           allocation_config(ParameterRegistry(), desc, 0.01))


@pytest.mark.parametrize("robot", [None, "params/robots/dragon_hex.yaml", "params/robots/dragon_tri.yaml"])
def test_the_shipped_robots_hold_their_poses_at_hover(robot):
    desc = load_description(robot)
    weight = desc.total_mass * desc.gravity
    for pose in desc.poses:
        assert shortfall(desc, pose) < 1e-6 * weight, pose


def test_a_pose_beyond_the_gimbal_limits_leaves_the_hover_wrench_unmet():
    desc = narrow_quad()
    weight = desc.total_mass * desc.gravity
    assert shortfall(desc, "normal") < 1e-6 * weight
    short = shortfall(desc, "transformed")
    assert short > 0.02 * weight
    # the residual is the allocation's own (INFO_RESIDUAL): the rotors' wrench at the clipped angles, recomputed
    p = desc.pose("transformed")
    m = RobotModel(desc).update(p.q, np.zeros(4), np.zeros(4))
    m.set_pose_attitude(p.body_rpy)
    lam, phi, theta, _ = hover_allocation(m, static_config(allocation_config(ParameterRegistry(), desc, 0.01)))
    assert np.all(np.abs(phi) <= 0.6 + 1e-9) and np.all(np.abs(theta) <= 0.5 + 1e-9)
    m.update(p.q, phi, theta)
    w = m.Q @ lam
    want = np.array([0.0, 0.0, m.mass * desc.gravity, 0.0, 0.0, 0.0])
    assert np.linalg.norm(want - w) == pytest.approx(short, rel=1e-3, abs=1e-6)


def test_the_path_is_checked_where_it_is_worst():
    desc = narrow_quad()
    cfg = allocation_config(ParameterRegistry(), desc, 0.01)
    a, b = desc.pose("normal"), desc.pose("transformed")
    R = rot_from_rpy(0.0, 0.0, 0.0)
    worst, where = path_shortfall(RobotModel(desc), a.q, R, b.q, R, cfg)
    ends = [shortfall(desc, "transformed")]
    assert worst >= max(ends) - 1e-9 and 0.0 < where <= 1.0
    none, _ = path_shortfall(RobotModel(desc), a.q, R, a.q, R, cfg)
    assert none < 1e-6


def test_the_commander_refuses_a_transform_its_check_rejects_and_changes_nothing():
    p = Plant()
    fly_to_hover(p)
    calls = []

    def check(q0, R0, q1, R1):
        calls.append((np.array(q0), np.array(q1)))
        return "at hover there: 4.0 (N, Nm) of the hover wrench unmet within the gimbal and thrust limits"
    p.c.pose_check = check
    before = (p.c.mode, tuple(p.c.q_cmd), p.c.pose_name)
    res = p.c.transform("transformed", 0.0)
    assert res.result == MAV_RESULT_DENIED
    assert res.text == ("Transform: the rotors cannot hold 'transformed' at hover there: 4.0 (N, Nm) of the hover "
                        "wrench unmet within the gimbal and thrust limits (XFORM_CHECK)")
    assert (p.c.mode, tuple(p.c.q_cmd), p.c.pose_name) == before
    assert np.allclose(calls[0][1], p.desc.pose("transformed").q)
    p.registry.set("XFORM_CHECK", 0)              # the user's choice: transform anyway
    assert p.c.transform("transformed", 0.0).ok and p.c.mode == FlightMode.TRANSFORM


def test_the_vehicle_check_names_the_narrow_quads_transform_and_passes_the_quads():
    from tools.sitl.inprocess import InProcessSitl
    for desc, refused in ((narrow_quad(), True), (load_description(), False)):
        s = InProcessSitl(desc, ParameterRegistry(), warm_up=False)
        try:
            a, b = desc.pose("normal"), desc.pose("transformed")
            why = s.vehicle._transform_shortfall(np.array(a.q), np.eye(3), np.array(b.q), np.eye(3))
        finally:
            s.close()
        assert (why is not None) == refused, why
        if refused:
            assert why.startswith("at hover ") and "of the hover wrench unmet within the gimbal and thrust limits" in why
