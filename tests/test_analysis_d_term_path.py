"""The D-term force gains of the two allocations (flightstack/analysis/d_term_path.py): the fixed-roll map against
its construction from the free one, the gain ordering over random poses, a closed form, and the figure of the
mid-transformation pose that docs/gyro_bands.md reports."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from flightstack.analysis.d_term_path import (
    d_term_force_gains,
    min_norm_gains,
    model_d_term_force_gains,
    vectored_force_map,
)
from flightstack.control.allocation import roll_fixed_map, rough_allocation
from flightstack.model.robot_model import RobotModel
from params.frames import rot_from_rpy
from params.robot_description import chain_description, load_description

QUAD = load_description()
MODELS = {4: RobotModel(QUAD), 6: RobotModel(chain_description(6))}
hyp = settings(max_examples=30, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


def _pose(model, rng):
    n = model.n
    q = rng.uniform(-1.2, 1.2, model.desc.n_joints)
    model.update(q, np.zeros(n), np.zeros(n), rot_from_rpy(*rng.uniform(-0.3, 0.3, 3)))
    return rng.uniform(-1.2, 1.2, n), rng.uniform(-1.2, 1.2, n)


def _args(model):
    a = model.arrays
    return model.link_R_root, model.link_o_root, model.s_fixed, a.total_mass, a.gimbal, model.R_des


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@settings(max_examples=30, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from([4, 6]), st.integers(0, 2 ** 31))
def test_fixed_roll_map_is_the_free_map_on_the_rolled_x_z_forces(n, seed):
    """Eq 69 from eq 49 (independent numpy construction): Q~' = Q~ blockdiag(R_x(phi_i) [e_x e_z])."""
    model = MODELS[n]
    phi, theta = _pose(model, np.random.default_rng(seed))
    Qt = vectored_force_map(*_args(model), phi, theta)
    B = np.zeros((3 * n, 2 * n))
    for i in range(n):
        B[3 * i:3 * i + 3, 2 * i:2 * i + 2] = _rx(phi[i])[:, [0, 2]]
    np.testing.assert_allclose(roll_fixed_map(*_args(model), phi, theta), Qt @ B, atol=1e-12)


@hyp
@given(st.sampled_from([4, 6]), st.integers(0, 2 ** 31))
def test_fixing_the_rolls_never_lowers_the_force_per_wrench(n, seed):
    """The fixed-roll forces embed isometrically into the free ones, so min-norm fixed >= min-norm free, per
    component; and each gain is the norm of a force that does produce that unit wrench."""
    model = MODELS[n]
    phi, theta = _pose(model, np.random.default_rng(seed))
    g = d_term_force_gains(*_args(model), phi, theta)
    assert np.all(g["fixed_roll"] >= g["free"] * (1 - 1e-9))
    np.testing.assert_allclose(g["ratio"], g["fixed_roll"] / g["free"])
    Qt = vectored_force_map(*_args(model), phi, theta)
    for k in range(6):
        x = np.linalg.lstsq(Qt, np.eye(6)[k], rcond=None)[0]      # numpy's own minimum-norm solution
        assert np.linalg.norm(x) == pytest.approx(g["free"][k], rel=1e-9)
        np.testing.assert_allclose(Qt @ x, np.eye(6)[k], atol=1e-9)


def test_min_norm_gains_closed_form():
    """Q = [E6 E6]: x = [e_k; e_k] / 2, norm 1/sqrt(2); Q = diag(d): 1/d."""
    np.testing.assert_allclose(min_norm_gains(np.hstack([np.eye(6), np.eye(6)])), np.full(6, 0.5 ** 0.5))
    d = np.array([1.0, 2.0, 4.0, 0.5, 0.25, 8.0])
    np.testing.assert_allclose(min_norm_gains(np.diag(d)), 1.0 / d)


def _hover_angles(model):
    """Stage-1 gimbal angles for the hover wrench of the pose (eqs 45-61)."""
    n = model.n
    w = np.r_[0.0, 0.0, model.mass * QUAD.gravity, 0.0, 0.0, 0.0]
    lam, phi, theta = np.zeros(n), np.zeros(n), np.zeros(n)
    rough_allocation(w, np.zeros(3), model.cog_root, *_args(model)[:5], model.R_des, np.zeros(n), np.zeros(n),
                     np.zeros((n, 3)), -1, 0.0, 1e-9, 30, lam, phi, theta)
    return phi, theta


def test_mid_transformation_pose_needs_several_times_the_force_for_yaw_with_the_rolls_fixed():
    """docs/gyro_bands.md: half-way through `transform` (links 1-2 in line, q1_yaw ~ 0; measured joints of the
    seed-1 flight at t = 39.3 s) stage 2 needs about 3x the force change per Nm of yaw torque and about 4x per N
    of lateral force that the free map needs; in the normal form the yaw gains are equal (the rolls at 0 leave
    each link its pitch direction, which carries the yaw torque)."""
    m = RobotModel(QUAD)
    m.update(np.array([-0.32, -0.12, -0.32, 0.72, 0.0, 1.57]), np.zeros(4), np.zeros(4))
    phi, theta = _hover_angles(m)
    m.update(m.q, phi, theta)
    mid = model_d_term_force_gains(m, phi, theta)["ratio"]
    assert mid[5] > 2.5 and mid[1] > 3.0
    m.update(np.array(QUAD.pose("normal").q), np.zeros(4), np.zeros(4))
    phi, theta = _hover_angles(m)
    m.update(m.q, phi, theta)
    normal = model_d_term_force_gains(m, phi, theta)["ratio"]
    assert normal[5] == pytest.approx(1.0, abs=0.02)


@hyp
@given(st.sampled_from([4, 6]), st.integers(0, 2 ** 31))
def test_whitened_conditioning_bounds_every_component_ratio(n, seed):
    """s_k in [0, 1] (Q~' = Q~ B, B isometric) and max per-component ratio <= 1/s_min."""
    from flightstack.analysis.d_term_path import fixed_roll_conditioning
    model = MODELS[n]
    phi, theta = _pose(model, np.random.default_rng(seed))
    s = fixed_roll_conditioning(*_args(model), phi, theta)
    assert np.all(s <= 1 + 1e-9) and np.all(s >= 0)
    assert np.max(d_term_force_gains(*_args(model), phi, theta)["ratio"]) <= (1 + 1e-9) / s[-1]


def test_conditioning_of_the_poses_of_docs_gyro_bands():
    """docs/gyro_bands.md sec. 6: 1/s_min at the hover rolls of each pose: normal sqrt(2) (the bounded stage 2 with
    its default 1.5 is the paper's there), mid-transformation ~6, rhombus at the rolls +-pi/2 ~43."""
    from flightstack.analysis.d_term_path import fixed_roll_conditioning
    m = RobotModel(QUAD)
    out = {}
    for name, q in (("normal", QUAD.pose("normal").q), ("mid", [-0.32, -0.12, -0.32, 0.72, 0.0, 1.57]),
                    ("rhombus", QUAD.pose("rhombus").q)):
        m.update(np.array(q), np.zeros(4), np.zeros(4))
        if name == "rhombus":
            m.set_pose_attitude(tuple(QUAD.pose("rhombus").body_rpy))
        phi, theta = _hover_angles(m)
        m.update(m.q, phi, theta, m.R_des)
        out[name] = 1.0 / fixed_roll_conditioning(*_args(m), phi, theta)[-1]
    assert out["normal"] == pytest.approx(2 ** 0.5, rel=0.01)
    assert 5.0 < out["mid"] < 7.0
    assert out["rhombus"] > 30.0
