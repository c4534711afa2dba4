"""The QP of the whole-body planning step (eq 173-174) in one form, and the well-kept solvers that take it.

    minimise 1/2 x^T H x + g^T x   subject to   lb <= x <= ub (box),   l <= A x <= u (general rows)

`solve_qp` dispatches to daqp (dual active-set, the planner's default: fastest here and exact to round-off on every
case family of tools/bench_manip.py, including violated starts and near-singular poses), proxsuite (dense ProxQP),
OSQP or quadprog. Each returns a QPResult; a solver that does not report success yields ok=False and the caller
keeps its configuration (the planner never applies an unconverged step).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SOLVERS = ("daqp", "proxsuite", "osqp", "quadprog")
DEFAULT_SOLVER = "daqp"
_INF = 1e20          # what the solvers take for "no bound"


@dataclass(frozen=True)
class QPProblem:
    H: np.ndarray      # [n, n] symmetric positive definite
    g: np.ndarray      # [n]
    A: np.ndarray      # [m, n]
    l: np.ndarray      # [m]
    u: np.ndarray      # [m]
    lb: np.ndarray     # [n]
    ub: np.ndarray     # [n]

    def __post_init__(self):
        n = self.g.shape[0]
        m = self.A.shape[0]
        if self.H.shape != (n, n) or self.A.shape[1:] != (n,) or self.lb.shape != (n,) or self.ub.shape != (n,) \
                or self.l.shape != (m,) or self.u.shape != (m,):
            raise ValueError(f"QP shapes disagree: H {self.H.shape}, g {self.g.shape}, A {self.A.shape}, "
                             f"l {self.l.shape}, u {self.u.shape}, lb {self.lb.shape}, ub {self.ub.shape}")
        for name in ("H", "g", "A"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"QP {name} has non-finite entries")
        if np.any(self.lb > self.ub) or np.any(self.l > self.u):
            raise ValueError("QP bounds are empty (a lower bound exceeds its upper bound)")

    def violation(self, x) -> float:
        """Largest constraint violation of x (0 when feasible)."""
        Ax = self.A @ x
        return float(max(0.0, np.max(self.lb - x, initial=0.0), np.max(x - self.ub, initial=0.0),
                         np.max(self.l - Ax, initial=0.0), np.max(Ax - self.u, initial=0.0)))

    def objective(self, x) -> float:
        return float(0.5 * x @ self.H @ x + self.g @ x)


@dataclass(frozen=True)
class QPResult:
    x: np.ndarray
    ok: bool
    status: str
    iterations: int


def _clip_inf(v):
    return np.clip(v, -_INF, _INF)


def _solve_proxsuite(p: QPProblem, tol: float) -> QPResult:
    from proxsuite import proxqp
    n, m = p.g.shape[0], p.A.shape[0]
    qp = proxqp.dense.QP(n, 0, m, True)
    qp.settings.eps_abs = tol
    qp.settings.eps_rel = 0.0
    qp.settings.verbose = False
    qp.init(p.H, p.g, None, None, p.A, _clip_inf(p.l), _clip_inf(p.u), _clip_inf(p.lb), _clip_inf(p.ub))
    qp.solve()
    st = qp.results.info.status
    ok = st == proxqp.QPSolverOutput.PROXQP_SOLVED
    return QPResult(np.array(qp.results.x), bool(ok), str(st).rsplit(".", 1)[-1], int(qp.results.info.iter))


def _solve_daqp(p: QPProblem, tol: float) -> QPResult:
    import daqp
    bu = np.ascontiguousarray(np.concatenate([p.ub, p.u]).clip(-_INF, _INF))
    bl = np.ascontiguousarray(np.concatenate([p.lb, p.l]).clip(-_INF, _INF))
    sense = np.zeros(bu.shape[0], dtype=np.int32)
    x, _, flag, info = daqp.solve(np.ascontiguousarray(p.H), np.ascontiguousarray(p.g), np.ascontiguousarray(p.A),
                                  bu, bl, sense, primal_tol=tol, dual_tol=tol)
    return QPResult(np.array(x), flag == 1, f"exitflag {flag}", int(info.get("iterations", 0)))


def _solve_osqp(p: QPProblem, tol: float) -> QPResult:
    import osqp
    from scipy import sparse
    n = p.g.shape[0]
    A = sparse.csc_matrix(np.vstack([np.eye(n), p.A]))
    solver = osqp.OSQP()
    solver.setup(P=sparse.csc_matrix(np.triu(p.H)), q=p.g, A=A, l=np.concatenate([p.lb, p.l]).clip(-_INF, _INF),
                 u=np.concatenate([p.ub, p.u]).clip(-_INF, _INF), eps_abs=tol, eps_rel=0.0, polishing=False,
                 verbose=False, max_iter=20000)
    r = solver.solve(raise_error=False)          # a failed solve is reported through the status
    st = r.info.status
    return QPResult(np.array(r.x), st == "solved", st, int(r.info.iter))


def _solve_quadprog(p: QPProblem, tol: float) -> QPResult:
    import quadprog
    n = p.g.shape[0]
    rows, rhs = [], []
    for M, lo, hi in ((np.eye(n), p.lb, p.ub), (p.A, p.l, p.u)):
        for k in range(M.shape[0]):              # two-sided rows as two one-sided ones; infinite sides dropped
            if lo[k] > -_INF:
                rows.append(M[k])
                rhs.append(lo[k])
            if hi[k] < _INF:
                rows.append(-M[k])
                rhs.append(-hi[k])
    C = np.array(rows).T if rows else np.zeros((n, 0))
    try:
        x, _, _, iters, _, _ = quadprog.solve_qp(p.H, -p.g, C, np.array(rhs), 0)
    except ValueError as e:                      # quadprog signals infeasibility by an exception
        return QPResult(np.zeros(n), False, str(e), 0)
    return QPResult(np.array(x), True, "solved", int(iters[0]))


_DISPATCH = {"proxsuite": _solve_proxsuite, "daqp": _solve_daqp, "osqp": _solve_osqp, "quadprog": _solve_quadprog}


def solve_qp(problem: QPProblem, solver: str = DEFAULT_SOLVER, tol: float = 1e-9) -> QPResult:
    """Solve `problem` with one of SOLVERS. The result is checked against the problem's own bounds: a solver that
    claims success with a violation above 1e3 * tol + 1e-9 is reported as not ok."""
    try:
        fn = _DISPATCH[solver]
    except KeyError:
        raise ValueError(f"unknown QP solver '{solver}'; known: {', '.join(SOLVERS)}") from None
    r = fn(problem, tol)
    if r.ok and (not np.all(np.isfinite(r.x)) or problem.violation(r.x) > 1e3 * tol + 1e-9):
        return QPResult(r.x, False, f"{r.status} (bounds violated by {problem.violation(r.x):.2e})", r.iterations)
    return r
