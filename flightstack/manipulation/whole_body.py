"""Whole-body planning for end-effector manipulation by differential kinematics (paper Appendix E, eqs 173-176).

Configuration xi = (R_{W,L1}, r_{W,L1}, q) (root attitude, root position, joints). A planning step is
delta xi = [delta r (world, 3), delta omega (world rotation vector, 3), delta q (N_j)], applied by eq 176 as
r <- r + delta r, R <- exp([delta omega]x) R, q <- q + delta q.

One QP per step (eqs 173-175): minimise delta xi^T W_1 delta xi + |J_ee delta xi - Delta r|^2_{W_2} subject to
(eq 174, linearised at xi):
  joint range      q_min <= q + delta q <= q_max
  joint speed      |delta q| <= v_max dt                       (Table 1: 0.31 rad/s)
  root speed       |delta r_k| <= v_root dt, |delta omega_k| <= w_root dt   (MANIP_ROOT_VMAX/WMAX; 0 = none)
  static thrust    lambda_min <= lambda(xi) + J_lambda delta xi <= lambda_max, every rotor
  static torque    |tau(xi) + J_tau delta xi| <= tau_max, every joint                       (Table 1: 7 Nm)
The static thrust is the quasi-static allocation of the first stage (eqs 48-50, vectored forces, minimum norm):
the rotor forces f_i that hold the robot still against gravity and the end-effector contact force f_ee (eq 177),
sum f_i = m g e_z - f_ee, sum (p_i - c) x f_i = -(p_ee - c) x f_ee (eqs 19-20 at rest, with eqs 25 and 29), and
lambda_i = |f_i|; the static joint torque is eq 21 with those forces. Their Jacobians are in closed form (root
rotation and joints; none depend on the root position); tests check them against finite differences through the
retraction of eq 176.

A nonlinear bound already violated at xi is relaxed to "no worse to first order" (delta xi = 0 stays feasible), so
one bad sample never empties the QP; a joint outside its range is driven back at full speed, and if that contradicts
those rows the step is solved again with the joint allowed to wait. Everything is in root coordinates internally;
gimbal angles are held at the values given to the planner (set_gimbal_angles: they move the rotors by a few
centimetres; the allocation moves them).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from flightstack.grasp.statics import internal_wrench_constraint, link_point_jacobians
from flightstack.model.jacobians import segment_masses
from flightstack.model.robot_model import RobotModel
from params.rotation import skew, so3_exp as rotation_exp

from .qp import DEFAULT_SOLVER, QPProblem, solve_qp

FD_STEP = 1e-6       # rad: central-difference step of joint_columns="fd" (the cross-check)
STATICS_DAMPING = 1e-4  # mu of the damped minimum-norm statics (N, N m): see WholeBodyModel.statics


@dataclass(frozen=True)
class Configuration:
    """xi of Appendix E: root attitude R_{W,L1}, root position r_{W,L1} (world ENU), joint angles q."""
    R_root: np.ndarray
    r_root: np.ndarray
    q: np.ndarray

    @classmethod
    def make(cls, R_root, r_root, q) -> "Configuration":
        R = np.asarray(R_root, dtype=float)
        r = np.asarray(r_root, dtype=float)
        qa = np.asarray(q, dtype=float)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)) or not np.allclose(R.T @ R, np.eye(3), atol=1e-6) \
                or np.linalg.det(R) < 0:
            raise ValueError("root attitude must be a finite 3x3 rotation matrix")
        if r.shape != (3,) or not np.all(np.isfinite(r)):
            raise ValueError(f"root position must be 3 finite numbers, got {r_root!r}")
        if qa.ndim != 1 or not np.all(np.isfinite(qa)):
            raise ValueError(f"joint angles must be a finite vector, got {q!r}")
        return cls(R.copy(), r.copy(), qa.copy())

    @property
    def size(self) -> int:
        return 6 + self.q.shape[0]

    def retract(self, dxi) -> "Configuration":
        """xi(t+1) = xi(t) + delta xi (eq 176), the rotation through the exponential map (world frame)."""
        d = np.asarray(dxi, dtype=float)
        R = rotation_exp(d[3:6]) @ self.R_root
        u, _, vt = np.linalg.svd(R)                 # re-orthonormalise against round-off over many steps
        return Configuration(u @ vt, self.r_root + d[:3], self.q + d[6:])


@dataclass(frozen=True)
class _StaticGeometry:
    mass: float
    lever_ee: np.ndarray       # [3] p_ee - c
    A2_pinv: np.ndarray        # [3N, 6] pseudo-inverse of A_2 (eq 97) about the CoG
    J_rotor: np.ndarray        # [N, 3, Nj]
    J_ee: np.ndarray           # [3, Nj]
    J_gravity: np.ndarray      # [3, Nj] sum_s m_s J_s
    A2: np.ndarray             # [6, 3N]
    M_inv: np.ndarray          # [6, 6] (A_2 A_2^T + mu^2 E)^-1
    J_points: np.ndarray       # [N + 1 + S, 3, Nj] rotors, end effector, mass segments
    axes: np.ndarray           # [Nj, 3] joint axes (root coordinates)


@dataclass(frozen=True)
class Statics:
    forces_root: np.ndarray    # [N, 3] quasi-static rotor forces f_i, root coordinates
    thrust: np.ndarray         # [N] lambda_i = |f_i|
    torque: np.ndarray         # [Nj] tau_q of eq 21 (what the joint servos apply)


class WholeBodyModel:
    """Kinematics and statics of xi for one robot description and one end effector; owns a scratch RobotModel (the
    caller's per-tick snapshot is never touched). Not thread-safe: one per planner."""

    def __init__(self, desc, end_effector: int = -1, phi=None, theta=None):
        ees = desc.end_effectors
        if not ees:
            raise ValueError("the robot description has no end effector to manipulate with")
        try:
            self.ee = ees[end_effector]
        except (IndexError, TypeError):
            raise ValueError(f"end effector {end_effector!r}: the description has {len(ees)}") from None
        self.desc = desc
        self.model = RobotModel(desc)
        self.n, self.nj = desc.n_links, desc.n_joints
        self.ee_link = self.ee.link % self.n
        self.phi = np.zeros(self.n) if phi is None else np.asarray(phi, dtype=float).copy()
        self.theta = np.zeros(self.n) if theta is None else np.asarray(theta, dtype=float).copy()
        if self.phi.shape != (self.n,) or self.theta.shape != (self.n,):
            raise ValueError(f"gimbal angles must have {self.n} entries each")
        self._q_cached = None
        segs = segment_masses(self.model)      # masses, links and inter-joint flags are fixed for the description
        self._seg_mass = np.array([s[0] for s in segs])
        self._point_links = np.concatenate([np.arange(self.n), [self.ee_link], [s[2] for s in segs]]).astype(int)
        ij = [(k, s[3]) for k, s in enumerate(segs) if s[3] is not None]
        self._ij_rows = np.array([k for k, _ in ij], dtype=int)
        self._ij_cols = np.array([2 * j + 1 for _, j in ij], dtype=int)

    def set_gimbal_angles(self, phi, theta) -> None:
        """Hold the gimbals at these angles (e.g. the measured ones, once per planning step): they place the rotors
        and the gimbal masses of the statics."""
        phi, theta = np.asarray(phi, dtype=float), np.asarray(theta, dtype=float)
        if phi.shape != (self.n,) or theta.shape != (self.n,) or not np.all(np.isfinite(phi)) \
                or not np.all(np.isfinite(theta)):
            raise ValueError(f"gimbal angles must be {self.n} finite numbers each")
        self.phi[:], self.theta[:] = phi, theta
        self._q_cached = None

    def _at(self, q) -> RobotModel:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.nj,):
            raise ValueError(f"joint vector must have {self.nj} entries, got {q.shape}")
        if self._q_cached is None or not np.array_equal(q, self._q_cached):
            self.model.update(q, self.phi, self.theta)
            self._q_cached = q.copy()
        return self.model

    # ------------------------------------------------------------------ kinematics (eq 175)
    def ee_point_root(self, q) -> np.ndarray:
        return self._at(q).point_root(self.ee_link, self.ee.position)

    def ee_position(self, xi: Configuration) -> np.ndarray:
        """World position of the end-effector centre at xi."""
        return xi.r_root + xi.R_root @ self.ee_point_root(xi.q)

    def ee_jacobian(self, xi: Configuration) -> np.ndarray:
        """J_ee of eq 175 (3 x (6 + N_j)) for delta xi = [delta r, delta omega, delta q] (world):
        [E, -[R p]x, R dp/dq]."""
        m = self._at(xi.q)
        p = self.ee_point_root(xi.q)
        Jq = link_point_jacobians(m, p[None, :], np.array([self.ee_link]))[0]
        return np.hstack([np.eye(3), -skew(xi.R_root @ p), xi.R_root @ Jq])

    def rod_points(self, xi: Configuration) -> tuple[np.ndarray, np.ndarray]:
        """World positions of the rod ends (origin and far end along x at the link's length: the axis of the
        collision capsule) of every link but the end effector's (it reaches up to the touched face; its origin is
        its neighbour's far end, one inter-joint offset away), and their z rows of the Jacobian (K x (6 + N_j))
        for delta xi = [delta r, delta omega, delta q]."""
        m = self._at(xi.q)
        pts, links = [], []
        for i, link in enumerate(self.desc.links):
            if i == self.ee_link:
                continue
            for end in (0.0, link.length):
                pts.append(m.point_root(i, (end, 0.0, 0.0)))
                links.append(i)
        P = np.array(pts)
        Jq = link_point_jacobians(m, P, np.array(links, dtype=int))          # K x 3 x Nj, root frame
        Pw = xi.r_root + P @ xi.R_root.T
        rows = np.zeros((len(P), 6 + self.nj))
        rows[:, 2] = 1.0
        # d(R p)_z / d omega = (omega x R p)_z = e_z . (omega x Rp) = omega . (Rp x e_z)
        rows[:, 3:6] = np.cross(P @ xi.R_root.T, np.array([0.0, 0.0, 1.0]))
        rows[:, 6:] = np.einsum("j,kjn->kn", xi.R_root[2], Jq)
        return Pw, rows

    # ------------------------------------------------------------------ statics (eqs 19-21 at rest)
    def _segment_points(self, m) -> np.ndarray:
        """Root positions of the mass segments of self._segs (the order of jacobians.segment_masses), vectorised."""
        a = m.arrays
        parts = [m.link_o_root + np.einsum("nij,nj->ni", m.link_R_root, a.link_com), m.roll_c_root, m.pitch_c_root]
        pts = np.empty((len(self._seg_mass), 3))
        n = self.n
        pts[0:3 * n:3], pts[1:3 * n:3], pts[2:3 * n:3] = parts
        nj1 = n - 1
        pts[3 * n:3 * n + nj1] = m.joint_o_root + np.einsum("nij,nj->ni", m.joint_R_root, a.joint_com)
        li = a.extra_link.astype(int)
        pts[3 * n + nj1:] = m.link_o_root[li] + np.einsum("nij,nj->ni", m.link_R_root[li], a.extra_com)
        return pts

    def _geometry(self, q) -> _StaticGeometry:
        """What the statics need from the joint angles alone (root coordinates)."""
        m = self._at(q)
        c = m.cog_root
        p_ee = self.ee_point_root(q)
        n = self.n
        pts = np.vstack([m.rotor_p_root, p_ee[None, :], self._segment_points(m)])
        J = link_point_jacobians(m, pts, self._point_links)
        J[n + 1 + self._ij_rows, :, self._ij_cols] = 0.0   # an inter-joint segment moves with its pitch, not its yaw
        Jg = np.einsum("k,kij->ij", self._seg_mass, J[n + 1:])
        A2 = internal_wrench_constraint(m.rotor_p_root - c)
        M_inv = np.linalg.inv(A2 @ A2.T + STATICS_DAMPING ** 2 * np.eye(6))
        axes = np.empty((self.nj, 3))
        axes[0::2] = m.joint_R_root[:, :, 1]                 # pitch about y, yaw about the rotated z
        axes[1::2] = m.joint_R_root[:, :, 2]
        return _StaticGeometry(mass=m.mass, lever_ee=p_ee - c, A2_pinv=A2.T @ M_inv, J_rotor=J[:n], J_ee=J[n],
                               J_gravity=Jg, A2=A2, M_inv=M_inv, J_points=J, axes=axes)

    def _statics_at(self, geo: _StaticGeometry, R, f_ee_world) -> Statics:
        g = self.desc.gravity
        f_ee = R.T @ f_ee_world
        ez = R[2, :]                                                   # R^T e_z
        b = np.concatenate([geo.mass * g * ez - f_ee, -np.cross(geo.lever_ee, f_ee)])
        F = (geo.A2_pinv @ b).reshape(self.n, 3)
        tau = -(np.einsum("nij,ni->j", geo.J_rotor, F) - g * (geo.J_gravity.T @ ez) + geo.J_ee.T @ f_ee)
        return Statics(F, np.sqrt(np.einsum("ni,ni->n", F, F)), tau)

    def statics(self, R_root, q, f_ee_world) -> Statics:
        """Quasi-static rotor forces, thrusts and joint torques at (R_root, q) with the contact force f_ee (world,
        on the robot) at the end effector: minimum-norm f with A_2 f = [m g R^T e_z - f_ee; -(p_ee - c) x f_ee]
        (A_2 of eq 97), lambda_i = |f_i|, tau = -(sum J_r^T f_i + sum J_s^T m_s g + J_ee^T f_ee) (eq 21).

        The minimum-norm solve is damped, f = A_2^T (A_2 A_2^T + mu^2 E)^-1 b with mu = STATICS_DAMPING: with
        the rotors (nearly) on one line, the moment about that line and the lateral force rows become (nearly)
        dependent; a rolled root then asks for unbounded forces (the pose cannot be held with the gimbals where
        they are). Damping keeps f finite and smooth in xi there, so the linearised thrust bounds steer the
        planner away, and it changes f by ~(mu / sigma)^2 relative (below 1e-6) on ordinary poses."""
        return self._statics_at(self._geometry(q), np.asarray(R_root, dtype=float),
                                np.asarray(f_ee_world, dtype=float))

    def _joint_columns(self, geo: _StaticGeometry, R, f_w, s0: Statics):
        """d lambda / d q [N, Nj] and d tau / d q [Nj, Nj] in closed form.

        Point Jacobian columns a_k x (p - o_k) change with q_j as a_j x col_k (j < k: joint j turns joint k's axis,
        origin and the point together) or a_k x col_j (j >= k: only the point moves). Rotor offsets from the CoG
        d_i = p_i - c change by J_ri - J_c (J_c = sum m_s J_s / m), so dA_2 = [0; [dd_i]x]; with
        P = A_2^T M^-1, M = A_2 A_2^T + mu^2 E: dP = dA_2^T M^-1 - P (dA_2 A_2^T + A_2 dA_2^T) M^-1, and
        dF = dP b + P db (b's moment row -(p_ee - c) x f_ee moves with the end effector)."""
        n, nj = self.n, self.nj
        g = self.desc.gravity
        J = geo.J_points
        Jt_cols = np.transpose(J, (0, 2, 1))                                     # [K, k, 3] col_k
        C = np.cross(geo.axes[None, :, None, :], Jt_cols[:, None, :, :])         # [K, j, k, 3] a_j x col_k
        before = (np.arange(nj)[:, None] < np.arange(nj)[None, :])[None, :, :, None]
        H = np.where(before, C, np.transpose(C, (0, 2, 1, 3)))                   # [K, j, k, 3] d col_k / d q_j
        H_rotor, H_ee = H[:n], H[n]
        H_grav = np.einsum("s,sjkc->jkc", self._seg_mass, H[n + 1:])            # [j, k, 3]
        f_ee = R.T @ f_w
        g_root = -g * R[2, :]
        ez = R[2, :]
        b = np.concatenate([geo.mass * g * ez - f_ee, -np.cross(geo.lever_ee, f_ee)])
        J_c = geo.J_gravity / geo.mass
        F = s0.forces_root
        lam = np.maximum(s0.thrust, 1e-12)
        dl = np.zeros((n, nj))
        dt = np.zeros((nj, nj))
        P, Minv, A2 = geo.A2_pinv, geo.M_inv, geo.A2
        for j in range(nj):
            dd = geo.J_rotor[:, :, j] - J_c[:, j]                               # [N, 3]
            dA = internal_wrench_constraint(dd)
            dA[:3] = 0.0
            dP = dA.T @ Minv - P @ (dA @ A2.T + A2 @ dA.T) @ Minv
            db = np.zeros(6)
            db[3:] = -np.cross(geo.J_ee[:, j] - J_c[:, j], f_ee)
            dF = (dP @ b + P @ db).reshape(n, 3)
            dl[:, j] = np.einsum("ni,ni->n", F, dF) / lam
            dt[:, j] = -(np.einsum("nkc,nc->k", H_rotor[:, j], F) + np.einsum("nck,nc->k", geo.J_rotor, dF)
                         + H_grav[j] @ g_root + H_ee[j] @ f_ee)
        return dl, dt

    def linearised_statics(self, xi: Configuration, f_ee_world, h: float = FD_STEP, joint_columns: str = "analytic"):
        """(Statics at xi, J_lambda [N, 6+N_j], J_tau [N_j, 6+N_j]) for delta xi = [delta r, delta omega, delta q].

        Root translation: no effect (zero columns). Root rotation, analytic: R <- exp([w]x) R changes R^T v by
        R^T [v]x w, which enters b linearly (F = A_2^+ b), lambda_i through f_i^T df_i / lambda_i and tau linearly.
        Joints: closed form (_joint_columns), or with joint_columns="fd" central differences of the exact statics
        with step h (the tests' cross-check)."""
        f_w = np.asarray(f_ee_world, dtype=float)
        R = xi.R_root
        geo = self._geometry(xi.q)
        s0 = self._statics_at(geo, R, f_w)
        g = self.desc.gravity
        n, size = self.n, xi.size
        Jl = np.zeros((n, size))
        Jt = np.zeros((self.nj, size))
        Ge = R.T @ skew(np.array([0.0, 0.0, 1.0]))                     # d(R^T e_z)/dw
        Gf = R.T @ skew(f_w)                                           # d(R^T f_ee)/dw
        db = np.vstack([geo.mass * g * Ge - Gf, -skew(geo.lever_ee) @ Gf])
        dF = (geo.A2_pinv @ db).reshape(n, 3, 3)
        lam = np.maximum(s0.thrust, 1e-12)
        Jl[:, 3:6] = np.einsum("ni,nij->nj", s0.forces_root / lam[:, None], dF)
        Jt[:, 3:6] = -(np.einsum("nik,nij->kj", geo.J_rotor, dF) - g * (geo.J_gravity.T @ Ge) + geo.J_ee.T @ Gf)
        if joint_columns == "fd":
            for j in range(self.nj):
                dq = np.zeros(self.nj)
                dq[j] = h
                sp = self._statics_at(self._geometry(xi.q + dq), R, f_w)
                sm = self._statics_at(self._geometry(xi.q - dq), R, f_w)
                Jl[:, 6 + j] = (sp.thrust - sm.thrust) / (2 * h)
                Jt[:, 6 + j] = (sp.torque - sm.torque) / (2 * h)
        elif joint_columns == "analytic":
            Jl[:, 6:], Jt[:, 6:] = self._joint_columns(geo, R, f_w, s0)
        else:
            raise ValueError(f"joint_columns must be 'analytic' or 'fd', got {joint_columns!r}")
        self._at(xi.q)
        return s0, Jl, Jt


# ---------------------------------------------------------------------------------------------- one planning step
@dataclass(frozen=True)
class PlanStep:
    xi: Configuration          # xi(t+1) (eq 176); xi(t) itself when the QP failed
    dxi: np.ndarray            # the applied delta xi (zeros when the QP failed)
    ok: bool
    status: str
    iterations: int
    ee_error: np.ndarray       # delta x_ee of eq 175 at the solution (the soft constraint's residual)
    statics: Statics           # quasi-static thrust and torque at xi(t)
    problem: QPProblem


def joint_step_bounds(q, lower, upper, v_max: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Box on delta q: the joint range and the speed bound intersected; a joint outside its range by more than one
    step is driven back at full speed (the box would otherwise be empty)."""
    q = np.asarray(q, dtype=float)
    step = v_max * dt
    lo = np.maximum(np.asarray(lower) - q, -step)
    hi = np.minimum(np.asarray(upper) - q, step)
    above = (lo > hi) & (q > np.asarray(upper))
    below = (lo > hi) & ~above
    lo[below] = hi[below] = step
    lo[above] = hi[above] = -step
    return lo, hi


def build_step_qp(wb: WholeBodyModel, xi: Configuration, delta_r, f_ee_world, cfg):
    """The QP of eqs 173-175 with the constraints of eq 174 at xi (see the module docstring); returns
    (QPProblem, J_ee, Statics)."""
    d = np.asarray(delta_r, dtype=float)
    if d.shape != (3,) or not np.all(np.isfinite(d)):
        raise ValueError(f"Delta r must be 3 finite numbers, got {delta_r!r}")
    f = np.asarray(f_ee_world, dtype=float)
    if f.shape != (3,) or not np.all(np.isfinite(f)):
        raise ValueError(f"contact force f_ee must be 3 finite numbers, got {f_ee_world!r}")
    if not isinstance(xi, Configuration):
        raise ValueError("the configuration must be a whole_body.Configuration (Configuration.make)")
    if xi.q.shape != (wb.nj,):
        raise ValueError(f"configuration has {xi.q.shape[0]} joints, the robot {wb.nj}")
    if cfg.joint_lower.shape != (wb.nj,):
        raise ValueError(f"the manipulation config's joint range has {cfg.joint_lower.shape[0]} joints, the robot "
                         f"{wb.nj}")
    n = xi.size
    dt = cfg.dt
    J = wb.ee_jacobian(xi)
    W1 = cfg.w1 * np.eye(n)
    W2 = cfg.w2 * np.eye(3)
    H = 2.0 * (W1 + J.T @ W2 @ J)
    g = -2.0 * J.T @ (W2 @ d)
    lb = np.full(n, -np.inf)
    ub = np.full(n, np.inf)
    if cfg.root_v_max > 0:
        lb[:3], ub[:3] = -cfg.root_v_max * dt, cfg.root_v_max * dt
    if cfg.root_w_max > 0:
        lb[3:6], ub[3:6] = -cfg.root_w_max * dt, cfg.root_w_max * dt
    if np.isfinite(cfg.root_z_min):
        # the root stays above root_z_min (a linear bound of eq 174 on delta r_z); a root below it climbs back at
        # the root speed bound (the box stays non-empty)
        lb[2] = min(max(lb[2], cfg.root_z_min - xi.r_root[2]), ub[2])
    lb[6:], ub[6:] = joint_step_bounds(xi.q, cfg.joint_lower, cfg.joint_upper, cfg.joint_v_max, dt)
    st, Jl, Jt = wb.linearised_statics(xi, f_ee_world)
    A = np.vstack([Jl, Jt])
    lo = np.concatenate([cfg.thrust_min - st.thrust, -cfg.tau_max - st.torque])
    hi = np.concatenate([cfg.thrust_max - st.thrust, cfg.tau_max - st.torque])
    if np.isfinite(getattr(cfg, "ceiling", np.inf)):
        # every rod end stays below the ceiling (linear rows of eq 174: z + J_z delta xi <= ceiling)
        pz, rows = wb.rod_points(xi)
        A = np.vstack([A, rows])
        lo = np.concatenate([lo, np.full(len(pz), -np.inf)])
        hi = np.concatenate([hi, cfg.ceiling - pz[:, 2]])
    lo = np.minimum(lo, 0.0)          # already violated: no worse to first order
    hi = np.maximum(hi, 0.0)
    scale = 1.0 / np.maximum(np.linalg.norm(A, axis=1), 1e-9)   # unit rows: same set, better conditioned solves
    A, lo, hi = A * scale[:, None], lo * scale, hi * scale
    return QPProblem(H=H, g=g, A=A, l=lo, u=hi, lb=lb, ub=ub), J, st


def plan_step(wb: WholeBodyModel, xi: Configuration, delta_r, f_ee_world, cfg, solver: str = DEFAULT_SOLVER,
              tol: float = 1e-9) -> PlanStep:
    """One planning iteration of Appendix E: solve eqs 173-175 under eq 174 at xi, then apply eq 176.
    delta_r is Delta r of eq 170 (world); f_ee_world the contact force of eq 177 (on the robot). A step whose QP
    does not converge is not applied (xi is returned unchanged, ok=False)."""
    prob, J, st = build_step_qp(wb, xi, delta_r, f_ee_world, cfg)
    r = solve_qp(prob, solver, tol)
    if not r.ok and (np.any(prob.lb > 0) or np.any(prob.ub < 0)):
        # a joint outside its range is driven back at full speed; if that contradicts the relaxed thrust/torque
        # rows, let it stay where it is for this step (delta xi = 0 is then feasible again)
        prob = dataclasses.replace(prob, lb=np.minimum(prob.lb, 0.0), ub=np.maximum(prob.ub, 0.0))
        r = solve_qp(prob, solver, tol)
    if not r.ok:
        return PlanStep(xi, np.zeros(xi.size), False, r.status, r.iterations, -np.asarray(delta_r, float), st, prob)
    dxi = np.clip(r.x, prob.lb, prob.ub)      # removes the solver's tolerance residue: limits hold exactly
    return PlanStep(xi.retract(dxi), dxi, True, r.status, r.iterations, J @ dxi - np.asarray(delta_r, float), st, prob)
