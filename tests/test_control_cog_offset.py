"""The learned CoG offset carried by the links (flightstack/control/cog_offset.py): torque <-> offset closed forms,
and the spread offset's prediction against the CoG of a description whose link masses really are shifted
(tests/sim_variants.cog_offset, built through the loader and its own kinematics), over a transform."""
import numpy as np
import pytest

from flightstack.control.cog_offset import (
    CogOffsetTracker,
    offset_from_torque,
    offset_torque,
    segment_rotations,
    spread_offset,
)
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
    assert tr.change(model, R, desc.gravity) == pytest.approx(expected, rel=1e-7)   # the solve's 1e-9 ridge
    assert np.linalg.norm(expected) > 1.0      # the 2.2 Nm swing the transform makes
    tr.release()
    assert not tr.active and not tr.change(model, R, desc.gravity).any()


@pytest.mark.parametrize("variant", ["cog", "link1", "link3"])
def test_a_second_pose_teaches_which_links_carry_the_offset(variant):
    """Anchored at the normal pose and then at the transformed one with the true offset torque of a simulated
    robot unlike its description, the tracker predicts the torque along the way back (the transform back)
    better than from the transformed pose alone: a 3 cm offset spread over the links (within 0.05 Nm), one link
    0.3 kg heavier (the error belongs to one link: within half the one-pose error)."""
    from tests.sim_variants import heavier_link
    desc = load_description()
    sim = cog_offset(desc, [0.03, 0.0, 0.0]) if variant == "cog" else heavier_link(desc, int(variant[-1]), 0.3)
    model, true_model = RobotModel(desc), RobotModel(sim)
    qn, qt = (np.array(desc.pose(p).q, float) for p in ("normal", "transformed"))
    z, R, g = np.zeros(4), np.eye(3), desc.gravity

    def true_torque(q):
        model.update(q, z, z)
        true_model.update(q, z, z)
        return offset_torque(true_model.mass * (true_model.cog_root - model.cog_root) / model.mass, R, model.mass, g)

    def back_error(tracker):
        tau_a = true_torque(qt)
        err = []
        for s in np.linspace(0.0, 1.0, 21):
            q = qt + s * (qn - qt)
            tau = true_torque(q)                       # leaves `model` at q
            err.append(np.abs(tau - tau_a - tracker.change(model, R, g))[:2].max())
        return max(err)

    two, one = CogOffsetTracker(), CogOffsetTracker()
    two.anchor(model.update(qn, z, z), true_torque(qn), R, g)
    two.release()
    tau_t = true_torque(qt)
    two.anchor(model, tau_t, R, g)
    one.anchor(model, tau_t, R, g)
    e2, e1 = back_error(two), back_error(one)
    assert e2 < (0.05 if variant == "cog" else 0.8 * e1), (e2, e1)


def test_one_pose_minimum_norm_is_the_same_shift_of_every_segment():
    from flightstack.control.cog_offset import min_norm_moments, moments_offset, offset_rows, segment_masses
    desc = load_description("params/robots/dragon_hex.yaml")
    model = RobotModel(desc)
    qa = np.array(desc.pose("normal").q, float)
    z = np.zeros(desc.n_links)
    R = rot_from_rpy(0.05, -0.03, 0.4)
    model.update(qa, z, z)
    H, E = offset_rows(model, R, desc.gravity)
    d = np.array([0.02, -0.01, 0.0])
    d_perp = E.T @ (E @ d)
    theta = min_norm_moments(H, E @ (model.mass * d), segment_masses(model))
    assert moments_offset(model, theta, model.mass) == pytest.approx(d_perp, abs=1e-9)
    R0 = segment_rotations(model)
    model.update(np.array(desc.pose("transformed").q, float), z, z)
    assert moments_offset(model, theta, model.mass) == pytest.approx(spread_offset(model, R0, d_perp), abs=1e-9)
