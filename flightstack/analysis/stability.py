"""Closed-loop stability of the conventional (Zhao et al. 2021) and the proposed control method: Appendices C and D
of the paper, with the servo model of eq 13 and the allocation of the pose linearised numerically (Fig. 6).

Every axis is analysed on its own, as the paper does: position x, y, z of the CoG with the K_f gains, attitude roll,
pitch, yaw of {CoG} with the K_tau gains. Each characteristic polynomial D(s) is a 5th-order polynomial, given as
coefficients highest power first (numpy's convention), checked by Routh-Hurwitz and its poles found by numpy.roots.

  position, conventional   D(s) of eq 137
  position, proposed       D'(s) of eq 147
  attitude, proposed       D(s) of eq 163 (with the coupling c I_phi of eqs 152-162)
  attitude, conventional   derived below (`attitude_conventional`) from eqs 33-39 and 152
and for the conventional method also the per-rotor pole condition k_phi,d - k' > 0 of eqs 38-39.

Units: k_phi,p [1/s^2], k_phi,d [1/s] are eq 13's per-inertia gains; beta [rad/Nm] is d phi_i / d tau (eq 156);
gamma is dimensionless (eq 155); c = sum gamma_i beta_i [rad/Nm] (eq 157); the coupling that enters D(s) is
c I_phi = sum_i gamma_i beta_i I_phi,i [s^2] (one I_phi per rotor, eq 15). The decoupled inertia I-bar of eq 152
cancels from every D(s) (it only scales G_Tex of eq 161); it is reported, not used.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

POS_AXES = ("x", "y", "z")
ATT_AXES = ("roll", "pitch", "yaw")
AXES = POS_AXES + ATT_AXES


# --------------------------------------------------------------------------------------------- model inputs
@dataclass(frozen=True)
class ServoModel:
    """The gimbal-roll servo of eq 13: I_phi phi'' = I_phi (k_phi,p (phi_des - phi) - k_phi,d phi')."""
    kp: float                     # k_phi,p [1/s^2]
    kd: float                     # k_phi,d [1/s]
    inertia: tuple[float, ...]    # I_phi per rotor [kg m^2] (eq 15)

    @staticmethod
    def from_description(desc) -> "ServoModel":
        """k_phi,p = gimbal_servo.kp_roll, k_phi,d = gimbal_servo.kd_roll, I_phi,i = links[i].gimbal (eq 15)."""
        s = desc.gimbal_servo
        return ServoModel(float(s.kp_roll), float(s.kd_roll),
                          tuple(float(l.gimbal.roll_inertia_eq15) for l in desc.links))

    def with_kd(self, kd: float) -> "ServoModel":
        return ServoModel(self.kp, float(kd), self.inertia)


@dataclass(frozen=True)
class Gains:
    """Per-axis PID gains: K_f,p/i/d (eq 23, x y z) and K_tau,p/i/d (eq 26, roll pitch yaw)."""
    pos_p: tuple[float, float, float]
    pos_i: tuple[float, float, float]
    pos_d: tuple[float, float, float]
    att_p: tuple[float, float, float]
    att_i: tuple[float, float, float]
    att_d: tuple[float, float, float]

    @staticmethod
    def from_registry(registry) -> "Gains":
        """POS_KP_X.. / POS_KI_* / POS_KD_* and ATT_KP_R/P/Y, ATT_KI_*, ATT_KD_* of the parameter registry."""
        def three(prefix, axes):
            return tuple(float(registry.get(prefix + a)) for a in axes)
        return Gains(three("POS_KP_", "XYZ"), three("POS_KI_", "XYZ"), three("POS_KD_", "XYZ"),
                     three("ATT_KP_", "RPY"), three("ATT_KI_", "RPY"), three("ATT_KD_", "RPY"))


# --------------------------------------------------------------------------------------------- polynomials
def position_conventional_eq137(kp: float, kd: float, kfp: float, kfi: float, kfd: float) -> np.ndarray:
    """D(s) = s^5 + k_phi,d s^4 + k_phi,p (s^3 + k_f,d s^2 + k_f,p s + k_f,i)  (eq 137, Appendix C)."""
    return np.array([1.0, kd, kp, kp * kfd, kp * kfp, kp * kfi])


def position_proposed_eq147(kp: float, kd: float, kfp: float, kfi: float, kfd: float) -> np.ndarray:
    """D'(s) = s^5 + k_phi,d s^4 + k_phi,p s^3 + N'(s) (eq 147) with
    N'(s) = k_f,d (s^4 + k_phi,d s^3) + k_phi,p (k_f,d s^2 + k_f,p s + k_f,i) (eq 146)."""
    return np.array([1.0, kd + kfd, kp + kfd * kd, kp * kfd, kp * kfp, kp * kfi])


def attitude_proposed_eq163(kp: float, kd: float, ktp: float, kti: float, ktd: float,
                            c_inertia: float) -> np.ndarray:
    """D(s) = s^5 + k_phi,d s^4 + k_phi,p s^3 + N(s) (eq 163) with (eq 162)
    N(s) = k_tau,d (s^4 + k_phi,d s^3) + k_phi,p (k_tau,d s^2 + k_tau,p s + k_tau,i)
           - k_phi,p c I_phi (k_tau,p s^3 + k_tau,i s^2).
    c_inertia = c I_phi (eq 157 times eq 15). Its a_2, a_3 are eqs 164-165."""
    cI = c_inertia
    return np.array([1.0, kd + ktd, kp + kd * ktd - cI * kp * ktp, kp * (ktd - cI * kti), kp * ktp, kp * kti])


def attitude_conventional(kp: float, kd: float, ktp: float, kti: float, ktd: float,
                          c_inertia: float) -> np.ndarray:
    """Attitude D(s) of the conventional method (eqs 26, 31-32), derived like eq 163 from eqs 33-39 and 152.

    In the conventional method the whole desired torque, D term included, is allocated through the rolls
    (eq 35: Phi_i^des = beta_i T^des, the k_tau,d term reaching phi as in eqs 36-38), so with
    T^des = I-bar (k_tau,p + k_tau,i/s + k_tau,d s) E(s), E = A^des - A, and P(s) = s^2 + k_phi,d s + k_phi,p:
        produced torque       T(s)      = k_phi,p / P(s) T^des(s)          (eq 130's servo model, as in Appendix C)
        roll reaction         Phi-bar(s) = c k_phi,p / P(s) T^des(s)        (eqs 155-157 with T^des for T_tr^des)
        body (eq 152)         I-bar s^2 A + I_phi s^2 Phi-bar = T           (T_ex = 0)
    Multiplying eq 152 by s P(s) / I-bar (I-bar cancels):
        s^3 P(s) A = k_phi,p (1 - c I_phi s^2)(k_tau,d s^2 + k_tau,p s + k_tau,i) E
    hence
        D(s) = s^5 + (k_phi,d - c I_phi k_phi,p k_tau,d) s^4 + k_phi,p (1 - c I_phi k_tau,p) s^3
               + k_phi,p (k_tau,d - c I_phi k_tau,i) s^2 + k_phi,p k_tau,p s + k_phi,p k_tau,i.
    The s^4 coefficient is k_phi,d - sum_i k'_i,a, where k'_i,a = k_phi,p I_phi,i gamma_i,a beta_i,a k_tau,d,a is
    rotor i's term of eq 39 from this axis (`k_prime_eq39`): the axis form of eq 38's damping loss, every rotor's
    rate fed back to all. With c = 0 it is eq 137 with the K_tau gains."""
    cI = c_inertia
    return np.array([1.0, kd - cI * kp * ktd, kp * (1.0 - cI * ktp), kp * (ktd - cI * kti), kp * ktp, kp * kti])


def a2_eq164(kp: float, kti: float, ktd: float, c_inertia: float) -> float:
    """a_2 = k_phi,p (k_tau,d - c I_phi k_tau,i)  (eq 164), the s^2 coefficient of eq 163."""
    return kp * (ktd - c_inertia * kti)


def a3_eq165(kp: float, kd: float, ktp: float, ktd: float, c_inertia: float) -> float:
    """a_3 = k_phi,d k_tau,d + k_phi,p - c I_phi k_phi,p k_tau,p  (eq 165), the s^3 coefficient of eq 163."""
    return kd * ktd + kp - c_inertia * kp * ktp


# --------------------------------------------------------------------------------------------- Routh-Hurwitz
def _normalised(coeffs) -> np.ndarray:
    a = np.atleast_1d(np.asarray(coeffs, dtype=float))
    if a.ndim != 1 or not np.all(np.isfinite(a)):
        raise ValueError(f"polynomial coefficients must be a finite 1-D sequence, got {coeffs!r}")
    nz = np.flatnonzero(a)
    if nz.size == 0:
        raise ValueError("the zero polynomial has no stability verdict")
    a = a[nz[0]:]
    return -a if a[0] < 0 else a


def routh_array(coeffs) -> tuple[np.ndarray, bool]:
    """The Routh array of a_n s^n + ... + a_0 (coefficients highest power first), rows s^n .. s^0.

    Row k+2 from rows k, k+1: r[k+2, j] = (r[k+1,0] r[k,j+1] - r[k,0] r[k+1,j+1]) / r[k+1,0]. Special cases, both
    flagged `degenerate` (a polynomial with either is never Hurwitz): a zero first element is replaced by a small
    positive epsilon; an all-zero row by the derivative of the auxiliary polynomial of the row above it."""
    a = _normalised(coeffs)
    n = a.size - 1
    width = n // 2 + 1
    rows = np.zeros((n + 1, width))
    rows[0, :a[0::2].size] = a[0::2]
    if n >= 1:
        rows[1, :a[1::2].size] = a[1::2]
    scale = float(np.max(np.abs(a)))
    degenerate = False
    for i in range(1, n + 1):
        above = rows[i - 1]
        if i >= 2:
            prev2 = rows[i - 2]
            for j in range(width - 1):
                rows[i, j] = (above[0] * prev2[j + 1] - prev2[0] * above[j + 1]) / above[0]
        row = rows[i]
        tiny = 1e-12 * max(scale, float(np.max(np.abs(above))))
        if np.all(np.abs(row) <= tiny):
            degenerate = True
            if i == n:            # the s^0 row vanishes: a root at s = 0
                row[:] = 0.0
                continue
            power = n - i + 1     # the row above holds the auxiliary polynomial of this degree
            row[:] = above * np.clip(power - 2 * np.arange(width), 0, None)
        if abs(row[0]) <= tiny and i < n:
            row[0] = 1e-9 * scale
            degenerate = True
    return rows, degenerate


def routh_hurwitz(coeffs) -> tuple[bool, list[float]]:
    """(stable, first column of the Routh array): stable when every root has a negative real part, i.e. the first
    column has no zero and no sign change (Routh-Hurwitz criterion). Coefficients highest power first."""
    rows, degenerate = routh_array(coeffs)
    first = rows[:, 0]
    stable = (not degenerate) and bool(np.all(first > 0.0))
    return stable, [float(x) for x in first]


def sign_changes(first_column) -> int:
    """Sign changes down the Routh first column = roots in the right half plane (no imaginary-axis roots)."""
    s = np.sign(np.asarray(first_column, dtype=float))
    s = s[s != 0]
    return int(np.count_nonzero(s[1:] != s[:-1]))


def poles(coeffs) -> np.ndarray:
    """Roots of D(s) by numpy.roots (the companion-matrix eigenvalues), sorted by real part then imaginary part."""
    r = np.roots(_normalised(coeffs))
    return r[np.lexsort((r.imag, r.real))]


def poles_as_pairs(p) -> list[list[float]]:
    """Complex poles as [re, im] pairs (JSON has no complex numbers)."""
    return [[float(z.real), float(z.imag)] for z in np.atleast_1d(p)]


# --------------------------------------------------------------------------------------------- servo coupling
def coupling_c_eq157(gamma, beta) -> float:
    """c = sum_i gamma_i beta_i (eq 157) for one axis."""
    return float(np.dot(np.asarray(gamma, float), np.asarray(beta, float)))


def coupling_c_inertia(gamma, beta, inertia) -> float:
    """c I_phi = sum_i gamma_i beta_i I_phi,i: eq 157 times eq 15, with one I_phi per rotor (equal I_phi: c I_phi)."""
    return float(np.sum(np.asarray(gamma, float) * np.asarray(beta, float) * np.asarray(inertia, float)))


def k_prime_eq39(kp: float, inertia: float, gamma, beta, ktd) -> float:
    """k' of eq 39 for one rotor, over the three torque axes.

    Eq 39 is k' = k_phi,p k_tau,d beta I_phi / I_Sigma with eq 35's beta (rad per rad/s^2 of the 1-D control
    law). With beta in rad/Nm (eq 156, beta_35 = beta I_Sigma) and the rotor's roll axis a_i (gamma_i,a = a_i . e_a):
    eq 33 per axis gives the body rate omega_a = -I_phi phi' gamma_a / I-bar_a, the D term of eq 26 commands
    tau_a = -I-bar_a k_tau,d,a omega_a = k_tau,d,a I_phi gamma_a phi', and the allocation turns it into
    phi_des = sum_a beta_a tau_a, so eq 34 becomes s^2 + (k_phi,d - k') s + k_phi,p with
        k' = k_phi,p I_phi sum_a gamma_a beta_a k_tau,d,a
    (I-bar cancels; one rotor with gamma = 1 on one axis is eq 39 exactly). Only the rotor's own rate is fed back
    here, as in eqs 33-39; the cross-coupling between rotors is in the axis polynomials through c."""
    return float(kp * inertia * np.sum(np.asarray(gamma, float) * np.asarray(beta, float) * np.asarray(ktd, float)))


def servo_poles_eq38(kp: float, kd: float, k_prime: float) -> np.ndarray:
    """Poles of G(s) = k_phi,p beta / (s^2 + (k_phi,d - k') s + k_phi,p)  (eq 38)."""
    return poles([1.0, kd - k_prime, kp])


def c_bound_eq168(mass: float, gravity: float, link_length: float, n_rotors: int) -> float:
    """The estimate of eqs 166-168: beta_i ~ 1 / (m g L) (eq 167), so c <= sum_i beta_i = N_r / (m_Sigma g L);
    times I_phi this is eq 168's I_phi / (m_L g L) with m_L = m_Sigma / N_r."""
    return n_rotors / (mass * gravity * link_length)


# --------------------------------------------------------------------------------------------- allocation (Fig. 6)
def hover_wrench(mass: float, gravity: float) -> np.ndarray:
    """w = [0, 0, m g, 0, 0, 0] in the pose's {CoG} frame (the hover of Fig. 7's caption)."""
    return np.array([0.0, 0.0, mass * gravity, 0.0, 0.0, 0.0])


def conventional_allocation(model, w, phi_guess, theta_guess, tol: float = 1e-12, iter_max: int = 60):
    """(lambda, phi, theta, converged) of the conventional allocation (eqs 31-32, all angles free) for wrench w,
    through the control tick's own entry point (flightstack.control.two_stage.allocate), no actuator limits."""
    from flightstack.control import two_stage as ts
    n = model.n
    a = model.arrays
    lam, phi, theta, lam_tr, theta_tr = (np.zeros(n) for _ in range(5))
    info = np.zeros(ts.N_INFO)
    big = np.full(n, 1e6)
    cfg = np.zeros(ts.N_CFG)
    cfg[ts.CFG_TOL], cfg[ts.CFG_ITER_MAX] = tol, iter_max
    cfg[ts.CFG_THRUST_MIN], cfg[ts.CFG_THRUST_MAX] = -1e6, 1e6
    ts.allocate(ts.METHOD_CONVENTIONAL, np.asarray(w, float), np.asarray(w, float), np.zeros(3), model.cog_root,
                model.link_R_root, model.link_o_root, model.s_fixed, a.total_mass, a.gimbal, model.R_des,
                np.asarray(phi_guess, float), np.asarray(theta_guess, float), np.zeros((n, 3)), cfg,
                -big, big, -big, big, np.zeros(ts.N_SING), lam, phi, theta, lam_tr, theta_tr, info)
    return lam, phi, theta, bool(info[ts.INFO_CONVERGED])


def wrap_angle(a):
    """Angle(s) wrapped into [-pi, pi)."""
    return (np.asarray(a, float) + np.pi) % (2.0 * np.pi) - np.pi


def beta_matrix(model, wrench, phi0, theta0, delta: float = 1e-4, tol: float = 1e-12) -> tuple[np.ndarray, bool]:
    """beta [3, N]: beta[a, i] = d phi_i / d tau_a (eq 156) by central differences of the conventional allocation
    around `wrench` (warm-started from its solution phi0, theta0): phi(w +- delta e_tau,a), wrapped difference
    / (2 delta). Returns (beta, every perturbed allocation converged)."""
    n = model.n
    beta = np.zeros((3, n))
    ok = True
    for ax in range(3):
        wp = np.array(wrench, float)
        wm = np.array(wrench, float)
        wp[3 + ax] += delta
        wm[3 + ax] -= delta
        _, pp, _, okp = conventional_allocation(model, wp, phi0, theta0, tol)
        _, pm, _, okm = conventional_allocation(model, wm, phi0, theta0, tol)
        beta[ax] = wrap_angle(pp - pm) / (2.0 * delta)
        ok = ok and okp and okm
    return beta, ok


def gamma_matrix(link_R) -> np.ndarray:
    """gamma [3, N] (eq 155): gamma[a, i] = e_a . (R_{CoG,L_i} e_x), the projection of rotor i's roll axis on the
    torque axis a; |gamma| <= 1. The roll axis is the link x axis (Fig. 3): the fan pair of eq 15 turns about it, so
    its angular momentum I_phi phi' lies along it for any gimbal pitch (eq 152 writes R_{F_i} e_x, equal at theta=0)."""
    R = np.asarray(link_R, float)
    return R[:, :, 0].T.copy()


def gimbal_singular(theta, margin: float = 0.05) -> np.ndarray:
    """Rotors whose gimbal pitch is within `margin` (rad) of +-90 deg: the thrust then lies along the roll axis, so
    phi no longer steers it (eq 52 divides by ~0) and beta of that rotor is a singularity of the allocation, not a
    gain (a vertical link in the `vertical` pose)."""
    return np.abs(np.cos(np.asarray(theta, float))) < np.sin(margin)


@dataclass(frozen=True)
class PoseCoupling:
    """What the pose contributes to the analysis: hover command, beta, gamma, c and c I_phi per attitude axis."""
    pose: str
    mass: float
    inertia_diag: np.ndarray      # I-bar per axis (diagonal of the CoG inertia), reported only
    hover_thrust: np.ndarray
    hover_phi: np.ndarray
    hover_theta: np.ndarray
    converged: bool
    beta: np.ndarray              # [3, N] rad/Nm
    gamma: np.ndarray             # [3, N]
    c: np.ndarray                 # [3] rad/Nm (eq 157)
    c_inertia: np.ndarray         # [3] s^2 (c I_phi)
    c_bound: float                # eq 168 (for c)


def pose_coupling(desc, pose_name: str, inertia, delta: float = 1e-4) -> PoseCoupling:
    """Hover allocation of the pose (conventional, all angles free), beta by finite differences (Fig. 6), gamma from
    the link frames of the hover model, c (eq 157) and c I_phi per axis, and eq 168's bound."""
    from flightstack.model.robot_model import RobotModel

    pose = desc.pose(pose_name)
    n = desc.n_links
    model = RobotModel(desc).update(pose.q, np.zeros(n), np.zeros(n))
    model.set_pose_attitude(pose.body_rpy)
    w = hover_wrench(model.mass, desc.gravity)
    lam, phi, theta, ok = conventional_allocation(model, w, np.zeros(n), np.zeros(n))
    beta, ok_fd = beta_matrix(model, w, phi, theta, delta)
    hover = RobotModel(desc).update(pose.q, phi, theta, model.R_des)
    gamma = gamma_matrix(hover.link_R)
    c = np.array([coupling_c_eq157(gamma[a], beta[a]) for a in range(3)])
    cI = np.array([coupling_c_inertia(gamma[a], beta[a], inertia) for a in range(3)])
    L = float(np.mean([l.length for l in desc.links]))
    return PoseCoupling(pose_name, float(hover.mass), np.diag(hover.inertia).copy(), lam, phi, theta, ok and ok_fd,
                        beta, gamma, c, cI, c_bound_eq168(hover.mass, desc.gravity, L, n))


# --------------------------------------------------------------------------------------------- verdicts
def axis_polynomial(method: str, axis: str, servo: ServoModel, gains: Gains, c_inertia) -> np.ndarray:
    """D(s) of one axis ('x', 'y', 'z', 'roll', 'pitch', 'yaw') for a method ('proposed' or 'conventional');
    c_inertia [3] is c I_phi per attitude axis (unused for the position axes, eqs 137/147 have no c)."""
    kp, kd = servo.kp, servo.kd
    if method not in ("proposed", "conventional"):
        raise ValueError(f"unknown method {method!r}; known: proposed, conventional")
    if axis in POS_AXES:
        k = POS_AXES.index(axis)
        f = position_proposed_eq147 if method == "proposed" else position_conventional_eq137
        return f(kp, kd, gains.pos_p[k], gains.pos_i[k], gains.pos_d[k])
    if axis in ATT_AXES:
        k = ATT_AXES.index(axis)
        f = attitude_proposed_eq163 if method == "proposed" else attitude_conventional
        return f(kp, kd, gains.att_p[k], gains.att_i[k], gains.att_d[k], float(c_inertia[k]))
    raise ValueError(f"unknown axis {axis!r}; known: {', '.join(AXES)}")


def axis_polynomials(method: str, servo: ServoModel, gains: Gains, c_inertia) -> dict[str, np.ndarray]:
    """The six per-axis D(s) of a method."""
    return {ax: axis_polynomial(method, ax, servo, gains, c_inertia) for ax in AXES}


def k_primes(servo: ServoModel, gains: Gains, coupling: PoseCoupling) -> np.ndarray:
    """k'_i (eq 39, per rotor over the three axes) for the pose."""
    return np.array([k_prime_eq39(servo.kp, servo.inertia[i], coupling.gamma[:, i], coupling.beta[:, i],
                                  gains.att_d) for i in range(coupling.beta.shape[1])])


def axis_verdicts(method: str, servo: ServoModel, gains: Gains, c_inertia) -> dict[str, bool]:
    """Routh-Hurwitz verdict per axis (fast path for the k_phi,d sweep)."""
    return {ax: routh_hurwitz(p)[0] for ax, p in axis_polynomials(method, servo, gains, c_inertia).items()}


def method_report(method: str, servo: ServoModel, gains: Gains, coupling: PoseCoupling) -> dict:
    """Per-axis coefficients, Routh first column, verdict and poles, and the overall verdict of a method; for the
    conventional method also k' and the pole condition k_phi,d - k'_i > 0 (eqs 38-39), which is part of `stable`."""
    axes = {}
    pole_map = {}
    for ax, p in axis_polynomials(method, servo, gains, coupling.c_inertia).items():
        ok, first = routh_hurwitz(p)
        r = poles(p)
        pole_map[ax] = poles_as_pairs(r)
        axes[ax] = {"stable": ok, "coefficients": [float(x) for x in p], "routh_first_column": first,
                    "rhp_poles": sign_changes(first), "max_real_pole": float(np.max(r.real))}
    stable = all(v["stable"] for v in axes.values())
    rep = {"stable": stable, "poles": pole_map, "axes": axes}
    if method == "conventional":
        kpr = k_primes(servo, gains, coupling)
        cond = servo.kd - kpr
        rep["k_prime"] = [float(x) for x in kpr]
        rep["pole_condition"] = [float(x) for x in cond]
        rep["pole_condition_ok"] = bool(np.all(cond > 0))
        rep["servo_poles"] = [poles_as_pairs(servo_poles_eq38(servo.kp, servo.kd, k)) for k in kpr]
        rep["stable"] = stable and rep["pole_condition_ok"]
    return rep


# --------------------------------------------------------------------------------------------- k_phi,d sweep
def bisect_transition(is_stable, a: float, b: float, tol: float) -> float:
    """The point where is_stable changes between a and b (is_stable(a) != is_stable(b)), by bisection to tol."""
    sa = is_stable(a)
    if sa == is_stable(b):
        raise ValueError(f"no change of verdict between {a} and {b}")
    while b - a > tol:
        m = 0.5 * (a + b)
        if is_stable(m) == sa:
            a = m
        else:
            b = m
    return 0.5 * (a + b)


def stable_intervals(is_stable, lo: float, hi: float, tol: float, n_grid: int = 400) -> list[list[float]]:
    """Intervals of [lo, hi] where is_stable holds: a grid (0 plus a geometric grid up to hi) finds the changes of
    verdict, bisection refines each to tol. Changes closer together than the grid spacing can be missed."""
    if not hi > lo >= 0.0:
        raise ValueError(f"need 0 <= lo < hi, got [{lo}, {hi}]")
    start = max(lo, hi * 1e-6, tol)
    grid = np.unique(np.r_[lo, np.geomspace(start, hi, n_grid)])
    verdict = [bool(is_stable(k)) for k in grid]
    edges = []
    for j in range(len(grid) - 1):
        if verdict[j] != verdict[j + 1]:
            edges.append(bisect_transition(is_stable, float(grid[j]), float(grid[j + 1]), tol))
    out = []
    cur = float(lo) if verdict[0] else None
    for e in edges:
        if cur is None:
            cur = e
        else:
            out.append([cur, e])
            cur = None
    if cur is not None:
        out.append([cur, float(hi)])
    return out


def _interval_containing(intervals, k: float):
    for lo, hi in intervals:
        if lo <= k <= hi:
            return [lo, hi]
    return None


def kd_sweep(servo: ServoModel, gains: Gains, coupling: PoseCoupling, kd_max: float, tol: float = 1e-6) -> dict:
    """Where each method keeps its stability as k_phi,d varies over [0, kd_max] (everything else fixed): the stable
    intervals of the overall verdict and of every axis, and `lower`, the k_phi,d below which the method loses
    stability (the lower end of the stable interval that holds the nominal k_phi,d, None if the nominal is
    unstable). For the conventional method also the pole-condition bound max_i k'_i (eqs 38-39) and the boundary
    without the I_phi coupling (c = 0, k' = 0) that separates the actuator inertia's share from the servo lag's."""
    kd0 = servo.kd
    kpr = k_primes(servo, gains, coupling)
    zero = np.zeros(3)
    out = {"parameter": "k_phi_d", "nominal": kd0, "range": [0.0, kd_max], "tolerance": tol}
    for method in ("conventional", "proposed"):
        def overall(kd, cI=coupling.c_inertia, with_pole=(method == "conventional"), m=method):
            s = servo.with_kd(kd)
            ok = all(axis_verdicts(m, s, gains, cI).values())
            return ok and (not with_pole or bool(np.all(kd - kpr > 0)))
        intervals = stable_intervals(overall, 0.0, kd_max, tol)
        nominal = _interval_containing(intervals, kd0)
        rep = {"stable_intervals": intervals, "lower": None if nominal is None else nominal[0],
               "upper": None if nominal is None else nominal[1], "per_axis": {}}
        for ax in AXES:
            def one(kd, a=ax, m=method):
                return routh_hurwitz(axis_polynomial(m, a, servo.with_kd(kd), gains, coupling.c_inertia))[0]
            rep["per_axis"][ax] = stable_intervals(one, 0.0, kd_max, tol)
        if method == "conventional":
            rep["pole_condition_lower"] = float(max(0.0, float(np.max(kpr))))
        bare = stable_intervals(lambda kd, m=method: all(axis_verdicts(m, servo.with_kd(kd), gains, zero).values()),
                                0.0, kd_max, tol)
        bare_nominal = _interval_containing(bare, kd0)
        rep["lower_without_inertia_coupling"] = None if bare_nominal is None else bare_nominal[0]
        out[method] = rep
    return out


# --------------------------------------------------------------------------------------------- the whole analysis
def analyze_stability(desc, registry, pose_name: str, kd: float | None = None, sweep_kd_max: float | None = None,
                      sweep_tol: float = 1e-6, delta: float = 1e-4) -> dict:
    """The stability report of a pose for both methods (the JSON of `dragon analyze stability`)."""
    servo = ServoModel.from_description(desc)
    if kd is not None:
        servo = servo.with_kd(kd)
    gains = Gains.from_registry(registry)
    cp = pose_coupling(desc, pose_name, servo.inertia, delta)

    def per_axis(m):
        return {ATT_AXES[a]: [float(x) for x in m[a]] for a in range(3)}

    rep = {
        "pose": pose_name,
        "servo": {"k_phi_p": servo.kp, "k_phi_d": servo.kd, "I_phi": list(servo.inertia)},
        "gains": {"K_f_p": list(gains.pos_p), "K_f_i": list(gains.pos_i), "K_f_d": list(gains.pos_d),
                  "K_tau_p": list(gains.att_p), "K_tau_i": list(gains.att_i), "K_tau_d": list(gains.att_d)},
        "hover": {"thrust": [float(x) for x in cp.hover_thrust], "phi": [float(x) for x in cp.hover_phi],
                  "theta": [float(x) for x in cp.hover_theta], "converged": cp.converged,
                  "gimbal_singular": gimbal_singular(cp.hover_theta).tolist()},
        "inertia_diag": [float(x) for x in cp.inertia_diag],
        "beta": per_axis(cp.beta),
        "gamma": per_axis(cp.gamma),
        "c": {ATT_AXES[a]: float(cp.c[a]) for a in range(3)},
        "c_I_phi": {ATT_AXES[a]: float(cp.c_inertia[a]) for a in range(3)},
        "c_bound_eq168": cp.c_bound,
        "c_I_phi_bound_eq168": cp.c_bound * float(np.mean(servo.inertia)),
        "c_within_eq168_bound": {ATT_AXES[a]: bool(abs(cp.c[a]) <= cp.c_bound) for a in range(3)},
        "proposed": method_report("proposed", servo, gains, cp),
        "conventional": method_report("conventional", servo, gains, cp),
    }
    if sweep_kd_max is not None:
        rep["kd_sweep"] = kd_sweep(servo, gains, cp, sweep_kd_max, sweep_tol)
    return rep
