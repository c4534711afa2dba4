"""The joint rows and rotor moments of the joint-load-aware stage 2 (issue 11 item 4: the tick's cost) written
without per-call allocations: bit for bit their previous allocating forms (kept below as the oracle, verbatim but
for the names) on random poses of the quad, hex and tri, with payload extras."""
import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st
from numba import njit

from flightstack.control import allocation as al
from flightstack.control.joint_load import JR_AXIS, JR_POINT, JR_RIGID, _inv3, joint_load_rows, rotor_joint_moments
from flightstack.model import kinematics as kin
from flightstack.model.arrays import G_PITCH_MASS, G_ROLL_MASS
from flightstack.model.robot_model import RobotModel
from params.frames import rot_from_rpy
from params.robot_description import MassBody, Payload, load_description

MODELS = {3: RobotModel(load_description("params/robots/dragon_tri.yaml")), 4: RobotModel(load_description()),
          6: RobotModel(load_description("params/robots/dragon_hex.yaml"))}
hyp = settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


# ---------------------------------------------------------------- the previous forms (a9f21db), the oracle
@njit
def _previous_rotated_inertia(R, inertia):
    """R I R^T."""
    return kin.mm(kin.mm(R, inertia), R.T.copy())


@njit
def _previous_add_segment(coef_a, coef_alpha, ax, o, cog, m, c, I_root):
    """One segment's share of the moment about the axis ax through o that following (a, alpha) needs:
    ax . M_s = a . (m h) + alpha . (I_s ax + m r x h), h = ax x (c - o), r = c - cog (root coordinates; I_root the
    segment's inertia about its CoM in root coordinates)."""
    if m == 0.0:
        return
    h = kin.cross3(ax, c - o)
    rh = kin.cross3(c - cog, h)
    Iax = kin.mv(I_root, ax)
    for r in range(3):
        coef_a[r] += m * h[r]
        coef_alpha[r] += Iax[r] + m * rh[r]


@njit
def previous_rows_kernel(joint_offset, link_mass, link_com, link_inertia, joint_mass, joint_com, joint_inertia,
                           extra_link, extra_mass, extra_com, extra_inertia, gimbal, roll_inertia, pitch_inertia,
                           total_mass, phi, theta, R_des, link_R, link_o, joint_R, joint_o, roll_c, pitch_c,
                           inertia_cog, cog, rows):
    """Per joint (rows [2(N-1), N_JR]): axis, axis point and the rigid-body share D (module docstring), from one
    model snapshot (the segments as kinematics.inertia_about_cog lumps them; the gimbal modules at (phi, theta)).
    The inter-joint segment j moves with joint j's pitch but not its yaw (jacobians.point_jacobian). Every
    segment's CoM and rotated inertia are formed once, then summed per joint."""
    n = link_R.shape[0]
    nx, nij = extra_mass.shape[0], joint_mass.shape[0]
    I_inv = _inv3(inertia_cog)
    seg_c = np.zeros((3 * n + nx + nij, 3))
    seg_I = np.zeros((3 * n + nx + nij, 3, 3))
    for i in range(n):
        seg_c[3 * i] = link_o[i] + kin.mv(link_R[i], link_com[i])
        seg_I[3 * i] = _previous_rotated_inertia(link_R[i], link_inertia[i])
        RG = kin.mm(link_R[i], kin.rot_x(phi[i]))
        seg_c[3 * i + 1] = roll_c[i]
        seg_I[3 * i + 1] = _previous_rotated_inertia(RG, roll_inertia[i])
        seg_c[3 * i + 2] = pitch_c[i]
        seg_I[3 * i + 2] = _previous_rotated_inertia(kin.mm(RG, kin.rot_y(theta[i])), pitch_inertia[i])
    for k in range(nx):
        li = extra_link[k]
        seg_c[3 * n + k] = link_o[li] + kin.mv(link_R[li], extra_com[k])
        seg_I[3 * n + k] = _previous_rotated_inertia(link_R[li], extra_inertia[k])
    for k in range(nij):
        seg_c[3 * n + nx + k] = joint_o[k] + kin.mv(joint_R[k], joint_com[k])
        seg_I[3 * n + nx + k] = _previous_rotated_inertia(joint_R[k], joint_inertia[k])
    for jj in range(2 * (n - 1)):
        j, is_yaw = jj // 2, jj % 2 == 1
        Rj = joint_R[j]
        if is_yaw:
            ax = Rj[:, 2].copy()
            o = joint_o[j] + Rj[:, 0] * joint_offset[j]
        else:
            ax = Rj[:, 1].copy()
            o = joint_o[j].copy()
        ca = np.zeros(3)
        cw = np.zeros(3)
        for i in range(j + 1, n):       # links beyond joint j (with their gimbal modules and extras)
            _previous_add_segment(ca, cw, ax, o, cog, link_mass[i], seg_c[3 * i], seg_I[3 * i])
            _previous_add_segment(ca, cw, ax, o, cog, gimbal[i, G_ROLL_MASS], seg_c[3 * i + 1], seg_I[3 * i + 1])
            _previous_add_segment(ca, cw, ax, o, cog, gimbal[i, G_PITCH_MASS], seg_c[3 * i + 2], seg_I[3 * i + 2])
        for k in range(nx):
            if extra_link[k] > j:
                _previous_add_segment(ca, cw, ax, o, cog, extra_mass[k], seg_c[3 * n + k], seg_I[3 * n + k])
        for k in range(nij):
            if k > j or (k == j and not is_yaw):
                _previous_add_segment(ca, cw, ax, o, cog, joint_mass[k], seg_c[3 * n + nx + k], seg_I[3 * n + nx + k])
        # a = R_des^T df / M, alpha = R_des^T I_cog^-1 dtau ({CoG} wrench, I_cog symmetric)
        da = kin.mv(R_des, ca)
        dw = kin.mv(I_inv, kin.mv(R_des, cw))
        for r in range(3):
            rows[jj, JR_AXIS + r] = ax[r]
            rows[jj, JR_POINT + r] = o[r]
            rows[jj, JR_RIGID + r] = da[r] / total_mass
            rows[jj, JR_RIGID + 3 + r] = dw[r]


@njit
def previous_rotor_joint_moments(rows, R_des, rotor_p, Qmap, cols_per_rotor):
    """J_rot [2(N-1), K N]: moment about joint j's axis of a unit force along column c of a force map Qmap
    (Q~' of eq 69 with 2 columns per rotor, or Q~ of eq 49 with 3), applied at rotor c // cols_per_rotor, when that
    rotor is beyond joint j. The column's direction is Qmap's force rows ({CoG}) rotated back to root
    coordinates; rotor_p in root coordinates."""
    nj = rows.shape[0]
    nc = Qmap.shape[1]
    J = np.zeros((nj, nc))
    for jj in range(nj):
        j = jj // 2
        ax = rows[jj, JR_AXIS:JR_AXIS + 3].copy()
        o = rows[jj, JR_POINT:JR_POINT + 3].copy()
        for c in range(nc):
            i = c // cols_per_rotor
            if i <= j:
                continue
            d = kin.mtv(R_des, Qmap[0:3, c].copy())
            h = kin.cross3(ax, rotor_p[i] - o)          # a . ((p - o) x d) = d . (a x (p - o))
            J[jj, c] = d[0] * h[0] + d[1] * h[1] + d[2] * h[2]
    return J


def previous_rows(model):
    a = model.arrays
    rows = np.zeros((max(2 * (model.n - 1), 0), 12))
    previous_rows_kernel(a.joint_offset, a.link_mass, a.link_com, a.link_inertia, a.joint_mass, a.joint_com,
                         a.joint_inertia, a.extra_link, a.extra_mass, a.extra_com, a.extra_inertia, a.gimbal,
                         a.roll_inertia, a.pitch_inertia, a.total_mass, model.phi, model.theta, model.R_des,
                         model.link_R_root, model.link_o_root, model.joint_R_root, model.joint_o_root,
                         model.roll_c_root, model.pitch_c_root, model.inertia, model.cog_root, rows)
    return rows


def _pose(model, rng):
    n = model.n
    phi, theta = rng.uniform(-1.5, 1.5, n), rng.uniform(-1.5, 1.5, n)
    model.update(rng.uniform(-1.5, 1.5, model.desc.n_joints), phi, theta, rot_from_rpy(*rng.uniform(-0.6, 0.6, 3)))
    return phi, theta


@hyp
@given(st.sampled_from([3, 4, 6]), st.integers(0, 2 ** 31))
def test_rows_bit_for_bit(n, seed):
    model = MODELS[n]
    _pose(model, np.random.default_rng(seed))
    new, old = joint_load_rows(model), previous_rows(model)
    assert new.shape == old.shape and new.tobytes() == old.tobytes()


@hyp
@given(st.sampled_from([3, 4, 6]), st.integers(0, 2 ** 31), st.sampled_from([2, 3]))
def test_rotor_moments_bit_for_bit(n, seed, cols_per_rotor):
    """Both force maps the allocation passes (Q~' of eq 69, 2 columns per rotor; Q~ of eq 49, 3)."""
    model = MODELS[n]
    rng = np.random.default_rng(seed)
    phi, theta = _pose(model, rng)
    a = model.arrays
    args = (model.link_R_root, model.link_o_root, model.s_fixed, a.total_mass, a.gimbal, model.R_des)
    Q2, rotor_p = al.roll_fixed_map_and_points(*args, phi, theta)
    Q = Q2 if cols_per_rotor == 2 else rng.normal(size=(6, 3 * n))
    rows = joint_load_rows(model)
    new = rotor_joint_moments(rows, model.R_des, rotor_p, Q, cols_per_rotor)
    old = previous_rotor_joint_moments(rows, model.R_des, rotor_p, Q, cols_per_rotor)
    assert new.tobytes() == old.tobytes()


def test_rows_with_payload_extras_bit_for_bit():
    """Payloads on two links (a grasped object, Alg. 2) take the extras' loop, beyond and before each joint."""
    model = RobotModel(load_description())
    before = model.arrays.extra_mass.shape[0]
    model.attach_payload(Payload("box", model.n - 1, MassBody(0.32, (0.45, 0.01, -0.02), (2e-3, 3e-3, 4e-3, 1e-4, 0.0, -2e-4))))
    model.attach_payload(Payload("tool", 1, MassBody(0.1, (0.1, -0.02, 0.03), (1e-4, 2e-4, 1e-4, 0.0, 1e-5, 0.0))))
    assert model.arrays.extra_mass.shape[0] == before + 2
    rng = np.random.default_rng(5)
    for _ in range(30):
        _pose(model, rng)
        assert joint_load_rows(model).tobytes() == previous_rows(model).tobytes()
