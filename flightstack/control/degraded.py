"""Degraded rotor modules: identifying a thrust loss, re-solving the allocation with per-module thrust bounds, and
which poses can still hover with a module lost.

- `identify_thrust_loss`: the wrench the robot should feel (Q lambda of the command, eq 3) minus the wrench it does
  feel (m a, I alpha from the estimate) is fitted, in acceleration space, by each module's column of Q alone; the
  module whose column explains it best, with a thrust *deficit*, is the suspect.
- `capped_allocation`: the stage-1 vectored-force solution (eqs 48-53, F = Q~^# w) with the rotors whose thrust
  exceeds their bound fixed at the bound (same direction) and the rest re-solved for what remains of w; repeated
  until no free rotor exceeds its bound. Used only while a module is degraded: it is additive to the two-stage
  allocation (which is not changed) and runs on the model snapshot's Q~.
- `module_loss_hover`: the largest total vertical thrust the remaining modules can give with zero roll/pitch
  torque about the CoG and zero horizontal force (a linear programme over the vertical thrusts,
  0 <= f_i <= thrust_max), against the weight; and the guaranteed minimum torque of eqs 9-10 without the module.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from flightstack.control.linalg import cross3
from flightstack.model.controllability import free_torque_generators, guaranteed_min_torque


def acceleration_weights(mass: float, inertia) -> np.ndarray:
    """6x6 weights that turn a CoG-frame wrench into accelerations (diag(1/m) and I^-1)."""
    W = np.zeros((6, 6))
    W[:3, :3] = np.eye(3) / mass
    W[3:, 3:] = np.linalg.inv(np.asarray(inertia, dtype=float))
    return W


def measured_wrench(mass: float, inertia, gravity: float, R, acc_world, omega, alpha) -> np.ndarray:
    """The wrench the thrust must have produced for the measured motion: f = m R^T (a + g e_z) (CoG frame) and
    tau = I alpha + omega x I omega (Euler's equation), the quasi-static model of eqs 1-2."""
    I = np.asarray(inertia, dtype=float)
    f = mass * (np.asarray(R).T @ (np.asarray(acc_world, float) + np.array([0.0, 0.0, gravity])))
    w = np.asarray(omega, dtype=float)
    tau = I @ np.asarray(alpha, dtype=float) + cross3(w, I @ w)
    return np.concatenate([f, tau])


def identify_thrust_loss(Q, dw, W, M=None) -> tuple[int, float, float]:
    """Which single module explains the unexplained wrench dw = Q lambda_cmd - w_measured best.

    For each module k, dw ~ Q_k d_k in the W-weighted least-squares sense: d_k = <Q_k, dw>_W / <Q_k, Q_k>_W (a
    thrust deficit in N when positive). Returns (k, d_k, explained) with explained = 1 - |dw - Q_k d_k|_W^2 / |dw|_W^2
    in [0, 1], for the best-explaining module with a positive deficit whose vertical force deficit is there too
    (dw_z >= d_k Q_zk / 2: in acceleration space the torque dominates, and an excess at one module has nearly the
    torque of a deficit at the opposite one; the vertical acceleration deficit tells them apart); (-1, 0, 0) when
    none qualifies. M = W^T W may be given (the monitor's weights are fixed); one compiled call per tick (the
    numpy form, 4 matrix products per module, cost ~40 us: tests/test_speed_equivalence.py keeps it as oracle)."""
    Q = np.ascontiguousarray(Q, dtype=float)
    dw = np.ascontiguousarray(dw, dtype=float)
    if M is None:
        M = W.T @ W
    k, d, explained = _identify_kernel(Q, dw, np.ascontiguousarray(M, dtype=float))
    return (int(k), float(d), float(explained)) if k >= 0 else (-1, 0.0, 0.0)


@njit(cache=True)
def _identify_kernel(Q, dw, M):
    """identify_thrust_loss's search in loops: the same sums as the numpy products, in a fixed order."""
    n6 = dw.shape[0]
    total = 0.0
    for i in range(n6):                       # (dw M) dw, as dw @ M @ dw
        acc = 0.0
        for j in range(n6):
            acc += dw[j] * M[j, i]
        total += acc * dw[i]
    best_k, best_d, best_e = -1, 0.0, 0.0
    if total <= 1e-18:
        return best_k, best_d, best_e
    for k in range(Q.shape[1]):
        cc = 0.0
        cdw = 0.0
        for i in range(n6):
            cm = 0.0                          # (c M)_i
            for j in range(n6):
                cm += Q[j, k] * M[j, i]
            cc += cm * Q[i, k]
            cdw += cm * dw[i]
        if cc <= 1e-18:
            continue
        d = cdw / cc
        if d <= 0.0 or dw[2] < 0.5 * d * Q[2, k]:
            continue
        explained = d * d * cc / total        # 1 - |dw - c d|^2 / |dw|^2 for the optimal d
        if explained > best_e:
            best_k, best_d, best_e = k, d, explained
    return best_k, best_d, best_e


def angles_from_force(f) -> tuple[float, float, float]:
    """Eqs 51-53 (as allocation.angles_from_vectored_force, in plain numpy)."""
    lam = float(np.linalg.norm(f))
    phi = float(np.arctan2(-f[1], f[2]))
    theta = float(np.arctan2(f[0], -f[1] * np.sin(phi) + f[2] * np.cos(phi)))
    return lam, phi, theta


def capped_allocation(Qt, w, cap, lam, phi, theta, hold_below: float = 0.0, F0=None) -> bool:
    """Minimum-norm vectored forces for w (eq 50) with |f_i| <= cap[i]; writes lam, phi, theta (per rotor).

    Rotors that would exceed their bound are fixed at it, in the direction the unconstrained solution gives them,
    and the others re-solve w minus the fixed rotors' wrench; this repeats (at most N times) until no free rotor
    exceeds its bound. A rotor with cap 0 is removed from the solve; one whose force is below `hold_below` keeps
    its angles (see below). With F0 (link-frame forces, 3N, e.g. the last tick's) the solve is the smallest change
    from F0 (F = F0 + Q~^# (w - Q~ F0)) instead of the smallest force: the gimbals then move only as much as the
    wrench asks from tick to tick. Returns True when w is met by the free rotors (False: too few rotors left, w is
    only approximated)."""
    Qt = np.asarray(Qt, dtype=float)
    n = Qt.shape[1] // 3
    cap = np.asarray(cap, dtype=float)
    F = np.zeros(3 * n)
    fixed = cap <= 1e-9
    w_rest = np.asarray(w, dtype=float).copy()
    exact = True
    for _ in range(n + 1):
        free = np.flatnonzero(~fixed)
        if free.size == 0:
            exact = False
            break
        cols = np.concatenate([np.arange(3 * i, 3 * i + 3) for i in free])
        A = Qt[:, cols]
        if F0 is None:
            x = np.linalg.pinv(A) @ w_rest
        else:
            x0 = np.asarray(F0, dtype=float)[cols]
            x = x0 + np.linalg.pinv(A) @ (w_rest - A @ x0)
        exact = bool(np.linalg.norm(A @ x - w_rest) <= 1e-6 * max(1.0, float(np.linalg.norm(w_rest))))
        F[cols] = x
        over = [i for i in free if np.linalg.norm(F[3 * i:3 * i + 3]) > cap[i] + 1e-9]
        if hold_below > 0.0:
            # a rotor asked to push against its present thrust direction would have to swing its gimbal by more
            # than pi/2 (seconds of servo travel, pushing the wrong way meanwhile): it idles along its present
            # direction instead and the others re-solve
            back = [i for i in free if i not in over and float(F[3 * i:3 * i + 3] @ kin_rot(phi[i], theta[i])[:, 2]) < 0.0]
            for i in back:
                F[3 * i:3 * i + 3] = hold_below * kin_rot(phi[i], theta[i])[:, 2]
                fixed[i] = True
                w_rest = w_rest - Qt[:, 3 * i:3 * i + 3] @ F[3 * i:3 * i + 3]
            if back and not over:
                continue
        if not over:
            break
        for i in over:
            f = F[3 * i:3 * i + 3]
            F[3 * i:3 * i + 3] = f * (cap[i] / np.linalg.norm(f))
            fixed[i] = True
            w_rest = w_rest - Qt[:, 3 * i:3 * i + 3] @ F[3 * i:3 * i + 3]
    for i in range(n):
        f = F[3 * i:3 * i + 3]
        norm = float(np.linalg.norm(f))
        if cap[i] <= 1e-9 or norm < 1e-12:
            lam[i] = 0.0           # keep the gimbal where it was commanded (phi, theta unchanged)
        elif norm < hold_below:
            # a nearly idle rotor: its direction is ill-conditioned (a small tilt swings its roll by ~pi/2), and a
            # gimbal slewing that far lags and upsets the wrench; it keeps its angles and gives the thrust along
            # them that best matches f
            u = (kin_rot(phi[i], theta[i]))[:, 2]
            lam[i] = max(float(u @ f), 0.0)
        else:
            lam[i], phi[i], theta[i] = angles_from_force(f)
    return exact


def kin_rot(phi: float, theta: float) -> np.ndarray:
    """R_x(phi) R_y(theta): the thrust direction of a gimbal is its third column (link frame)."""
    cp, sp, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]])
    Ry = np.array([[ct, 0.0, st], [0.0, 1.0, 0.0], [-st, 0.0, ct]])
    return Rx @ Ry


def module_loss_hover(rotor_p_cog, lost: int, weight: float, thrust_max: float) -> dict:
    """Can the modules other than `lost` hold a hover? Rotor positions relative to the CoG, level frame (N x 3).

    LP: maximise sum f_i subject to sum f_i (y_i, -x_i) = 0 (no roll/pitch torque about the CoG) and
    |f_i| <= thrust_max over the remaining rotors' vertical thrusts (negative: a rotor gimballed upside down) (the gimbals' horizontal components, with a
    lever of the rotors' height over the CoG, are left out). Hover is possible when the maximum reaches the
    weight; `thrust_margin` = max / weight. With vectored thrust (vectored_lift): a sufficient (inner) and a
    necessary (outer) lift, and the verdict "hover" / "no hover" / "undecided" from all three. Also the guaranteed
    minimum torque (eqs 9-10) of the remaining rotors per N of thrust, and the largest module thrust of the
    weight-balancing vertical distribution that loads them least."""
    from scipy.optimize import linprog
    p = np.asarray(rotor_p_cog, dtype=float)
    keep = [i for i in range(p.shape[0]) if i != lost]
    x, y = p[keep, 0], p[keep, 1]
    A_eq = np.vstack([y, -x])
    # a gimbal with the full roll range (the quad's +-3.14 rad) can point a rotor's thrust downwards too
    res = linprog(-np.ones(len(keep)), A_eq=A_eq, b_eq=np.zeros(2), bounds=[(-thrust_max, thrust_max)] * len(keep),
                  method="highs")
    t_max = float(-res.fun) if res.success else 0.0
    # the least-loaded distribution carrying the weight: minimise the largest module thrust
    nk = len(keep)
    c = np.zeros(nk + 1)
    c[-1] = 1.0
    A_ub = np.vstack([np.hstack([np.eye(nk), -np.ones((nk, 1))]), np.hstack([-np.eye(nk), -np.ones((nk, 1))])])
    A_eq2 = np.vstack([np.hstack([A_eq, np.zeros((2, 1))]), np.hstack([np.ones(nk), [0.0]])])
    res2 = linprog(c, A_ub=A_ub, b_ub=np.zeros(2 * nk), A_eq=A_eq2, b_eq=np.array([0.0, 0.0, weight]),
                   bounds=[(None, None)] * nk + [(0.0, None)], method="highs")
    worst = float(res2.x[-1]) if res2.success else float("inf")
    tau = float(guaranteed_min_torque(free_torque_generators(np.ascontiguousarray(p[keep]))))
    inner = inner_lift(p[keep], thrust_max)
    outer = vectored_lift(p[keep], thrust_max)
    verdict = "hover" if inner >= weight or t_max >= weight else "no hover" if outer < weight else "undecided"
    # + 0.0 after rounding: a lift of -1e-12 N (nothing lifts) is reported 0.0, not -0.0
    return {"lost": lost, "max_vertical_thrust_n": round(t_max, 2) + 0.0, "weight_n": round(weight, 2),
            "thrust_margin": round(t_max / weight, 3) if weight > 0 else None,
            "hover_max_module_thrust_n": round(worst, 2) if np.isfinite(worst) else None,
            "vectored_lift_inner_n": round(inner, 2) + 0.0, "vectored_lift_outer_n": round(outer, 2) + 0.0,
            "tau_min_per_n": round(tau, 4), "can_hover": t_max >= weight, "verdict": verdict}


def vectored_lift(rotor_p_cog, thrust_max: float, beta: float | None = None) -> float:
    """Largest vertical force the rotors at rotor_p_cog (CoG frame, N x 3) give with vectored thrust, zero
    horizontal force and zero torque about the CoG (an LP over the rotors' force vectors).

    beta None: each force in the box |f_c| <= thrust_max, which contains the thrust ball (a lift not reached is
    unreachable: a necessary condition). beta in (0, pi/2): each force in f_z <= F cos(beta), |f_x| + |f_y| <=
    F sin(beta), which lies inside the ball (a lift reached is reachable: sufficient). Gimbal angle limits are not
    modelled."""
    from scipy.optimize import linprog
    p = np.asarray(rotor_p_cog, dtype=float)
    n = p.shape[0]
    A = np.zeros((5, 3 * n))
    for i in range(n):
        A[0, 3 * i], A[1, 3 * i + 1] = 1.0, 1.0          # sum f_x = 0, sum f_y = 0
        x, y, z = p[i]
        A[2:, 3 * i:3 * i + 3] = [[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]]   # sum p x f = 0
    c = np.zeros(3 * n)
    c[2::3] = -1.0
    F = float(thrust_max)
    if beta is None:
        res = linprog(c, A_eq=A, b_eq=np.zeros(5), bounds=[(-F, F)] * (3 * n), method="highs")
    else:
        s_h = F * np.sin(beta)
        A_ub = np.zeros((4 * n, 3 * n))
        for i in range(n):
            for r, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
                A_ub[4 * i + r, 3 * i], A_ub[4 * i + r, 3 * i + 1] = sx, sy
        res = linprog(c, A_ub=A_ub, b_ub=np.full(4 * n, s_h), A_eq=A, b_eq=np.zeros(5),
                      bounds=[(-s_h, s_h), (-s_h, s_h), (-F * np.cos(beta), F * np.cos(beta))] * n, method="highs")
    return float(-res.fun) if res.success else 0.0


def inner_lift(rotor_p_cog, thrust_max: float) -> float:
    """The best sufficient (inner) lift of vectored_lift over a few tilt budgets beta."""
    return max(vectored_lift(rotor_p_cog, thrust_max, b) for b in (0.05, 0.15, 0.3, 0.5, 0.8))


def module_loss_table(desc) -> list[dict]:
    """module_loss_hover for every named pose of the description and every module (the CoG frame of each pose)."""
    from flightstack.model.robot_model import RobotModel
    from params.frames import rot_from_rpy
    m = RobotModel(desc)
    weight = m.mass * desc.gravity
    out = []
    for name, pose in desc.poses.items():
        m.update(np.asarray(pose.q, float), np.zeros(desc.n_links), np.zeros(desc.n_links), rot_from_rpy(*pose.body_rpy))
        p = (m.rotor_p_root - m.cog_root) @ m.R_des.T
        full = inner_lift(p, desc.rotor.thrust_max)
        for k in range(desc.n_links):
            out.append({"pose": name, "all_modules_lift_inner_n": round(full, 2),
                        **module_loss_hover(p, k, weight, desc.rotor.thrust_max)})
    return out


__all__ = ["acceleration_weights", "measured_wrench", "identify_thrust_loss", "capped_allocation",
           "module_loss_hover", "vectored_lift", "module_loss_table"]
