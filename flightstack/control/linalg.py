"""Small dense solvers for the 6-row allocation problems, in numba without LAPACK dispatch overhead."""
from __future__ import annotations

import numpy as np
from numba import njit


def cross3(a, b) -> np.ndarray:
    """a x b of two float64 3-vectors, bit for bit np.cross(a, b) (the same products and differences, in plain
    floats) without np.cross's ~20 us of axis handling: the per-tick observers call it on single vectors."""
    a0, a1, a2 = np.asarray(a, dtype=float).tolist()
    b0, b1, b2 = np.asarray(b, dtype=float).tolist()
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


@njit(cache=True)
def cholesky_solve(A, b):
    """Solve A x = b for a symmetric positive definite A (n <= ~12) by Cholesky; returns x.

    A tiny diagonal regularisation (1e-12 of the mean diagonal) keeps near-singular systems finite."""
    n = A.shape[0]
    L = np.zeros((n, n))
    reg = 1e-12 * (np.trace(A) / n + 1e-300)
    for i in range(n):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                s += reg
                L[i, i] = np.sqrt(s) if s > 0.0 else 1e-150
            else:
                L[i, j] = s / L[j, j]
    y = np.zeros(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    x = np.zeros(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x


@njit(cache=True)
def gram(A, eps):
    """A A^T + eps E by hand (small matrices: avoids BLAS call overhead)."""
    m, n = A.shape
    M = np.empty((m, m))
    for i in range(m):
        for j in range(i + 1):
            s = 0.0
            for k in range(n):
                s += A[i, k] * A[j, k]
            M[i, j] = s
            M[j, i] = s
        M[i, i] += eps
    return M


@njit(cache=True)
def transpose_times(A, y):
    """A^T y by hand."""
    m, n = A.shape
    x = np.zeros(n)
    for k in range(n):
        s = 0.0
        for i in range(m):
            s += A[i, k] * y[i]
        x[k] = s
    return x


@njit(cache=True)
def min_norm_solve(A, b):
    """Minimum-norm solution of A x = b for a full-row-rank A (m x n, m <= n): x = A^T (A A^T)^-1 b = A^# b."""
    return transpose_times(A, cholesky_solve(gram(A, 0.0), b))


@njit(cache=True)
def damped_min_norm_solve(A, b, eps):
    """SR-inverse (eq 76): x = A^T (A A^T + eps E)^-1 b."""
    return transpose_times(A, cholesky_solve(gram(A, eps), b))


@njit(cache=True)
def symmetric_eigen(A, sweeps=30):
    """Eigenvalues and eigenvectors (columns) of a small symmetric matrix by cyclic Jacobi rotations (Golub & Van
    Loan, Matrix Computations, sec. 8.5): A = V diag(ev) V^T, no LAPACK call. Unsorted; stops when the off-diagonal
    mass is below 1e-30 of the total (or after `sweeps` sweeps)."""
    n = A.shape[0]
    a = A.copy()
    V = np.eye(n)
    total = 0.0
    for i in range(n):
        for j in range(n):
            total += a[i, j] * a[i, j]
    for _ in range(sweeps):
        off = 0.0
        for i in range(n):
            for j in range(i + 1, n):
                off += a[i, j] * a[i, j]
        if off <= 1e-30 * total or off == 0.0:
            break
        for p in range(n - 1):
            for q in range(p + 1, n):
                if a[p, q] == 0.0:
                    continue
                tau = (a[q, q] - a[p, p]) / (2.0 * a[p, q])
                t = (1.0 if tau >= 0.0 else -1.0) / (abs(tau) + np.sqrt(1.0 + tau * tau))
                c = 1.0 / np.sqrt(1.0 + t * t)
                s = t * c
                for k in range(n):          # a <- a J (columns p, q)
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(n):          # a <- J^T a (rows p, q)
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                for k in range(n):
                    vkp, vkq = V[k, p], V[k, q]
                    V[k, p] = c * vkp - s * vkq
                    V[k, q] = s * vkp + c * vkq
    ev = np.zeros(n)
    for i in range(n):
        ev[i] = a[i, i]
    return ev, V


@njit(cache=True)
def inverse_sqrt_psd(G):
    """W = G^-1/2 of a symmetric positive semi-definite 6 x 6 G by its eigen-decomposition; a direction whose
    eigenvalue is below 1e-12 of the largest gets 0 (for the bounded stage 2: a wrench direction the free map cannot
    produce, rotors in a line, rank 5, no fixed-roll force can either, so it is withheld)."""
    ev, U = symmetric_eigen(G)
    ev_max = max(np.max(ev), 1e-300)
    W = np.zeros((6, 6))
    for k in range(6):
        g = 1.0 / np.sqrt(ev[k]) if ev[k] > 1e-12 * ev_max else 0.0
        for r in range(6):
            for c in range(6):
                W[r, c] += g * U[r, k] * U[c, k]
    return W


@njit(cache=True)
def floored_whitened_solve(A, W, dw, gain_max):
    """x = A^T V y with A A^T = V diag(s^2) V^T and y = diag(1 / (s max(s, 1/gain_max))) V^T W dw: the minimum-norm
    solution of A x = W dw along directions with s >= 1/gain_max, and only s gain_max of the share along the others
    (the pseudo-inverse's 1/s floored to gain_max; s = 0: nothing). The bounded stage 2's solve
    (allocation.conditioned_increment, joint_load.joint_aware_conditioned_increment); gain_max > 0."""
    s2, V = symmetric_eigen(A @ A.T)
    y = V.T @ (W @ dw)
    floor = 1.0 / gain_max
    for k in range(6):
        s = np.sqrt(max(s2[k], 0.0))
        y[k] = y[k] / (s * max(s, floor)) if s > 1e-12 else 0.0
    return A.T @ (V @ y)
