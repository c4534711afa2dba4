"""The joint motion's angular momentum and reaction torque (flightstack/model/momentum.py) against independent
oracles: MuJoCo's own subtree angular momentum of the simulated robot (a different physics code built from the
same description) and finite differences of h along a joint trajectory."""
import mujoco
import numpy as np
import pytest

from flightstack.model.jacobians import joint_axes
from flightstack.model.momentum import (
    joint_angular_momentum,
    joint_momentum_matrix,
    joint_reaction_torque,
    segment_inertias,
)
from flightstack.model.robot_model import RobotModel
from params.robot_description import load_description
from sim_bridge.model import ModelOptions, build_model

ROBOTS = ["params/robots/dragon_quad.yaml", "params/robots/dragon_hex.yaml", "params/robots/dragon_tri.yaml"]


def _mujoco_angular_momentum(built, q, q_dot):
    """MuJoCo's angular momentum about the robot's CoG (root coordinates), root at rest, joints at (q, q_dot)."""
    m = built.model
    d = mujoco.MjData(m)
    names = built.names
    for k, name in enumerate(names.joint_names):
        j = m.joint(name).id
        d.qpos[m.jnt_qposadr[j]] = q[k]
        d.qvel[m.jnt_dofadr[j]] = q_dot[k]
    mujoco.mj_forward(m, d)
    mujoco.mj_subtreeVel(m, d)
    root = m.body(names.root_body).id
    return d.xmat[root].reshape(3, 3).T @ d.subtree_angmom[root]


@pytest.mark.parametrize("path", ROBOTS)
def test_joint_momentum_matches_mujoco_subtree_angular_momentum(path):
    desc = load_description(path)
    built = build_model(desc, opts=ModelOptions(visuals=False, gravity=False))
    model = RobotModel(desc)
    rng = np.random.default_rng(11)
    n, nj = desc.n_links, desc.n_joints
    for _ in range(5):
        q = rng.uniform(-1.2, 1.2, nj)
        q_dot = rng.uniform(-0.5, 0.5, nj)
        model.update(q, np.zeros(n), np.zeros(n))
        h = joint_angular_momentum(model, q_dot)
        ref = _mujoco_angular_momentum(built, q, q_dot)
        assert np.linalg.norm(ref) > 0.02               # a real momentum, not two zeros
        # up to 7e-6 Nms (1e-4 of |h|) apart: MuJoCo stores each body's inertia diagonalised in its principal
        # frame and builds the gimbal modules as their own bodies; a missing segment or a wrong lever is >1e-2
        np.testing.assert_allclose(h, ref, atol=1e-4 * np.linalg.norm(ref))


@pytest.mark.parametrize("path", ROBOTS[:2])
def test_reaction_torque_is_the_time_derivative_of_the_momentum(path):
    """dh/dt along q(t) = q0 + v t + a t^2 / 2 against the central difference of h(q(t), q_dot(t))."""
    desc = load_description(path)
    model, shifted, probe = RobotModel(desc), RobotModel(desc), RobotModel(desc)
    rng = np.random.default_rng(5)
    n, nj = desc.n_links, desc.n_joints
    zero = np.zeros(n)
    for _ in range(5):
        q0, v, a = rng.uniform(-1, 1, nj), rng.uniform(-0.4, 0.4, nj), rng.uniform(-0.6, 0.6, nj)
        model.update(q0, zero, zero)
        tau = joint_reaction_torque(model, shifted, v, a, step=1e-5)
        dt = 1e-4
        hp = joint_angular_momentum(probe.update(q0 + v * dt + 0.5 * a * dt * dt, zero, zero), v + a * dt)
        hm = joint_angular_momentum(probe.update(q0 - v * dt + 0.5 * a * dt * dt, zero, zero), v - a * dt)
        fd = (hp - hm) / (2 * dt)
        assert np.linalg.norm(fd) > 0.01
        np.testing.assert_allclose(tau, fd, atol=2e-4 * np.linalg.norm(fd) + 1e-7)
        # the snapshot the caller passed is untouched
        assert np.array_equal(model.q, q0)


def test_no_joint_motion_no_momentum_and_the_two_body_closed_form():
    """Zero rates give zero. The quad straight with only its last yaw joint turning at w is two bodies, the far
    link b (its rod and gimbal modules) turning relative to the rest a about a vertical axis through o: about the
    total CoG, h_z = (I_b + mu (p_b - p_a) . (p_b - o)) w with mu = m_a m_b / M (horizontal components; Koenig's
    theorem for two bodies, body a at rest)."""
    desc = load_description()
    model = RobotModel(desc)
    n, nj = desc.n_links, desc.n_joints
    model.update(np.zeros(nj), np.zeros(n), np.zeros(n))
    assert np.allclose(joint_momentum_matrix(model) @ np.zeros(nj), 0.0)
    w = 0.3
    q_dot = np.zeros(nj)
    q_dot[-1] = w
    h = joint_angular_momentum(model, q_dot)
    far = [s for s in segment_inertias(model) if s[3] == n - 1 and s[4] is None]
    mb = sum(s[0] for s in far)
    pb = sum(s[0] * s[1] for s in far) / mb
    Ib = sum(s[2][2, 2] + s[0] * ((s[1][0] - pb[0]) ** 2 + (s[1][1] - pb[1]) ** 2) for s in far)
    M = model.mass
    pa = (M * model.cog_root - mb * pb) / (M - mb)
    o = joint_axes(model)[1][-1]
    assert np.allclose(joint_axes(model)[0][-1], [0.0, 0.0, 1.0])
    closed = (Ib + mb * (M - mb) / M * float((pb - pa)[:2] @ (pb - o)[:2])) * w
    assert h[2] == pytest.approx(closed, rel=1e-9)


@pytest.mark.parametrize("path", ROBOTS)
def test_compiled_momentum_matrix_matches_the_numpy_one(path):
    from flightstack.control.cog_offset import segment_rotations
    from flightstack.model.momentum import joint_momentum_matrix_numpy, segment_arrays
    desc = load_description(path)
    model = RobotModel(desc)
    rng = np.random.default_rng(2)
    for _ in range(5):
        model.update(rng.uniform(-1.5, 1.5, desc.n_joints), rng.uniform(-0.5, 0.5, desc.n_links),
                     rng.uniform(-0.5, 0.5, desc.n_links))
        np.testing.assert_allclose(joint_momentum_matrix(model), joint_momentum_matrix_numpy(model), atol=1e-13)
        np.testing.assert_array_equal(segment_rotations(model), segment_arrays(model)[3])
