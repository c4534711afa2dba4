"""Stage 2 with a bounded force change (ALLOC_S2_GAIN, beyond the paper; docs/gyro_bands.md sec. 6): the kernel
against an independent numpy SVD oracle, the bound over random poses, the paper's form where the fixed-roll map is
well conditioned, and the rhombus pose, where the paper's stage 2 needs up to ~40x the free map's force per unit
D term and the bounded one at most ALLOC_S2_GAIN times it."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from flightstack.analysis.d_term_path import vectored_force_map
from flightstack.control import allocation as al, two_stage as ts
from flightstack.control.linalg import symmetric_eigen
from flightstack.model.robot_model import RobotModel
from params.frames import rot_from_rpy
from params.robot_description import chain_description, load_description

from .test_control_allocation import run
from .test_control_strategies import default_cfg, hover

QUAD = load_description()
MODELS = {4: RobotModel(QUAD), 6: RobotModel(chain_description(6))}
hyp = settings(max_examples=30, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


def _maps(model, phi, theta):
    a = model.arrays
    args = (model.link_R_root, model.link_o_root, model.s_fixed, a.total_mass, a.gimbal, model.R_des)
    return vectored_force_map(*args, phi, theta), al.roll_fixed_map(*args, phi, theta)


def _oracle(Qt, Qt2, dw, gain_max):
    """numpy: whiten by the free map (SVD), floor the whitened fixed-roll map's singular values at 1/gain_max."""
    U, S, _ = np.linalg.svd(Qt, full_matrices=False)
    W = U @ np.diag(1.0 / S) @ U.T
    Ua, Sa, Vta = np.linalg.svd(W @ Qt2, full_matrices=False)
    return Vta.T @ ((Ua.T @ (W @ dw)) / np.maximum(Sa, 1.0 / gain_max))


def _random_pose(model, rng):
    n = model.n
    model.update(rng.uniform(-1.2, 1.2, model.desc.n_joints), np.zeros(n), np.zeros(n),
                 rot_from_rpy(*rng.uniform(-0.3, 0.3, 3)))
    return rng.uniform(-1.5, 1.5, n), rng.uniform(-1.2, 1.2, n)


def test_symmetric_eigen_against_numpy():
    rng = np.random.default_rng(3)
    for _ in range(50):
        B = rng.normal(size=(6, 8)) * rng.uniform(0.01, 10.0, 8)
        A = B @ B.T
        ev, V = symmetric_eigen(A)
        np.testing.assert_allclose(V @ np.diag(ev) @ V.T, A, atol=1e-12 * np.abs(A).max())
        np.testing.assert_allclose(V.T @ V, np.eye(6), atol=1e-13)
        np.testing.assert_allclose(np.sort(ev), np.linalg.eigvalsh(A), rtol=1e-9, atol=1e-12 * ev.max())


@hyp
@given(st.sampled_from([4, 6]), st.sampled_from([1.5, 2.0, 4.0]), st.integers(0, 2 ** 31))
def test_conditioned_increment_matches_the_oracle_and_bounds_the_force(n, gain, seed):
    model = MODELS[n]
    rng = np.random.default_rng(seed)
    phi, theta = _random_pose(model, rng)
    Qt, Qt2 = _maps(model, phi, theta)
    dw = rng.normal(size=6) * np.r_[1.0, 1.0, 1.0, 0.1, 0.1, 0.1]
    dF = al.conditioned_increment(Qt, Qt2, dw, gain)
    np.testing.assert_allclose(dF, _oracle(Qt, Qt2, dw, gain), atol=1e-9 * (1.0 + np.linalg.norm(dF)))
    assert np.linalg.norm(dF) <= gain * np.linalg.norm(np.linalg.pinv(Qt) @ dw) * (1 + 1e-9)
    # the paper's form when the bound is off
    np.testing.assert_allclose(al.conditioned_increment(Qt, Qt2, dw, 0.0), np.linalg.pinv(Qt2) @ dw, atol=1e-9)


def test_well_conditioned_directions_are_the_papers_increment():
    """Where every whitened singular value is >= 1/gain_max, the bounded increment is eq 65's Q~'^# dw exactly."""
    model = MODELS[4]
    model.update(np.array(QUAD.pose("normal").q), np.zeros(4), np.zeros(4))
    phi, theta = np.zeros(4), np.zeros(4)
    Qt, Qt2 = _maps(model, phi, theta)
    dw = np.array([0.3, -0.2, 0.5, 0.02, -0.03, 0.04])
    gain = default_cfg()[ts.CFG_S2_GAIN]                # 1/s_min = sqrt(2) here: below the default bound
    np.testing.assert_allclose(al.conditioned_increment(Qt, Qt2, dw, gain), np.linalg.pinv(Qt2) @ dw, atol=1e-10)


def _rolled_forces(lam, theta):
    return np.ravel(np.c_[lam * np.sin(theta), lam * np.cos(theta)])


def _settled_rhombus(cfg):
    """The rhombus pose with the stage-1 rolls of its hover (a few ticks to settle the CoG shift of the gimbals)."""
    p = QUAD.pose("rhombus")
    m = RobotModel(QUAD).update(np.array(p.q), np.zeros(4), np.zeros(4))
    m.set_pose_attitude(tuple(p.body_rpy))
    w = hover(m)
    phi, th = np.zeros(4), np.zeros(4)
    for _ in range(4):
        _, phi, th, _, _, _ = run(ts.METHOD_PROPOSED, m, w, w, phi0=phi, theta0=th, cfg=cfg)
        m.update(m.q, phi, th, m.R_des)
    return m, w, phi, th


@pytest.mark.parametrize("axis", [1, 3, 5])        # fy, tau_x, tau_z: the rhombus's poorly conditioned components
def test_rhombus_force_per_d_term_is_bounded_by_the_free_maps(axis):
    """docs/gyro_bands.md sec. 3: with the rolls fixed at +-pi/2 (rhombus), the paper's stage 2 needs 26-41x the
    free map's force change per unit D term of fy, tau_x, tau_z; with ALLOC_S2_GAIN (its default) at most that
    multiple, in the full allocation (Gauss-Newton steps included). The withheld part is reported and counted in
    the residual."""
    bound = default_cfg()[ts.CFG_S2_GAIN]
    assert bound > 0.0                                  # the default is the bounded stage 2
    for gain, check in ((0.0, lambda r: r > 10.0), (None, lambda r: r <= bound * 1.02)):
        cfg = default_cfg(SING_ENABLE=0, ALLOC_SR_ENABLE=0) if gain is None else \
            default_cfg(SING_ENABLE=0, ALLOC_SR_ENABLE=0, ALLOC_S2_GAIN=gain)
        m, w, phi, th = _settled_rhombus(cfg)
        Qt, _ = _maps(m, phi, th)
        dw = np.zeros(6)
        dw[axis] = 0.02
        lam, _, th2, lam_tr, th_tr, info = run(ts.METHOD_PROPOSED, m, w + dw, w, phi0=phi, theta0=th, cfg=cfg)
        ratio = np.linalg.norm(_rolled_forces(lam, th2) - _rolled_forces(lam_tr, th_tr)) / \
            np.linalg.norm(np.linalg.pinv(Qt) @ dw)
        assert check(ratio), (gain, ratio)
        if gain is None:
            assert info[ts.INFO_S2_WITHHELD] > 0.5 * 0.02          # most of this D term is withheld ...
            assert info[ts.INFO_RESIDUAL] == pytest.approx(info[ts.INFO_S2_WITHHELD], rel=0.05)   # ... and reported
        else:
            assert info[ts.INFO_S2_WITHHELD] == 0.0 and info[ts.INFO_RESIDUAL] < 1e-6


def test_bounded_stage2_keeps_the_command_continuous_at_w_des_equal_w_tr():
    """No D term, nothing to bound: the stage-1 command is returned (sec. 3.2's continuity)."""
    cfg = default_cfg(SING_ENABLE=0, ALLOC_SR_ENABLE=0)
    m, w, phi, th = _settled_rhombus(cfg)
    lam, _, th2, lam_tr, th_tr, info = run(ts.METHOD_PROPOSED, m, w, w, phi0=phi, theta0=th, cfg=cfg)
    np.testing.assert_allclose(lam, lam_tr, atol=1e-9)
    np.testing.assert_allclose(th2, th_tr, atol=1e-9)
    assert info[ts.INFO_S2_WITHHELD] == 0.0


def test_a_wrench_the_free_map_cannot_make_is_withheld_not_amplified():
    """Rotors on one line (rank-5 free map: no torque about the line): that component of dw is withheld, the rest
    realised as the oracle does on the free map's range; the force stays bounded."""
    n = 4
    rng = np.random.default_rng(7)
    x = np.linspace(-0.5, 0.5, n)
    Qt = np.zeros((6, 3 * n))
    for i in range(n):
        p = np.array([x[i], 0.0, 0.0])
        P = np.array([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])
        Qt[:3, 3 * i:3 * i + 3] = np.eye(3)
        Qt[3:, 3 * i:3 * i + 3] = P
    B = np.zeros((3 * n, 2 * n))
    for i in range(n):
        a = rng.uniform(-1, 1)
        B[3 * i:3 * i + 3, 2 * i:2 * i + 2] = np.array([[1, 0], [0, -np.sin(a)], [0, np.cos(a)]])
    Qt2 = Qt @ B
    dw = np.array([0.1, 0.2, 0.3, 0.05, 0.02, -0.03])          # tau_x = 0.05 about the rotors' line
    dF = al.conditioned_increment(Qt, Qt2, dw, 1.5)
    assert np.all(np.isfinite(dF))
    assert (Qt2 @ dF)[3] == pytest.approx(0.0, abs=1e-9)       # the impossible torque is withheld
    assert np.linalg.norm(dF) <= 1.5 * np.linalg.norm(np.linalg.pinv(Qt, rcond=1e-9) @ dw) * (1 + 1e-9)
