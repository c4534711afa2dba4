"""The allocation-free model snapshot (flightstack.model.snapshot_kernel, issue 11 item 4) against the composition of
kinematics kernels it replaced (the oracle below, the previous kinematics.model_snapshot verbatim), bit for bit,
on random joints, gimbal angles and pose attitudes of every robot description, with a payload too; and the CoG
state against kinematics.cog_state_from_root."""
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from flightstack.model import kinematics as kin
from flightstack.model.robot_model import RobotModel
from flightstack.model.snapshot_kernel import cog_state_into, model_snapshot
from params.frames import rot_from_rpy
from params.robot_description import MassBody, Payload, load_description

ROBOTS = sorted(str(p) for p in (Path(__file__).resolve().parents[1] / "params" / "robots").glob("*.yaml"))


def composed_snapshot(link_length, joint_offset, link_mass, link_com, link_inertia, joint_mass, joint_com,
                      joint_inertia, extra_link, extra_mass, extra_com, extra_inertia, gimbal, roll_inertia,
                      pitch_inertia, total_mass, q, phi, theta, R_des,
                      link_R, link_o, joint_R, joint_o, rotor_p, rotor_u, roll_c, pitch_c,
                      link_R_cog, rotor_p_cog, rotor_u_cog, Q, Qt, inertia_cog, cog, s_fixed):
    """The previous kinematics.model_snapshot: the same calls, from Python (each callee is still a kernel)."""
    kin.link_frames(link_length, joint_offset, q, link_R, link_o, joint_R, joint_o)
    s_fixed[:] = kin.fixed_mass_moment(link_R, link_o, joint_R, joint_o, link_mass, link_com, joint_mass, joint_com,
                                       extra_link, extra_mass, extra_com)
    kin.gimbal_points(link_R, link_o, gimbal, phi, theta, rotor_p, rotor_u, roll_c, pitch_c)
    cog[:] = kin.cog_root(s_fixed, total_mass, gimbal, roll_c, pitch_c)
    inertia_root = kin.inertia_about_cog(link_R, link_o, joint_R, joint_o, link_mass, link_com, link_inertia,
                                         joint_mass, joint_com, joint_inertia, extra_link, extra_mass, extra_com,
                                         extra_inertia, gimbal, roll_inertia, pitch_inertia, phi, theta, roll_c,
                                         pitch_c, cog)
    inertia_cog[:, :] = kin.mm(kin.mm(R_des, inertia_root), R_des.T.copy())
    for i in range(link_R.shape[0]):
        link_R_cog[i] = kin.mm(R_des, link_R[i])
        rotor_p_cog[i] = kin.mv(R_des, rotor_p[i] - cog)
        rotor_u_cog[i] = kin.mv(R_des, rotor_u[i])
    kin.wrench_matrix(R_des, rotor_p, rotor_u, cog, Q)
    kin.vectored_force_matrix(R_des, link_R, rotor_p, cog, Qt)


OUTPUTS = slice(20, None)    # the buffers the snapshot writes, in _snap_args


def _random_pose(model, rng):
    n = model.n
    q = rng.uniform(-1.6, 1.6, model.desc.n_joints)
    phi, theta = rng.uniform(-1.2, 1.2, n), rng.uniform(-1.6, 1.6, n)
    R_des = rot_from_rpy(*rng.uniform(-0.8, 0.8, 3))
    return q, phi, theta, R_des


def _both(model, q, phi, theta, R_des):
    model.q[:], model.phi[:], model.theta[:], model.R_des[:, :] = q, phi, theta, R_des
    args = model._snap_args
    for buf in args[OUTPUTS]:
        buf[...] = np.nan                       # every output written: stale values would show
    model_snapshot(*args)
    fast = [b.copy() for b in args[OUTPUTS]]
    for buf in args[OUTPUTS]:
        buf[...] = np.nan
    composed_snapshot(*args)
    return fast, [b.copy() for b in args[OUTPUTS]]


@pytest.mark.parametrize("path", ROBOTS)
@pytest.mark.parametrize("with_payload", [False, True])
def test_snapshot_is_the_composed_kernels_bit_for_bit(path, with_payload):
    desc = load_description(path)
    model = RobotModel(desc)
    if with_payload:    # a grasped object: the extras of the inertia and mass moment
        model.attach_payload(Payload("box", desc.n_links - 1, MassBody(0.32, (0.45, 0.01, -0.02),
                                                                       (1e-3, 2e-3, 3e-3, 1e-4, 0.0, -2e-4))))
    rng = np.random.default_rng(len(path) + with_payload)
    for _ in range(200):
        fast, ref = _both(model, *_random_pose(model, rng))
        for a, b in zip(fast, ref):
            assert a.shape == b.shape and np.array_equal(a.view(np.uint64), b.view(np.uint64))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.floats(1e-3, 1e3))
def test_snapshot_bit_for_bit_at_any_scale_of_angles(seed, scale):
    """Angles far outside the flown range (wrapped rotations, large arguments of sin/cos) give the same bits too."""
    model = RobotModel(load_description())
    rng = np.random.default_rng(seed)
    q, phi, theta, R_des = _random_pose(model, rng)
    fast, ref = _both(model, q * scale, phi * scale, theta * scale, R_des)
    for a, b in zip(fast, ref):
        assert np.array_equal(a.view(np.uint64), b.view(np.uint64))


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2 ** 32 - 1))
def test_cog_state_is_cog_state_from_root_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    root_p, root_v, omega, cog = (rng.normal(0, 3, 3) for _ in range(4))
    R_world = rot_from_rpy(*rng.uniform(-3, 3, 3))
    R_des = rot_from_rpy(*rng.uniform(-1, 1, 3))
    ref = kin.cog_state_from_root(root_p, root_v, R_world, omega, cog, R_des)
    out = np.empty(3), np.empty(3), np.empty((3, 3)), np.empty(3)
    cog_state_into(root_p, root_v, R_world, omega, cog, R_des, *out)
    for a, b in zip(out, ref):
        assert np.array_equal(a.view(np.uint64), b.view(np.uint64))
