"""Attitude gains against the chain's joint compliance (flightstack.control.gain_scaling): the joint-mode
frequencies against a closed-form two-body case and an independent inertia computation, the scale factor, and the
controller applying it per pose (the quad keeps Table 2's gains, a long chain gets a slower loop)."""
import math

import numpy as np
import pytest

from flightstack.control import pose_control as pc
from flightstack.control.controller import Controller
from flightstack.control.gain_scaling import (
    attitude_bandwidth_scale,
    inertia_about_axis,
    joint_mode_frequencies,
    scale_attitude_gains,
    segment_lumps,
)
from flightstack.model.robot_model import RobotModel
from flightstack.parameters import ParameterRegistry
from params.frames import rot_from_rpy
from params.robot_description import description_from_dict, load_description, raw_description


def model_at(desc, pose):
    m = RobotModel(desc)
    p = desc.pose(pose)
    m.update(np.asarray(p.q, float), np.zeros(desc.n_links), np.zeros(desc.n_links), rot_from_rpy(*p.body_rpy))
    return m


def test_inertia_about_axis_matches_the_parallel_axis_theorem():
    rng = np.random.default_rng(1)
    mass = rng.uniform(0.1, 1.0, 5)
    pos = rng.normal(size=(5, 3))
    A = rng.normal(size=(5, 3, 3))
    inertia = np.einsum("kij,klj->kil", A, A) * 0.01
    point, axis = rng.normal(size=3), rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    expected = 0.0
    for m, p, I in zip(mass, pos, inertia):   # per body: u^T (I + m (|r|^2 E - r r^T)) u
        r = p - point
        expected += axis @ (I + m * (r @ r * np.eye(3) - np.outer(r, r))) @ axis
    assert inertia_about_axis(mass, pos, inertia, point, axis) == pytest.approx(expected)


def test_lumps_add_up_to_the_model_mass_and_cog():
    desc = load_description()
    m = model_at(desc, "normal")
    mass, pos, _, owner = segment_lumps(m)
    assert mass.sum() == pytest.approx(m.mass)
    assert (mass @ pos) / mass.sum() == pytest.approx(m.cog_root, abs=1e-9)
    assert set(owner) == set(range(desc.n_links))


def test_two_link_straight_chain_mode_is_the_two_body_torsion_closed_form():
    data = raw_description("params/robots/dragon_tri.yaml")
    data["links"], data["joints"] = data["links"][:2], data["joints"][:1]
    data["poses"] = {"straight": {"q": [0.0, 0.0]}}
    two = description_from_dict(data, "<two links>")
    m = model_at(two, "straight")
    k = two.joint_servo.kp
    w = joint_mode_frequencies(m, k)
    assert w.shape == (2,)
    # independently: each side's inertia about the joint's axes from the lumps, sides split at the joint
    mass, pos, inertia, owner = segment_lumps(m)
    Rj, oj = m.joint_R_root[0], m.joint_o_root[0]
    for axis_i, (point, axis) in enumerate(((oj, Rj[:, 1]), (oj + Rj[:, 0] * m.arrays.joint_offset[0], Rj[:, 2]))):
        ia = inertia_about_axis(mass[owner == 0], pos[owner == 0], inertia[owner == 0], point, axis)
        ib = inertia_about_axis(mass[owner == 1], pos[owner == 1], inertia[owner == 1], point, axis)
        assert w[axis_i] == pytest.approx(math.sqrt(k * (ia + ib) / (ia * ib)))
        # the sides' inertias add up to the whole chain's about that axis (the model's own inertia kernel)
        R_cog = m.R_des.T   # {CoG} -> root
        I_root = R_cog @ m.inertia @ R_cog.T
        r = m.cog_root - point
        whole = axis @ I_root @ axis + m.mass * (r @ r - (r @ axis) ** 2)
        assert ia + ib == pytest.approx(whole, rel=1e-9)


def test_longer_chains_have_slower_joint_modes():
    slow = {}
    for name, path in (("quad", None), ("hex", "params/robots/dragon_hex.yaml")):
        d = load_description(path)
        slow[name] = joint_mode_frequencies(model_at(d, "normal"), d.joint_servo.kp).min()
    assert slow["hex"] < 0.7 * slow["quad"]


def test_scale_keeps_the_loop_below_the_mode_and_scales_stiffness_not_damping():
    kp = np.array([15.0, 15.0, 10.0])
    assert attitude_bandwidth_scale(kp, 20.0, 3.0) == 1.0              # already 3x below
    s = attitude_bandwidth_scale(kp, 6.0, 3.0)
    assert s == pytest.approx(6.0 / (3.0 * math.sqrt(15.0)))
    assert math.sqrt(kp.max() * s * s) == pytest.approx(6.0 / 3.0)
    assert attitude_bandwidth_scale(kp, 6.0, 0.0) == 1.0               # 0 = off
    kp2, ki2, kd2 = scale_attitude_gains(kp, [0.3, 0.3, 0.1], [5.0, 5.0, 5.0], 0.5)
    assert np.allclose(kp2, kp * 0.25) and np.allclose(ki2, [0.075, 0.075, 0.025]) and np.allclose(kd2, 2.5)
    assert np.allclose(kp2 / ki2, kp / np.array([0.3, 0.3, 0.1]))     # integrator time constant unchanged
    # the rigid loop's damping ratio K_d / (2 sqrt(K_p)) unchanged: the poles of s^2 + K_d s + K_p move by s
    assert np.allclose(kd2 / (2.0 * np.sqrt(kp2)), 5.0 / (2.0 * np.sqrt(kp)))
    for k in range(3):
        assert np.allclose(np.sort_complex(np.roots([1.0, kd2[k], kp2[k]])),
                           np.sort_complex(0.5 * np.roots([1.0, 5.0, kp[k]])))


def test_controller_keeps_table_2_gains_on_the_quad_and_slows_the_hex():
    reg = ParameterRegistry()
    for path, expect_scaled in ((None, False), ("params/robots/dragon_hex.yaml", True)):
        d = load_description(path)
        c = Controller(d, reg)
        p = d.pose("normal")
        c.update_model(np.asarray(p.q, float), np.zeros(d.n_links), np.zeros(d.n_links), p.body_rpy)
        c._rescale_attitude_gains()
        g, g0 = c.gains, c.gains_nominal
        if not expect_scaled:
            assert c.att_gain_scale == 1.0 and np.array_equal(g, g0)
            continue
        s = c.att_gain_scale
        assert 0.0 < s < 1.0
        assert math.sqrt(g[pc.KP_ATT:pc.KP_ATT + 3].max()) == pytest.approx(c.joint_mode_min / 3.0)
        assert np.allclose(g[pc.KD_ATT:pc.KD_ATT + 3], s * g0[pc.KD_ATT:pc.KD_ATT + 3])
        assert np.array_equal(g[:pc.KP_ATT], g0[:pc.KP_ATT])              # position gains untouched
        reg.set("ATT_MODE_RATIO", 0.0)
        c._refresh_params()
        c._rescale_attitude_gains()
        assert c.att_gain_scale == 1.0 and np.array_equal(c.gains, c.gains_nominal)
