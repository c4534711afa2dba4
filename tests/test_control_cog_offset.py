"""The learned CoG offset carried by the links (flightstack/control/cog_offset.py): torque <-> offset closed forms,
and the spread offset's prediction against the CoG of a description whose link masses really are shifted
(tests/sim_variants.cog_offset, built through the loader and its own kinematics), over a transform."""
import numpy as np
import pytest

from flightstack.control.cog_offset import (CogOffsetTracker, offset_from_torque, offset_torque, segment_rotations,
                                            spread_offset)
from flightstack.model.robot_model import RobotModel
from params.frames import rot_from_rpy
from params.robot_description import load_description
from tests.sim_variants import cog_offset

ROBOTS = ["params/robots/dragon_quad.yaml", "params/robots/dragon_hex.yaml", "params/robots/dragon_tri.yaml"]


def test_offset_and_torque_are_inverse_across_gravity():
    rng = np.random.default_rng(3)
    for _ in range(20):
        R = rot_from_rpy(*rng.uniform(-0.4, 0.4, 3))
        g = R.T @ np.array([0.0, 0.0, -9.81])
        d = rng.normal(0.0, 0.03, 3)
        d_perp = d - g * (g @ d) / (g @ g)             # the part gravity's torque can see
        tau = offset_torque(d, R, 7.6, 9.81)
        assert tau == pytest.approx(7.6 * np.cross(d, g))
        assert offset_from_torque(tau, R, 7.6, 9.81) == pytest.approx(d_perp, abs=1e-12)
        # a torque about gravity's axis (yaw when level) is no CoG offset
        assert offset_from_torque(g * 0.7, R, 7.6, 9.81) == pytest.approx(np.zeros(3), abs=1e-12)


@pytest.mark.parametrize("path", ROBOTS)
def test_spread_offset_predicts_the_cog_of_links_shifted_in_their_own_frames(path):
    """A robot whose link CoMs are all moved by the same root vector at the normal pose (each fixed in its link
    frame): along the whole transform the predicted offset stays within 10 % of the true CoG difference's change
    (the prediction spreads the offset over every segment, gimbal modules and inter-joints included, the variant
    only over the link rods: the residual is that difference)."""
    desc = load_description(path)
    shift = np.array([0.03, -0.01, 0.0])
    sim = cog_offset(desc, shift)
    model, true_model = RobotModel(desc), RobotModel(sim)
    q0, q1 = (np.array(desc.pose(p).q, float) for p in ("normal", "transformed"))
    z = np.zeros(desc.n_links)
    model.update(q0, z, z)
    true_model.update(q0, z, z)
    d0 = true_model.cog_root - model.cog_root
    assert d0 == pytest.approx(shift, abs=1e-9)
    R0 = segment_rotations(model)
    worst_change = 0.0
    for s in np.linspace(0.0, 1.0, 11):
        q = q0 + s * (q1 - q0)
        model.update(q, z, z)
        true_model.update(q, z, z)
        truth = true_model.cog_root - model.cog_root
        pred = spread_offset(model, R0, d0)
        change = np.linalg.norm(truth - d0)
        worst_change = max(worst_change, change)
        assert np.linalg.norm(pred - truth) <= 0.1 * max(change, 1e-3) + 1e-9, (s, pred, truth)
    assert worst_change > 0.01          # the transform really turns the offset (> 1 cm of the 3.2 cm)


def test_tracker_change_is_zero_at_the_anchor_and_the_offsets_torque_change_after():
    desc = load_description()
    model = RobotModel(desc)
    q0, q1 = (np.array(desc.pose(p).q, float) for p in ("normal", "transformed"))
    z = np.zeros(4)
    model.update(q0, z, z)
    R = np.eye(3)
    tau = np.array([-0.4, 2.2, 0.3])            # a learned roll/pitch offset torque plus some yaw
    tr = CogOffsetTracker()
    tr.anchor(model, tau, R, desc.gravity)
    assert tr.change(model, R, desc.gravity) == pytest.approx(np.zeros(3), abs=1e-12)
    d0 = offset_from_torque(tau, R, model.mass, desc.gravity)
    R0 = segment_rotations(model)
    model.update(q1, z, z)
    expected = offset_torque(spread_offset(model, R0, d0) - d0, R, model.mass, desc.gravity)
    assert tr.change(model, R, desc.gravity) == pytest.approx(expected, abs=1e-12)
    assert np.linalg.norm(expected) > 1.0      # the 2.2 Nm swing the transform makes
    tr.release()
    assert not tr.active and not tr.change(model, R, desc.gravity).any()
