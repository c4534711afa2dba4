"""Stability analysis (Appendices C and D): Routh-Hurwitz against hand-worked arrays and numpy.roots, the polynomial
builders against hand expansions and against time-domain state-space models of the same block equations, eqs
164-165, k' of eq 39, beta against the closed form of eqs 50-52, the k_phi,d boundary against the imaginary-axis
crossing condition D(j w) = 0, and the `dragon analyze stability` command."""
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings, strategies as st

from flightstack.analysis import stability as sa
from flightstack.model.robot_model import RobotModel
from flightstack.parameters import ParameterRegistry
from params.robot_description import description_from_dict, load_description, raw_description
from tools.cli import main as dragon

QUAD = load_description()
hyp = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ------------------------------------------------------------------------------------------ Routh-Hurwitz
def test_routh_third_order_stable_by_hand():
    # (s+1)(s+2)(s+3) = s^3 + 6 s^2 + 11 s + 6; s^1 row: (6*11 - 1*6)/6 = 10
    stable, col = sa.routh_hurwitz([1, 6, 11, 6])
    assert stable and col == pytest.approx([1, 6, 10, 6])
    assert np.all(np.roots([1, 6, 11, 6]).real < 0)


def test_routh_third_order_unstable_by_hand():
    # s^3 + s^2 + 2 s + 8: s^1 row (1*2 - 1*8)/1 = -6 -> two sign changes, two right-half-plane roots
    stable, col = sa.routh_hurwitz([1, 1, 2, 8])
    assert not stable and col == pytest.approx([1, 1, -6, 8])
    assert sa.sign_changes(col) == 2 == np.count_nonzero(np.roots([1, 1, 2, 8]).real > 0)


def test_routh_fifth_order_by_hand():
    # (s+1)^5 = s^5 + 5 s^4 + 10 s^3 + 10 s^2 + 5 s + 1
    # s^3: (5*10 - 10)/5 = 8, (5*5 - 1)/5 = 4.8; s^2: (8*10 - 5*4.8)/8 = 7, 1; s^1: (7*4.8 - 8)/7 = 25.6/7; s^0: 1
    stable, col = sa.routh_hurwitz([1, 5, 10, 10, 5, 1])
    assert stable and col == pytest.approx([1, 5, 8, 7, 25.6 / 7, 1])


def test_routh_special_cases_are_not_stable():
    # zero pivot (s^2 row starts with 0): s^4 + s^3 + 2 s^2 + 2 s + 3 has two right-half-plane roots
    stable, col = sa.routh_hurwitz([1, 1, 2, 2, 3])
    assert not stable and sa.sign_changes(col) == 2 == np.count_nonzero(np.roots([1, 1, 2, 2, 3]).real > 0)
    # all-zero row: (s+1)(s^2+1) and s^4 + 3 s^2 + 2 (roots on the imaginary axis), and a root at s = 0
    for p in ([1, 1, 1, 1], [1, 0, 3, 0, 2], [1, 2, 1, 0]):
        assert not sa.routh_hurwitz(p)[0], p
    # (s+1)(s^2+1): the s^1 row is replaced by the derivative of 1 s^2 + 1 -> 2 s
    assert sa.routh_hurwitz([1, 1, 1, 1])[1] == pytest.approx([1, 1, 2, 1])


def test_routh_normalises_sign_and_leading_zeros_and_rejects_garbage():
    assert sa.routh_hurwitz([-1, -3, -2])[0]            # -(s+1)(s+2)
    assert sa.routh_hurwitz([0, 0, 1, 3, 2])[0]         # leading zeros dropped
    assert sa.routh_hurwitz([1, 2])[0] and not sa.routh_hurwitz([1, -2])[0]
    for bad in ([0, 0], [1, np.nan], [[1, 2], [3, 4]]):
        with pytest.raises(ValueError):
            sa.routh_hurwitz(bad)


@hyp
@given(st.lists(st.floats(-10, 10, allow_nan=False), min_size=1, max_size=7), st.floats(0.1, 5))
def test_routh_agrees_with_numpy_roots(tail, lead):
    coeffs = np.array([lead, *tail])
    r = np.roots(coeffs)
    assume(r.size == 0 or np.min(np.abs(r.real)) > 1e-6 * (1 + np.max(np.abs(r))))   # not near-marginal
    stable, col = sa.routh_hurwitz(coeffs)
    assert stable == bool(np.all(r.real < 0))
    rows, degenerate = sa.routh_array(coeffs)
    if not degenerate:
        assert sa.sign_changes(col) == np.count_nonzero(r.real > 0)


# ------------------------------------------------------------------------------------------ hand-checked D(s)
def test_eq137_and_eq147_expanded_by_hand():
    # k_phi,p = 225, k_phi,d = 21, K_f = (3.6, 0.03, 4): eq 137 = s^5 + 21 s^4 + 225 s^3 + 900 s^2 + 810 s + 6.75
    assert sa.position_conventional_eq137(225, 21, 3.6, 0.03, 4) == pytest.approx([1, 21, 225, 900, 810, 6.75])
    # eq 147: s^4: 21 + 4; s^3: 225 + 4*21 = 309; the rest as eq 137
    assert sa.position_proposed_eq147(225, 21, 3.6, 0.03, 4) == pytest.approx([1, 25, 309, 900, 810, 6.75])


def test_eq163_stable_case_by_hand():
    # k_phi,p = 100, k_phi,d = 20, K_tau = (10, 1, 5), c I_phi = 0.01:
    # s^4: 20 + 5 = 25; s^3: 100 + 20*5 - 0.01*100*10 = 190; s^2: 100 (5 - 0.01*1) = 499; s: 1000; 1: 100
    p = sa.attitude_proposed_eq163(100, 20, 10, 1, 5, 0.01)
    assert p == pytest.approx([1, 25, 190, 499, 1000, 100])
    b1, b2 = (25 * 190 - 499) / 25, (25 * 1000 - 100) / 25          # 170.04, 996
    c1 = (b1 * 499 - 25 * b2) / b1
    d1 = (c1 * b2 - b1 * 100) / c1
    stable, col = sa.routh_hurwitz(p)
    assert stable and col == pytest.approx([1, 25, b1, c1, d1, 100])
    assert np.all(sa.poles(p).real < 0)


def test_conventional_attitude_unstable_case_by_hand():
    # too little servo damping: k_phi,d = 2, k_phi,p = 100, K_tau = (10, 1, 5), c = 0:
    # D = s^5 + 2 s^4 + 100 s^3 + 500 s^2 + 1000 s + 100; s^3 row: (2*100 - 500)/2 = -150, (2*1000 - 100)/2 = 950
    p = sa.attitude_conventional(100, 2, 10, 1, 5, 0.0)
    assert p == pytest.approx([1, 2, 100, 500, 1000, 100])
    c1 = (-150 * 500 - 2 * 950) / -150
    d1 = (c1 * 950 + 150 * 100) / c1
    stable, col = sa.routh_hurwitz(p)
    assert not stable and col == pytest.approx([1, 2, -150, c1, d1, 100])
    assert sa.sign_changes(col) == 2 == np.count_nonzero(sa.poles(p).real > 0)
    # the same gains are stable for the proposed method (the D term bypasses the servo, eq 163)
    assert sa.routh_hurwitz(sa.attitude_proposed_eq163(100, 2, 10, 1, 5, 0.0))[0]


gain = st.floats(0.05, 50)


@hyp
@given(st.floats(10, 1000), st.floats(0.5, 80), gain, gain, gain, st.floats(-0.05, 0.05))
def test_eqs_164_165_are_the_s2_s3_coefficients(kp, kd, ktp, kti, ktd, cI):
    p = sa.attitude_proposed_eq163(kp, kd, ktp, kti, ktd, cI)
    assert p[3] == pytest.approx(sa.a2_eq164(kp, kti, ktd, cI), rel=1e-12, abs=1e-12)
    assert p[2] == pytest.approx(sa.a3_eq165(kp, kd, ktp, ktd, cI), rel=1e-12, abs=1e-12)
    # c = 0: eq 163 is eq 147 with the K_tau gains, and the conventional attitude polynomial is eq 137's
    assert sa.attitude_proposed_eq163(kp, kd, ktp, kti, ktd, 0.0) == pytest.approx(
        sa.position_proposed_eq147(kp, kd, ktp, kti, ktd))
    assert sa.attitude_conventional(kp, kd, ktp, kti, ktd, 0.0) == pytest.approx(
        sa.position_conventional_eq137(kp, kd, ktp, kti, ktd))


@hyp
@given(st.floats(10, 1000), st.floats(0.5, 80), gain, gain, gain, st.floats(1.001, 3.0))
def test_violating_eq164_or_eq165_is_unstable(kp, kd, ktp, kti, ktd, factor):
    """a_2 > 0 and a_3 > 0 are necessary (the paper's remark after eq 163)."""
    cI_a3 = factor * (kd * ktd + kp) / (kp * ktp)              # makes a_3 < 0
    cI_a2 = factor * ktd / kti                                 # makes a_2 < 0
    for cI in (cI_a3, cI_a2):
        p = sa.attitude_proposed_eq163(kp, kd, ktp, kti, ktd, cI)
        assert min(p[2], p[3]) < 0
        assert not sa.routh_hurwitz(p)[0]
        assert np.max(sa.poles(p).real) > 0


# ------------------------------------------------------------------------------------------ state-space oracles
def state_matrix(kind, kp, kd, g_p, g_i, g_d, cI=0.0, inertia=0.37, mass=7.6):
    """Time-domain closed loop of one axis, straight from the block equations (target 0, no external force).
    State [xi = int e, r, r', z, z'] with e = -r, z the servo-filtered quantity k_phi,p / P(s) (eq 130/140/158)."""
    A = np.zeros((5, 5))
    A[0, 1] = -1.0                      # xi' = e = -r
    A[1, 2] = 1.0
    A[3, 4] = 1.0
    if kind == "pos_conv":              # eqs 130-133: F = z, z filters F_des = m (kp e + ki xi + kd e')
        drive = mass * np.array([g_i, -g_p, -g_d, 0, 0])
        A[4] = kp * drive - kp * np.eye(5)[3] - kd * np.eye(5)[4]
        A[2, 3] = 1.0 / mass
    elif kind == "pos_prop":            # eqs 140-142: F = z - m kd r', z filters m (kp e + ki xi)
        drive = mass * np.array([g_i, -g_p, 0, 0, 0])
        A[4] = kp * drive - kp * np.eye(5)[3] - kd * np.eye(5)[4]
        A[2, 3], A[2, 2] = 1.0 / mass, -g_d
    elif kind == "att_prop":            # eqs 152-158: I a'' + cI z'' = z - I kd a', z filters T_tr = I (kp e + ki xi)
        drive = inertia * np.array([g_i, -g_p, 0, 0, 0])
        A[4] = kp * drive - kp * np.eye(5)[3] - kd * np.eye(5)[4]
        A[2] = (np.eye(5)[3] - inertia * g_d * np.eye(5)[2] - cI * A[4]) / inertia
    elif kind == "att_conv":            # conventional: T = z filters the whole T_des; I a'' + cI z'' = z
        drive = inertia * np.array([g_i, -g_p, -g_d, 0, 0])
        A[4] = kp * drive - kp * np.eye(5)[3] - kd * np.eye(5)[4]
        A[2] = (np.eye(5)[3] - cI * A[4]) / inertia
    return A


BUILDERS = {"pos_conv": lambda kp, kd, p, i, d, cI: sa.position_conventional_eq137(kp, kd, p, i, d),
            "pos_prop": lambda kp, kd, p, i, d, cI: sa.position_proposed_eq147(kp, kd, p, i, d),
            "att_prop": sa.attitude_proposed_eq163, "att_conv": sa.attitude_conventional}


def _same_multiset(a, b, tol):
    a, b = list(np.sort_complex(np.asarray(a))), list(np.asarray(b))
    for z in a:
        k = int(np.argmin([abs(z - w) for w in b]))
        assert abs(z - b[k]) <= tol * (1 + abs(z)), (z, b)
        b.pop(k)
    assert not b


@hyp
@given(st.sampled_from(sorted(BUILDERS)), st.floats(50, 500), st.floats(2, 40), st.floats(0.5, 20),
       st.floats(0.01, 2), st.floats(0.5, 10), st.floats(-0.01, 0.01))
def test_polynomials_are_the_characteristic_polynomials_of_the_block_equations(kind, kp, kd, gp, gi, gd, cI):
    A = state_matrix(kind, kp, kd, gp, gi, gd, cI)
    p = BUILDERS[kind](kp, kd, gp, gi, gd, cI)
    # characteristic polynomial of A (monic) = D(s): compare coefficients and the roots
    assert np.poly(A) == pytest.approx(p, rel=1e-6, abs=1e-6 * np.max(np.abs(p)))
    _same_multiset(np.linalg.eigvals(A), sa.poles(p), 1e-5)


@pytest.mark.parametrize("method", ["conventional", "proposed"])
def test_per_rotor_model_has_the_axis_poles_plus_servo_poles(method):
    """N rotors, each phi_i'' = kp (beta_i T - phi_i) - kd phi_i' (eq 13 with eq 156), the body I a'' = T -
    I_phi sum gamma_i phi_i'' (eq 152): its spectrum is D(s) (c = sum gamma_i beta_i) plus N copies of the servo's."""
    rng = np.random.default_rng(3)
    n, kp, kd, gp, gi, gd, I, Iphi = 4, 225.0, 21.0, 15.0, 0.3, 5.0, 0.28, 0.0054
    gamma, beta = rng.uniform(-1, 1, n), rng.uniform(-0.3, 0.3, n)
    # state: [xi, a, a', z, z', phi_1, phi_1', ...]; z = filtered torque of the method's allocated part
    m = 5 + 2 * n
    A = np.zeros((m, m))
    A[0, 1], A[1, 2], A[3, 4] = -1.0, 1.0, 1.0
    T_alloc = I * np.r_[gi, -gp, -gd if method == "conventional" else 0.0, np.zeros(m - 3)]  # T_des or T_tr
    A[4] = kp * T_alloc
    A[4, 3], A[4, 4] = -kp, -kd
    phidd = np.zeros(m)
    for i in range(n):
        r = 5 + 2 * i
        A[r, r + 1] = 1.0
        A[r + 1] = kp * beta[i] * T_alloc
        A[r + 1, r] -= kp
        A[r + 1, r + 1] -= kd
        phidd += gamma[i] * Iphi * A[r + 1]
    torque = np.eye(m)[3] - (I * gd * np.eye(m)[2] if method == "proposed" else 0.0)
    A[2] = (torque - phidd) / I
    cI = sa.coupling_c_inertia(gamma, beta, [Iphi] * n)
    p = (sa.attitude_conventional if method == "conventional" else sa.attitude_proposed_eq163)(kp, kd, gp, gi, gd, cI)
    expected = np.r_[sa.poles(p), np.tile(sa.poles([1, kd, kp]), n)]
    _same_multiset(np.linalg.eigvals(A), expected, 1e-6)


# ------------------------------------------------------------------------------------------ k' (eqs 38-39)
def test_k_prime_one_aligned_rotor_is_eq39():
    kp, ktd, Iphi, I_sigma, beta35 = 225.0, 5.0, 0.0054, 0.3, 0.9   # beta35: rad per (rad/s^2), eq 35
    beta = beta35 / I_sigma                                          # rad/Nm, eq 156
    kpr = sa.k_prime_eq39(kp, Iphi, [1, 0, 0], [beta, 7.0, -3.0], [ktd, 1.0, 1.0])
    assert kpr == pytest.approx(kp * ktd * beta35 * Iphi / I_sigma)
    # eq 38's poles move right as k' approaches k_phi,d and cross at k' = k_phi,d
    assert np.all(sa.servo_poles_eq38(kp, 21.0, kpr).real < 0)
    assert np.all(sa.servo_poles_eq38(kp, 21.0, 21.0).real == pytest.approx(0.0, abs=1e-9))
    assert np.all(sa.servo_poles_eq38(kp, 21.0, 22.0).real > 0)


@hyp
@given(st.integers(0, 2 ** 31))
def test_k_prime_matches_the_chain_of_eqs_33_35_in_3d(seed):
    """phi' -> body rate by momentum conservation (eq 33, decoupled inertia) -> D term of eq 26 -> allocation
    (phi_des = beta . tau): the phi'-coefficient of phi_des, times k_phi,p, is k'."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=3)
    a /= np.linalg.norm(a)
    Ibar, Kd, beta = np.diag(rng.uniform(0.1, 1, 3)), np.diag(rng.uniform(1, 10, 3)), rng.normal(0, 0.2, 3)
    Iphi, kp, phidot = 0.005, 225.0, 1.0
    omega = -Iphi * phidot * np.linalg.solve(Ibar, a)
    tau = Ibar @ Kd @ (-omega)
    assert sa.k_prime_eq39(kp, Iphi, a, beta, np.diag(Kd)) == pytest.approx(kp * beta @ tau / phidot, rel=1e-12)


def test_conventional_s4_coefficient_is_kd_minus_the_k_primes():
    rng = np.random.default_rng(5)
    gamma, beta, Iphi = rng.uniform(-1, 1, 4), rng.uniform(-0.2, 0.2, 4), rng.uniform(0.004, 0.006, 4)
    kp, kd, ktp, kti, ktd = 225.0, 21.0, 15.0, 0.3, 5.0
    p = sa.attitude_conventional(kp, kd, ktp, kti, ktd, sa.coupling_c_inertia(gamma, beta, Iphi))
    k_axis = [sa.k_prime_eq39(kp, Iphi[i], [gamma[i], 0, 0], [beta[i], 0, 0], [ktd, 0, 0]) for i in range(4)]
    assert p[1] == pytest.approx(kd - sum(k_axis))


def test_c_bound_eq168():
    assert sa.c_bound_eq168(7.6, 9.8, 0.42, 4) == pytest.approx(4 / (7.6 * 9.8 * 0.42))
    assert sa.c_bound_eq168(7.6, 9.8, 0.42, 4) * 0.0054 == pytest.approx(0.0054 / (1.9 * 9.8 * 0.42))


# ------------------------------------------------------------------------------------------ beta, gamma (Fig. 6)
def zero_offset_quad():
    """The quad with the gimbal's pitch axis on the roll axis and the roll module's CoM on it: rotor positions and
    the CoG no longer move with the gimbal angles, so the allocation is exactly the closed form of eqs 50-52."""
    d = raw_description()
    g = d["link_defaults"]["gimbal"]
    g["pitch_offset"] = 0.0
    g["roll_module"]["com"] = [0.0, 0.0, 0.0]
    return description_from_dict(d, "<zero-offset quad>")


@pytest.mark.parametrize("pose", ["rhombus", "transformed"])
def test_beta_equals_the_derivative_of_the_closed_form(pose):
    desc = zero_offset_quad()
    cp = sa.pose_coupling(desc, pose, [0.005] * 4)
    assert cp.converged
    p = desc.pose(pose)
    m = RobotModel(desc).update(p.q, cp.hover_phi, cp.hover_theta)
    m.set_pose_attitude(p.body_rpy)
    P = np.linalg.pinv(m.Qt)                                   # F = Q~^# w (eq 50)
    F = P @ sa.hover_wrench(m.mass, desc.gravity)
    for a in range(3):
        dF = P[:, 3 + a]
        for i in range(4):
            f, df = F[3 * i:3 * i + 3], dF[3 * i:3 * i + 3]
            dphi = (-f[2] * df[1] + f[1] * df[2]) / (f[1] ** 2 + f[2] ** 2)   # d/dtau of eq 52
            assert cp.beta[a, i] == pytest.approx(dphi, abs=1e-8)


@pytest.fixture(scope="module")
def couplings():
    Iphi = [l.gimbal.roll_inertia_eq15 for l in QUAD.links]
    return {p: sa.pose_coupling(QUAD, p, Iphi) for p in ("normal", "vertical", "rhombus")}


def test_fig6_normal_pose_phi_does_not_reach_roll_pitch_torque(couplings):
    cp = couplings["normal"]
    assert cp.converged and np.allclose(cp.hover_phi, 0, atol=1e-9)
    assert np.allclose(cp.beta[:2], 0, atol=1e-8)               # roll/pitch torque: by thrust, not by phi
    assert np.allclose(cp.gamma[2], 0, atol=1e-12)              # horizontal roll axes: no yaw reaction
    assert np.allclose(cp.c, 0, atol=1e-8)


def test_fig6_vertical_pose(couplings):
    cp = couplings["vertical"]
    assert cp.converged
    assert np.all(np.abs(cp.beta[0, [0, 2]]) > 0.1)             # phi_1, phi_3 drive the x torque
    assert np.allclose(cp.gamma[0, [1, 3]], 0, atol=1e-12)      # phi_2, phi_4 turn about vertical axes
    assert sa.gimbal_singular(cp.hover_theta).tolist() == [False, True, False, True]


def test_fig6_rhombus_pose(couplings):
    cp = couplings["rhombus"]
    assert cp.converged
    assert np.all(np.abs(cp.beta[0]) > 0.05) and np.all(np.abs(cp.beta[2]) > 0.05)   # all phi_i contribute
    assert np.all(np.abs(cp.gamma[[0, 2]]) == pytest.approx(np.sqrt(0.5)))          # links at 45 deg
    assert np.all(np.abs(cp.c) <= cp.c_bound)                                        # eq 168
    # finite differences converged: a 10x smaller step changes beta by < 1e-6 relative
    finer = sa.pose_coupling(QUAD, "rhombus", [0.005] * 4, delta=1e-5)
    assert finer.beta == pytest.approx(cp.beta, rel=1e-6, abs=1e-9)
    # and the closed form of eqs 50-52 (which neglects the gimbal offsets) is within 1 %
    m = RobotModel(QUAD).update(QUAD.pose("rhombus").q, cp.hover_phi, cp.hover_theta)
    m.set_pose_attitude(QUAD.pose("rhombus").body_rpy)
    P = np.linalg.pinv(m.Qt)
    F = P @ sa.hover_wrench(m.mass, QUAD.gravity)
    for i in range(4):
        f, df = F[3 * i:3 * i + 3], P[3 * i:3 * i + 3, 3]
        assert cp.beta[0, i] == pytest.approx((-f[2] * df[1] + f[1] * df[2]) / (f[1] ** 2 + f[2] ** 2), rel=0.01)


# ------------------------------------------------------------------------------------------ k_phi,d boundary
def test_bisection_and_intervals_on_known_functions():
    assert sa.bisect_transition(lambda k: k > np.pi, 0.0, 10.0, 1e-9) == pytest.approx(np.pi, abs=1e-8)
    iv = sa.stable_intervals(lambda k: 1.0 < k < 3.0, 0.0, 100.0, 1e-9)
    assert len(iv) == 1 and iv[0] == pytest.approx([1.0, 3.0], abs=1e-8)
    assert sa.stable_intervals(lambda k: k < 2.0, 0.0, 10.0, 1e-9)[0] == pytest.approx([0.0, 2.0], abs=1e-8)
    with pytest.raises(ValueError):
        sa.bisect_transition(lambda k: True, 0.0, 1.0, 1e-6)


def crossing_kd(method, kp, ktp, kti, ktd, cI):
    """k_phi,d where a pole pair crosses the imaginary axis, from D(j w) = 0 solved in closed form (x = w^2):
    conventional: Im: x^2 - kp (1 - cI ktp) x + kp ktp = 0; Re: (kd - cI kp ktd) x^2 - a2 x + kp kti = 0.
    proposed (eq 163): Re gives kd = (a2 x - a0)/x^2 - ktd; into Im: a cubic in x."""
    a2, a0 = kp * (ktd - cI * kti), kp * kti
    if method == "conventional":
        xs = np.roots([1, -kp * (1 - cI * ktp), kp * ktp])
        kds = [cI * kp * ktd + (a2 * x - a0) / x ** 2 for x in xs]
    else:
        xs = np.roots([1, -(kp * (1 - cI * ktp) - ktd ** 2), kp * ktp - ktd * a2, ktd * a0])
        kds = [(a2 * x - a0) / x ** 2 - ktd for x in xs]
    return sorted(k.real for k, x in zip(kds, xs) if abs(x.imag) < 1e-9 and x.real > 0 and k.real >= 0)


def synthetic_coupling(cI_axes):
    """A PoseCoupling whose c I_phi per axis is cI_axes (one rotor per axis, gamma = 1, I_phi = 1)."""
    beta = np.diag(cI_axes)
    return sa.PoseCoupling("synthetic", 7.6, np.ones(3), np.zeros(3), np.zeros(3), np.zeros(3), True, beta,
                           np.eye(3), np.asarray(cI_axes, float), np.asarray(cI_axes, float), 0.128)


def test_kd_sweep_boundaries_are_the_imaginary_axis_crossings():
    servo = sa.ServoModel(225.0, 21.0, (1.0, 1.0, 1.0))
    gains = sa.Gains.from_registry(ParameterRegistry())
    cI = [0.0, 2e-4, 1e-3]
    sw = sa.kd_sweep(servo, gains, synthetic_coupling(cI), kd_max=1000.0, tol=1e-9)
    for method in ("conventional", "proposed"):
        for k, ax in enumerate(sa.ATT_AXES):
            cand = crossing_kd(method, 225.0, gains.att_p[k], gains.att_i[k], gains.att_d[k], cI[k])
            (lo, hi), = sw[method]["per_axis"][ax]
            for end in (lo, hi):
                if 0.0 < end < 1000.0:
                    assert min(abs(end - c) for c in cand) < 1e-6, (method, ax, end, cand)
    # c = 0, conventional roll: the two crossings 5.3854 and 69.355 bound the stable interval
    (lo, hi), = sw["conventional"]["per_axis"]["roll"]
    assert [lo, hi] == pytest.approx(crossing_kd("conventional", 225.0, 15.0, 0.3, 5.0, 0.0), abs=1e-6)
    assert lo == pytest.approx(5.3854, abs=1e-4)
    # the overall boundary is the tightest axis, and the pole condition bound is max k'
    conv = sw["conventional"]
    assert conv["lower"] == pytest.approx(max(iv[0][0] for iv in conv["per_axis"].values()))
    assert conv["pole_condition_lower"] == pytest.approx(max(sa.k_primes(servo, gains, synthetic_coupling(cI))))
    assert conv["lower_without_inertia_coupling"] == pytest.approx(lo, abs=1e-6)


# ------------------------------------------------------------------------------------------ the quad + CLI
@pytest.fixture(scope="module")
def rhombus_report():
    return sa.analyze_stability(QUAD, ParameterRegistry(), "rhombus", sweep_kd_max=200.0)


def test_report_shape_and_consistency(rhombus_report):
    rep = json.loads(json.dumps(rhombus_report))                # JSON-clean
    for method in ("proposed", "conventional"):
        m = rep[method]
        assert set(m["poles"]) == set(sa.AXES)
        assert all(len(v) == 5 and all(len(z) == 2 for z in v) for v in m["poles"].values())
        axes_ok = all(a["stable"] for a in m["axes"].values())
        assert m["stable"] == (axes_ok and m.get("pole_condition_ok", True))
        for ax, a in m["axes"].items():
            r = np.array([complex(*z) for z in m["poles"][ax]])
            assert a["stable"] == bool(np.all(r.real < 0))
    conv = rep["conventional"]
    assert conv["pole_condition"] == pytest.approx([rep["servo"]["k_phi_d"] - k for k in conv["k_prime"]])
    assert rep["c"]["roll"] == pytest.approx(sum(g * b for g, b in zip(rep["gamma"]["roll"], rep["beta"]["roll"])))


def test_reported_rhombus_boundary_separates_stable_from_unstable(rhombus_report):
    lower = rhombus_report["kd_sweep"]["conventional"]["lower"]
    assert 0 < lower < QUAD.gimbal_servo.kd_roll
    reg = ParameterRegistry()
    above = sa.analyze_stability(QUAD, reg, "rhombus", kd=lower * (1 + 1e-4))
    below = sa.analyze_stability(QUAD, reg, "rhombus", kd=lower * (1 - 1e-4))
    assert above["conventional"]["stable"] and not below["conventional"]["stable"]
    assert above["proposed"]["stable"] and below["proposed"]["stable"]   # the proposed method keeps it


def test_cli_json(capsys):
    assert dragon(["analyze", "stability", "--pose", "rhombus", "--json", "--kd-sweep", "--kd-max", "100"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["pose"] == "rhombus"
    assert isinstance(rep["proposed"]["stable"], bool) and isinstance(rep["conventional"]["stable"], bool)
    assert len(rep["conventional"]["k_prime"]) == 4 and len(rep["conventional"]["pole_condition"]) == 4
    assert rep["kd_sweep"]["conventional"]["lower"] > 0


def test_cli_params_file_changes_the_gains(tmp_path, capsys):
    f = tmp_path / "g.parm"
    f.write_text("ATT_KD_R 2.0\n")
    assert dragon(["analyze", "stability", "--json", "--params", str(f)]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["gains"]["K_tau_d"][0] == 2.0
    # coefficient of s^1 of eq 38's roll polynomial: k_phi,p K_tau,d (the description's identified servo gain)
    assert rep["conventional"]["axes"]["roll"]["coefficients"][3] == pytest.approx(QUAD.gimbal_servo.kp_roll * 2.0)


def test_cli_text(capsys):
    assert dragon(["analyze", "stability", "--pose", "normal"]) == 0
    out = capsys.readouterr().out
    assert "proposed: STABLE" in out and "conventional: STABLE" in out and "pole condition" in out


@pytest.mark.parametrize("argv, msg", [
    (["--pose", "nope"], "unknown pose"),
    (["--kd", "abc"], "--kd"),
    (["--kd", "-1"], "--kd"),
    (["--kd-max", "50"], "only apply with --kd-sweep"),
    (["--kd-sweep", "--kd-max", "10"], "must exceed"),
    (["--kd-sweep", "--kd-tol", "0"], "--kd-tol"),
    (["--params", "/nonexistent/x.parm"], "cannot read"),
])
def test_cli_bad_input_exits_2(argv, msg, capsys):
    assert dragon(["analyze", "stability", *argv]) == 2
    assert msg in capsys.readouterr().err
