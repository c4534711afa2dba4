"""ATT_JOINT_FF_S2 (issue 12, beyond the paper): the joint-reaction feed-forward is realised by the proposed
method's stage 2, with the D terms, and not by stage 1's rolls (docs/gyro_bands.md sec. 8)."""
import numpy as np
import pytest

from flightstack.control import two_stage as ts
from flightstack.control.controller import Controller, Targets
from flightstack.model.momentum import joint_reaction_torque
from flightstack.model.robot_model import RobotModel
from flightstack.parameters import ParameterRegistry
from params.robot_description import load_description

RATE = np.array([-0.1, -0.3, -0.1, -0.15, 0.0, 0.0])
ACC = np.array([-0.2, -0.6, -0.2, -0.3, 0.0, 0.0])


def _step(desc, method: int, ff: int, in_stage2: int, still: bool = False):
    reg = ParameterRegistry()
    reg.set("CTRL_METHOD", method)
    reg.set("ATT_JOINT_FF", ff)
    reg.set("ATT_JOINT_FF_S2", in_stage2)
    c = Controller(desc, reg)
    c.update_model(np.array(desc.pose("normal").q, float), np.zeros(4), np.zeros(4))
    tg = Targets.hold(np.zeros(3))
    tg.joints_still, tg.joint_rate, tg.joint_acc = still, RATE, ACC
    out = c.step(c.cog_state(np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3)), tg, 0.01, integrate=True)
    return out, c.model


def test_the_reaction_is_in_w_des_only_and_the_rolls_are_those_without_it():
    desc = load_description()
    off, model = _step(desc, ts.METHOD_PROPOSED, 0, 1)       # no feed-forward at all
    in_tr, _ = _step(desc, ts.METHOD_PROPOSED, 1, 0)         # in w_tr and w_des: stage 1 (the rolls) realises it
    in_s2, _ = _step(desc, ts.METHOD_PROPOSED, 1, 1)         # in w_des only: stage 2
    reaction = model.R_des @ joint_reaction_torque(model, RobotModel(desc), RATE, ACC)
    assert np.linalg.norm(reaction) > 0.05
    np.testing.assert_array_equal(in_s2.w_des, in_tr.w_des)
    np.testing.assert_allclose(in_tr.w_tr[3:] - in_s2.w_tr[3:], reaction, atol=1e-12)
    np.testing.assert_allclose(in_s2.w_tr, off.w_tr, atol=1e-12)
    # stage 1 ran on the wrench without the reaction: its rolls are the ones of no feed-forward, while with the
    # reaction in w_tr they move; stage 2 realises w_des either way
    np.testing.assert_allclose(in_s2.phi, off.phi, atol=1e-9)
    assert np.max(np.abs(in_tr.phi - off.phi)) > 1e-3
    for out in (in_tr, in_s2):
        assert out.residual < 1e-6


@pytest.mark.parametrize("still", [False, True])
def test_conventional_and_still_joints_are_unchanged(still):
    """One stage (conventional: everything from w_des) or no joint motion: the switch changes nothing."""
    desc = load_description()
    for method in (ts.METHOD_CONVENTIONAL, ts.METHOD_PROPOSED):
        if method == ts.METHOD_PROPOSED and not still:
            continue
        a, _ = _step(desc, method, 1, 0, still)
        b, _ = _step(desc, method, 1, 1, still)
        for x, y in zip((a.thrust, a.phi, a.theta, a.w_des, a.w_tr), (b.thrust, b.phi, b.theta, b.w_des, b.w_tr)):
            np.testing.assert_array_equal(x, y)
