"""The allocation-free model snapshot (flightstack.model.snapshot_kernel, issue 11 item 4) against the composition of
kinematics kernels it replaced (the oracle below, the previous kinematics.model_snapshot verbatim), bit for bit,
on random joints, gimbal angles and pose attitudes of every robot description, with a payload too; and the CoG
state against kinematics.cog_state_from_root."""
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from flightstack.model import kinematics as kin
from flightstack.model.robot_model import RobotModel
from flightstack.model.snapshot_kernel import cog_state_into, model_snapshot, snapshot_update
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


def _snapshot_bits(model):
    return [b.copy().view(np.uint64) for b in model._snap_args[OUTPUTS]]


def _fresh_composed(model):
    """The composed oracle's snapshot at the model's current inputs, on a copy of the model's buffers."""
    args = list(model._snap_args)
    args[OUTPUTS] = [np.full_like(b, np.nan) for b in args[OUTPUTS]]
    composed_snapshot(*args)
    return [b.view(np.uint64) for b in args[OUTPUTS]]


@pytest.mark.parametrize("path", ROBOTS)
def test_update_skips_only_bit_identical_inputs_and_is_never_stale(path):
    """RobotModel.update over a sequence of repeated, changed, sign-of-zero-changed and NaN inputs, a payload
    attached and a pose attitude set in between: after every call the snapshot is the oracle's of the inputs given."""
    desc = load_description(path)
    model = RobotModel(desc)
    rng = np.random.default_rng(3)
    q, phi, theta, R = _random_pose(model, rng)
    for k in range(120):
        kind = k % 8
        if kind in (1, 2):
            pass                                  # the same inputs again (fresh arrays of the same bits)
        elif kind == 3 and q.size:
            q = q.copy(); q[0] = -0.0 if not (q[0] == 0.0 and math.copysign(1, q[0]) < 0) else 0.0
        elif kind == 4:
            phi = phi.copy(); phi[-1] = np.nextafter(phi[-1], 9.0)     # one ulp
        elif kind == 5:
            model.attach_payload(Payload(f"p{k}", 0, MassBody(0.1, (0.1, 0, 0), (1e-4,) * 3 + (0, 0, 0))))
        elif kind == 6:
            model.set_pose_attitude(rng.uniform(-0.5, 0.5, 3))
        elif kind == 7:
            theta = theta.copy(); theta[0] = np.nan if k % 16 == 7 else rng.uniform(-1, 1)
        else:
            q, phi, theta, R = _random_pose(model, rng)
        model.update(q.copy(), phi.copy(), theta.copy(), R.copy())
        for a, b in zip(_snapshot_bits(model), _fresh_composed(model)):
            assert np.array_equal(a, b)


def test_snapshot_update_recomputes_exactly_when_an_input_bit_changes():
    model = RobotModel(load_description())
    q, phi, theta, R = _random_pose(model, np.random.default_rng(5))
    call = lambda: snapshot_update(q, phi, theta, R, model._last_in, model._last_valid, *model._snap_args)
    assert call() == 1 and call() == 0
    phi[1] = np.nextafter(phi[1], 9.0)
    assert call() == 1 and call() == 0
    q[2] = 0.0
    call()
    q[2] = -0.0                                   # the sign of a zero is an input bit too
    assert call() == 1
    R[0, 1] = np.nan                              # NaN never equals itself: always recomputed
    assert call() == 1 and call() == 1
    assert snapshot_update(q[:-1], phi, theta, R, model._last_in, model._last_valid, *model._snap_args) == -1


def test_update_broadcasts_and_rejects_as_numpy_did():
    model = RobotModel(load_description())
    model.update(np.zeros(model.desc.n_joints), 0.0, [0.1] * model.n)        # a scalar and a list: numpy's path
    assert np.all(model.phi == 0.0) and np.all(model.theta == 0.1)
    with pytest.raises(ValueError):
        model.update(np.zeros(model.desc.n_joints + 1), np.zeros(model.n), np.zeros(model.n))
    ref = RobotModel(load_description())
    ref.q[:], ref.phi[:], ref.theta[:] = 0.0, 0.0, 0.1
    composed_snapshot(*ref._snap_args)
    model.update(np.zeros(model.desc.n_joints), np.zeros(model.n), np.full(model.n, 0.1))
    for a, b in zip(_snapshot_bits(model), _snapshot_bits(ref)):
        assert np.array_equal(a, b)
