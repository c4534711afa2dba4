"""The joint-load-aware stage-2 increment (ALLOC_S2_JOINT, beyond the paper; docs/gyro_bands.md sec. 7).

Oracles: the joint torques of rotor forces from the grasp statics' Jacobians (eq 90, flightstack.grasp.statics), the
rigid-body share from the model's segment list and point Jacobians (flightstack.model.jacobians) with the segment
inertias rotated here in numpy, and the weighted minimum norm from a plain numpy KKT solve; a one-row closed form;
and, in allocate, bit-identity at 0 and the same realised wrench (or bounded share) with lower joint torques."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from flightstack.control import allocation as al, two_stage as ts
from flightstack.control.joint_load import (
    N_JR,
    internal_joint_torque_map,
    joint_aware_conditioned_increment,
    joint_aware_increment,
    joint_load_rows,
    rotor_joint_moments,
    tick_joint_rows,
)
from flightstack.control.two_stage import N_INFO, N_SING, allocate
from flightstack.grasp.statics import link_point_jacobians, rotor_jacobian_stack
from flightstack.model import jacobians as jac
from flightstack.model.robot_model import RobotModel
from params.frames import rot_from_rpy
from params.robot_description import load_description

from .test_control_allocation import achieved
from .test_control_strategies import default_cfg

QUAD = load_description()
MODELS = {3: RobotModel(load_description("params/robots/dragon_tri.yaml")), 4: RobotModel(QUAD),
          6: RobotModel(load_description("params/robots/dragon_hex.yaml"))}
hyp = settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _random_pose(model, rng):
    """Random joints, body attitude and gimbal angles; the snapshot is taken at those gimbal angles, so the model's
    rotor points are the ones the allocation's maps use."""
    n = model.n
    phi, theta = rng.uniform(-1.2, 1.2, n), rng.uniform(-0.8, 0.8, n)
    model.update(rng.uniform(-1.2, 1.2, model.desc.n_joints), phi, theta, rot_from_rpy(*rng.uniform(-0.4, 0.4, 3)))
    a = model.arrays
    args = (model.link_R_root, model.link_o_root, model.s_fixed, a.total_mass, a.gimbal, model.R_des)
    Qt2, rotor_p = al.roll_fixed_map_and_points(*args, phi, theta)
    return phi, theta, Qt2, rotor_p


def _segment_inertias(model):
    """Rotated inertias in the order of jacobians.segment_masses (numpy, from the description's arrays)."""
    a = model.arrays
    out = []
    for i in range(model.n):
        R = model.link_R_root[i]
        RG = R @ _rx(model.phi[i])
        RF = RG @ _ry(model.theta[i])
        out += [R @ a.link_inertia[i] @ R.T, RG @ a.roll_inertia[i] @ RG.T, RF @ a.pitch_inertia[i] @ RF.T]
    for j in range(model.n - 1):
        R = model.joint_R_root[j]
        out.append(R @ a.joint_inertia[j] @ R.T)
    for k in range(a.extra_mass.shape[0]):
        R = model.link_R_root[int(a.extra_link[k])]
        out.append(R @ a.extra_inertia[k] @ R.T)
    return out


def _oracle_internal_torques(model, Qt2, dF):
    """tau_int = J_r^T f (eq 90's rotor term) - what every sub-chain needs to follow the rigid-body acceleration."""
    n = model.n
    F_root = np.concatenate([model.link_R_root[i] @ _rx(model.phi[i]) @ np.array([dF[2 * i], 0.0, dF[2 * i + 1]])
                             for i in range(n)])
    A1 = rotor_jacobian_stack(link_point_jacobians(model, model.rotor_p_root, np.arange(n)))
    dw = Qt2 @ dF                                           # {CoG} wrench of the increment
    acc = model.R_des.T @ dw[:3] / model.mass               # root coordinates
    alpha = model.R_des.T @ np.linalg.solve(model.inertia, dw[3:])
    axes, _ = jac.joint_axes(model)
    need = np.zeros(axes.shape[0])
    for (m, c, link, ij), I_s in zip(jac.segment_masses(model), _segment_inertias(model)):
        Js = jac.point_jacobian(model, link, c, inter_joint=ij)
        a_s = acc + np.cross(alpha, c - model.cog_root)
        need += Js.T @ (m * a_s) + _moves(model, link, ij) * (axes @ (I_s @ alpha))
    return A1 @ F_root - need


def _moves(model, link, ij):
    """Which joint angles rotate a segment (point_jacobian's rule; a segment on an axis has a zero column)."""
    nj = 2 * (model.n - 1)
    j, yaw = np.arange(nj) // 2, np.arange(nj) % 2 == 1
    return (j < link) if ij is None else ((j < ij) | ((j == ij) & ~yaw))


@hyp
@given(st.sampled_from([3, 4, 6]), st.integers(0, 2 ** 31))
def test_rotor_moments_are_the_statics_joint_torques(n, seed):
    """J_rot dF is the joint torque of the rotor forces by eq 90's Jacobians (grasp statics)."""
    model = MODELS[n]
    rng = np.random.default_rng(seed)
    phi, theta, Qt2, rotor_p = _random_pose(model, rng)
    np.testing.assert_allclose(rotor_p, model.rotor_p_root, atol=1e-12)
    dF = rng.normal(size=2 * n)
    F_root = np.concatenate([model.link_R_root[i] @ _rx(phi[i]) @ np.array([dF[2 * i], 0.0, dF[2 * i + 1]])
                             for i in range(n)])
    A1 = rotor_jacobian_stack(link_point_jacobians(model, model.rotor_p_root, np.arange(n)))
    J = rotor_joint_moments(joint_load_rows(model), model.R_des, rotor_p, Qt2, 2)
    np.testing.assert_allclose(J @ dF, A1 @ F_root, atol=1e-10)


@hyp
@given(st.sampled_from([3, 4, 6]), st.integers(0, 2 ** 31))
def test_internal_joint_torques_against_the_segment_oracle(n, seed):
    model = MODELS[n]
    rng = np.random.default_rng(seed)
    phi, theta, Qt2, rotor_p = _random_pose(model, rng)
    J_int = internal_joint_torque_map(joint_load_rows(model), model.R_des, rotor_p, Qt2, 2)
    for _ in range(3):
        dF = rng.normal(size=2 * n)
        np.testing.assert_allclose(J_int @ dF, _oracle_internal_torques(model, Qt2, dF), atol=1e-9)


def test_internal_forces_load_the_joints_by_their_static_moments():
    """A dF in the null space of Q~' (internal forces: no rigid-body acceleration) loads the joints by its static
    moments alone (eq 90), and the rigid share is D times the realised wrench."""
    model = MODELS[4]
    rng = np.random.default_rng(7)
    phi, theta, Qt2, rotor_p = _random_pose(model, rng)
    rows = joint_load_rows(model)
    J_int = internal_joint_torque_map(rows, model.R_des, rotor_p, Qt2, 2)
    J_rot = rotor_joint_moments(rows, model.R_des, rotor_p, Qt2, 2)
    _, _, Vt = np.linalg.svd(Qt2)
    for z in Vt[6:]:                         # the 2N - 6 internal-force directions
        np.testing.assert_allclose(J_int @ z, J_rot @ z, atol=1e-12)
    D = rows[:, 6:]
    np.testing.assert_allclose(J_rot - J_int, D @ Qt2, atol=1e-12)


def _kkt(Q, J, dw, mu):
    """numpy: the stationarity and constraint rows of min dF^T (E + mu J^T J) dF s.t. Q dF = dw."""
    nc = Q.shape[1]
    H = np.eye(nc) + mu * J.T @ J
    K = np.block([[2 * H, Q.T], [Q, np.zeros((Q.shape[0], Q.shape[0]))]])
    return np.linalg.lstsq(K, np.r_[np.zeros(nc), dw], rcond=1e-13)[0][:nc]


def test_closed_form_one_row():
    """x1 + x2 = d, joint load x1: min x1^2 + x2^2 + mu x1^2 gives x1 = d / (2 + mu), x2 = d (1 + mu) / (2 + mu)."""
    Q = np.array([[1.0, 1.0]])
    J = np.array([[1.0, 0.0]])
    for mu in (0.0, 0.5, 3.0, 100.0):
        d = 1.7
        np.testing.assert_allclose(joint_aware_increment(Q, J, np.array([d]), mu),
                                   [d / (2 + mu), d * (1 + mu) / (2 + mu)], rtol=1e-11)   # linalg's 1e-12 ridge


@hyp
@given(st.sampled_from([3, 4, 6]), st.sampled_from([1.0, 30.0, 1000.0]), st.integers(0, 2 ** 31))
def test_increment_realises_dw_with_no_more_joint_torque(n, mu, seed):
    model = MODELS[n]
    rng = np.random.default_rng(seed)
    phi, theta, Qt2, rotor_p = _random_pose(model, rng)
    J_int = internal_joint_torque_map(joint_load_rows(model), model.R_des, rotor_p, Qt2, 2)
    dw = rng.normal(size=6) * np.r_[1.0, 1.0, 1.0, 0.1, 0.1, 0.1]
    paper = np.linalg.pinv(Qt2) @ dw
    dF = joint_aware_increment(Qt2, J_int, dw, mu)
    # the kernels' Cholesky solves carry a 1e-12 ridge (linalg.cholesky_solve): relative error ~ 1e-12 cond^2
    tol = max(1e-9, 1e-11 * np.linalg.cond(Qt2) ** 2) * (1 + np.linalg.norm(dF))
    np.testing.assert_allclose(dF, _kkt(Qt2, J_int, dw, mu), atol=tol)
    np.testing.assert_allclose(Qt2 @ dF, Qt2 @ paper, atol=tol)
    assert np.linalg.norm(J_int @ dF) <= np.linalg.norm(J_int @ paper) * (1 + 1e-9) + tol
    if n == 3:      # 6 unknowns for 6 rows: no freedom, the paper's increment
        np.testing.assert_allclose(dF, paper, atol=tol)
    # off: the same call as eq 65 (bit for bit)
    assert np.array_equal(joint_aware_increment(Qt2, J_int, dw, 0.0), al.min_norm_solve(Qt2, dw))


def _run(model, w_des, w_tr, cfg, rows=None):
    n = model.n
    a = model.arrays
    out = [np.zeros(n) for _ in range(5)]
    info = np.zeros(N_INFO)
    big = np.full(n, 1e6)
    args = (ts.METHOD_PROPOSED, w_des, w_tr, np.zeros(3), model.cog_root, model.link_R_root, model.link_o_root,
            model.s_fixed, a.total_mass, a.gimbal, model.R_des, np.zeros(n), np.zeros(n), np.zeros((n, 3)), cfg,
            -big, big, -big, big, np.zeros(N_SING), *out, info)
    if rows is None:
        allocate(*args)
    else:
        allocate(*args, rows)
    return (*out, info)


def _hover_case(model, rng):
    n = model.n
    model.update(rng.uniform(-1.2, 1.2, model.desc.n_joints), np.zeros(n), np.zeros(n),
                 rot_from_rpy(*rng.uniform(-0.3, 0.3, 3)))
    w_tr = np.r_[0.0, 0.0, model.mass * model.desc.gravity, 0.0, 0.0, 0.0]
    return w_tr, w_tr + np.r_[rng.normal(0, 0.5, 3), rng.normal(0, 0.05, 3)]


@pytest.mark.parametrize("n", [4, 6])
def test_allocate_off_is_bit_identical(n):
    model = MODELS[n]
    rng = np.random.default_rng(11)
    for _ in range(5):
        w_tr, w_des = _hover_case(model, rng)
        cfg = default_cfg(ALLOC_S2_JOINT=0.0)
        base = _run(model, w_des, w_tr, cfg)
        for rows in (joint_load_rows(model), tick_joint_rows(model, cfg, ts.CFG_S2_JOINT)):
            for x, y in zip(base, _run(model, w_des, w_tr, cfg, rows)):
                assert np.array_equal(x, y)
        # on, but without the rows (a caller that passes none): the paper's increment too
        cfg_on = default_cfg(ALLOC_S2_JOINT=100.0)
        for x, y in zip(base, _run(model, w_des, w_tr, cfg_on)):
            assert np.array_equal(x, y)


@pytest.mark.parametrize("n", [3, 4, 6])
@pytest.mark.parametrize("gain", [0.0, 1.5])
def test_allocate_on_realises_the_same_wrench_with_lower_joint_torque(n, gain):
    """Stage 2 with the joint-aware increment reaches the same w_2 (w_des, or the bounded share of ALLOC_S2_GAIN)
    and its increment's internal joint torques (INFO_S2_JOINT_LOAD) are at most the paper's increment's."""
    model = MODELS[n]
    rng = np.random.default_rng(5 + n)
    for _ in range(4):
        w_tr, w_des = _hover_case(model, rng)
        kw = dict(SING_ENABLE=0, ALLOC_SR_ENABLE=0, ALLOC_S2_GAIN=gain, ALLOC_TOL=1e-9, ALLOC_ITER_MAX=30)
        lam0, phi0, th0, lam_tr, th_tr, info0 = _run(model, w_des, w_tr, default_cfg(ALLOC_S2_JOINT=0.0, **kw))
        model.update(model.q, phi0, th_tr, model.R_des)       # the joint rows at the stage-1 geometry
        rows = joint_load_rows(model)
        lam, phi, th, _, _, info = _run(model, w_des, w_tr, default_cfg(ALLOC_S2_JOINT=100.0, **kw), rows)
        assert np.array_equal(phi, phi0)                      # the rolls stay stage 1's
        np.testing.assert_allclose(achieved(model, lam, phi, th), achieved(model, lam0, phi0, th0), atol=1e-6)
        assert info[ts.INFO_RESIDUAL_REFINED] <= 1e-9 and info0[ts.INFO_RESIDUAL_REFINED] <= 1e-9
        assert info[ts.INFO_S2_WITHHELD] == info0[ts.INFO_S2_WITHHELD]
        a = model.arrays
        Qt2, rotor_p = al.roll_fixed_map_and_points(model.link_R_root, model.link_o_root, model.s_fixed,
                                                    a.total_mass, a.gimbal, model.R_des, phi0, th_tr)
        J_int = internal_joint_torque_map(rows, model.R_des, rotor_p, Qt2, 2)
        w2 = al.conditioned_stage2_wrench(w_des, w_tr, model.link_R_root, model.link_o_root, model.s_fixed,
                                          a.total_mass, a.gimbal, model.R_des, phi0, th_tr, gain)
        paper_load = np.linalg.norm(J_int @ al.min_norm_solve(Qt2, w2 - w_tr))
        assert info[ts.INFO_S2_JOINT_LOAD] <= paper_load * (1 + 1e-9) + 1e-12
        assert info0[ts.INFO_S2_JOINT_LOAD] == 0.0


def test_tick_rows_shapes():
    """The rows of every joint when on (quad 6, hex 10), an empty table when off."""
    cfg = default_cfg(ALLOC_S2_JOINT=10.0)
    assert tick_joint_rows(MODELS[4], cfg, ts.CFG_S2_JOINT).shape == (6, N_JR)
    assert tick_joint_rows(MODELS[6], cfg, ts.CFG_S2_JOINT).shape == (10, N_JR)
    assert tick_joint_rows(MODELS[4], default_cfg(ALLOC_S2_JOINT=0.0), ts.CFG_S2_JOINT).shape == (0, N_JR)


def _free_maps(model, phi, theta):
    a = model.arrays
    return al.free_map_at(model.link_R_root, model.link_o_root, model.s_fixed, a.total_mass, a.gimbal, model.R_des,
                          phi, theta)


def _embedding(phi):
    """B of Q~' = Q~ B: blockdiag(R_x(phi_i) [e_x e_z])."""
    n = phi.shape[0]
    B = np.zeros((3 * n, 2 * n))
    for i in range(n):
        B[3 * i:3 * i + 3, 2 * i:2 * i + 2] = _rx(phi[i])[:, [0, 2]]
    return B


def _bound_oracle(Qt, Qt2, Jf, J2, dw, gain, mu):
    """numpy SVDs: whiten by the free map's least-cost metric, floor the singular values at 1/gain."""
    Hf = np.eye(Qt.shape[1]) + mu * Jf.T @ Jf
    G = Qt @ np.linalg.solve(Hf, Qt.T)
    ev, U = np.linalg.eigh(G)
    W = U @ np.diag(1.0 / np.sqrt(ev)) @ U.T
    L = np.linalg.cholesky(np.eye(Qt2.shape[1]) + mu * J2.T @ J2)
    A = W @ Qt2 @ np.linalg.inv(L).T
    Ua, Sa, Vta = np.linalg.svd(A, full_matrices=False)
    return np.linalg.inv(L).T @ (Vta.T @ ((Ua.T @ (W @ dw)) / np.maximum(Sa, 1.0 / gain)))


@hyp
@given(st.sampled_from([4, 6]), st.sampled_from([1.5, 3.0]), st.sampled_from([1.0, 100.0]), st.integers(0, 2 ** 31))
def test_joint_aware_bound_against_the_oracle(n, gain, mu, seed):
    model = MODELS[n]
    rng = np.random.default_rng(seed)
    phi, theta, Qt2, rotor_p = _random_pose(model, rng)
    rows = joint_load_rows(model)
    Qt = _free_maps(model, phi, theta)
    J2 = internal_joint_torque_map(rows, model.R_des, rotor_p, Qt2, 2)
    Jf = internal_joint_torque_map(rows, model.R_des, rotor_p, Qt, 3)
    B = _embedding(phi)
    np.testing.assert_allclose(Qt @ B, Qt2, atol=1e-12)          # the fixed-roll forces are free ones ...
    np.testing.assert_allclose(Jf @ B, J2, atol=1e-12)           # ... with the same joint torques
    dw = rng.normal(size=6) * np.r_[1.0, 1.0, 1.0, 0.1, 0.1, 0.1]
    dF = joint_aware_conditioned_increment(Qt, Qt2, Jf, J2, dw, gain, mu)
    np.testing.assert_allclose(dF, _bound_oracle(Qt, Qt2, Jf, J2, dw, gain, mu), atol=1e-8 * (1 + np.linalg.norm(dF)))
    # the cost never exceeds gain^2 times the free map's least cost for the whole dw
    cost = dF @ dF + mu * np.sum((J2 @ dF) ** 2)
    free_cost = dw @ np.linalg.solve(Qt @ np.linalg.solve(np.eye(3 * n) + mu * Jf.T @ Jf, Qt.T), dw)
    assert cost <= gain ** 2 * free_cost * (1 + 1e-8)
    # and dF is the least-cost increment for the share it realises
    np.testing.assert_allclose(dF, joint_aware_increment(Qt2, J2, Qt2 @ dF, mu), atol=1e-8 * (1 + np.linalg.norm(dF)))


def test_joint_aware_bound_at_small_mu_is_the_force_bound():
    model = MODELS[4]
    rng = np.random.default_rng(2)
    phi, theta, Qt2, rotor_p = _random_pose(model, rng)
    rows = joint_load_rows(model)
    Qt = _free_maps(model, phi, theta)
    J2 = internal_joint_torque_map(rows, model.R_des, rotor_p, Qt2, 2)
    Jf = internal_joint_torque_map(rows, model.R_des, rotor_p, Qt, 3)
    dw = np.array([0.4, -0.3, 0.2, 0.05, -0.02, 0.04])
    np.testing.assert_allclose(joint_aware_conditioned_increment(Qt, Qt2, Jf, J2, dw, 1.5, 1e-9),
                               al.conditioned_increment(Qt, Qt2, dw, 1.5), atol=1e-7)


def test_allocate_joint_bound_realises_its_share():
    """ALLOC_S2_JBOUND = 1 in allocate: stage 2 converges on w_2 = w_tr + Q~' dF of the joint-aware bound, and
    INFO_S2_WITHHELD is what the command misses of w_des."""
    model = MODELS[4]
    rng = np.random.default_rng(21)
    for _ in range(4):
        w_tr, w_des = _hover_case(model, rng)
        kw = dict(SING_ENABLE=0, ALLOC_SR_ENABLE=0, ALLOC_S2_GAIN=1.5, ALLOC_TOL=1e-9, ALLOC_ITER_MAX=30,
                  ALLOC_S2_JOINT=100.0)
        lam0, phi0, th0, lam_tr, th_tr, _ = _run(model, w_des, w_tr, default_cfg(**kw))
        model.update(model.q, phi0, th_tr, model.R_des)
        rows = joint_load_rows(model)
        lam, phi, th, _, _, info = _run(model, w_des, w_tr, default_cfg(ALLOC_S2_JBOUND=1, **kw), rows)
        got = achieved(model, lam, phi, th)
        assert info[ts.INFO_RESIDUAL_REFINED] <= 1e-9
        np.testing.assert_allclose(np.linalg.norm(w_des - got), info[ts.INFO_S2_WITHHELD], atol=1e-6)
