"""Straightforward numpy implementation of the same allocation algorithm (eqs 45-69, 31-32).

Not used in flight: it is the oracle the numba kernels are tested against and the baseline `dragon bench control`
compares with. Written independently of the kernels (vectorised numpy, SVD pseudo-inverses, its own gimbal
kinematics from the link frames).
"""
from __future__ import annotations

import numpy as np


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    z, o = np.zeros_like(a), np.ones_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def _drx(a):
    c, s = np.cos(a), np.sin(a)
    z = np.zeros_like(a)
    return np.stack([np.stack([z, z, z], -1), np.stack([z, -s, -c], -1), np.stack([z, c, -s], -1)], -2)


def _dry(a):
    c, s = np.cos(a), np.sin(a)
    z = np.zeros_like(a)
    return np.stack([np.stack([-s, z, c], -1), np.stack([z, z, z], -1), np.stack([-c, z, -s], -1)], -2)


class ReferenceAllocator:
    """Numpy allocation over a RobotModel snapshot's joint-dependent part (link frames, fixed mass moment)."""

    def __init__(self, model):
        a = model.arrays
        self.R = model.link_R_root.copy()
        self.o = model.link_o_root.copy()
        self.Rd = model.R_des.copy()
        self.s_fixed = model.s_fixed.copy()
        self.M = a.total_mass
        self.gpos = a.gimbal[:, 0:3]
        self.d = a.gimbal[:, 3]
        self.m_roll, self.c_roll = a.gimbal[:, 4], a.gimbal[:, 5:8]
        self.m_pitch, self.c_pitch = a.gimbal[:, 8], a.gimbal[:, 9:12]
        self.n = self.R.shape[0]

    def _geometry(self, phi, theta):
        Rx, Ry = _rx(phi), _ry(theta)
        ez_d = np.stack([np.zeros(self.n), np.zeros(self.n), self.d], -1)
        g = self.o + np.einsum("nij,nj->ni", self.R, self.gpos)
        RG = self.R @ Rx
        pf = g + np.einsum("nij,nj->ni", RG, ez_d)
        RF = RG @ Ry
        u = RF[:, :, 2]
        roll_c = g + np.einsum("nij,nj->ni", RG, self.c_roll)
        pitch_c = pf + np.einsum("nij,nj->ni", RF, self.c_pitch)
        cog = (self.s_fixed + self.m_roll @ roll_c + self.m_pitch @ pitch_c) / self.M
        p = (pf - cog) @ self.Rd.T
        uc = u @ self.Rd.T
        return p, uc, Rx, Ry, ez_d

    def wrench_matrix(self, phi, theta):
        p, u, *_ = self._geometry(phi, theta)
        return np.vstack([u.T, np.cross(p, u).T])

    def jacobian(self, lam, phi, theta):
        """d(Q lambda)/d(lambda, phi, theta), CoG shift included (eqs 56-59)."""
        p, u, Rx, Ry, ez_d = self._geometry(phi, theta)
        Rd, R = self.Rd, self.R
        dRx, dRy = _drx(phi), _dry(theta)
        du_dphi = np.einsum("ij,njk,nkl,nl->ni", Rd, R, dRx, Ry[:, :, 2])
        du_dth = np.einsum("ij,njk,nkl,nl->ni", Rd, R, Rx, dRy[:, :, 2])
        dp_dphi = np.einsum("ij,njk,nkl,nl->ni", Rd, R, dRx, ez_d)
        dc_dphi = (self.m_roll[:, None] * np.einsum("ij,njk,nkl,nl->ni", Rd, R, dRx, self.c_roll)
                   + self.m_pitch[:, None] * np.einsum("ij,njk,nkl,nl->ni", Rd, R, dRx,
                                                       ez_d + np.einsum("nij,nj->ni", Ry, self.c_pitch))) / self.M
        dc_dth = self.m_pitch[:, None] * np.einsum("ij,njk,nkl,nl->ni", Rd, R @ Rx, dRy, self.c_pitch) / self.M
        f = lam @ u
        Q = np.vstack([u.T, np.cross(p, u).T])
        Jphi = np.vstack([(lam[:, None] * du_dphi).T,
                          (lam[:, None] * (np.cross(dp_dphi, u) + np.cross(p, du_dphi)) - np.cross(dc_dphi, f)).T])
        Jth = np.vstack([(lam[:, None] * du_dth).T,
                         (lam[:, None] * np.cross(p, du_dth) - np.cross(dc_dth, f)).T])
        return Q, Jphi, Jth

    def _iterate(self, w, lam, phi, theta, free_roll, tol, iter_max):
        steps = 0
        while True:
            Q, Jphi, Jth = self.jacobian(lam, phi, theta)
            eps = w - Q @ lam
            if np.linalg.norm(eps) <= tol or steps >= iter_max:
                return steps, float(np.linalg.norm(eps))
            J = np.hstack([Q, Jphi, Jth]) if free_roll else np.hstack([Q, Jth])
            dx = np.linalg.pinv(J) @ eps
            lam = lam + dx[:self.n]
            if free_roll:
                phi = phi + dx[self.n:2 * self.n]
                theta = theta + dx[2 * self.n:]
            else:
                theta = theta + dx[self.n:]
            self._state = (lam, phi, theta)
            steps += 1

    def rough(self, w, phi_guess, theta_guess, f_in=None, tol=1e-6, iter_max=10):
        """Stage 1 / conventional: eqs 50-61."""
        p, *_ = self._geometry(phi_guess, theta_guess)
        blocks = []
        for i in range(self.n):
            Rc = self.Rd @ self.R[i]
            px = np.array([[0, -p[i, 2], p[i, 1]], [p[i, 2], 0, -p[i, 0]], [-p[i, 1], p[i, 0], 0]])
            blocks.append(np.vstack([Rc, px @ Rc]))
        F = (np.linalg.pinv(np.hstack(blocks)) @ w).reshape(self.n, 3)
        if f_in is not None:
            F = F + f_in
        lam = np.linalg.norm(F, axis=1)
        phi = np.arctan2(-F[:, 1], F[:, 2])
        theta = np.arctan2(F[:, 0], -F[:, 1] * np.sin(phi) + F[:, 2] * np.cos(phi))
        self._state = (lam, phi, theta)
        steps, err = self._iterate(w, lam, phi, theta, True, tol, iter_max)
        lam, phi, theta = self._state
        return lam, phi, theta, steps, err

    def refined(self, w, w_tr, phi, lam_tr, theta_tr, tol=1e-6, iter_max=10):
        """Stage 2: eqs 62-69 with the rolls fixed, initial guess in the increment form (see the kernel)."""
        p, *_ = self._geometry(phi, theta_tr)
        Rx = _rx(phi)
        sel = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
        blocks = []
        for i in range(self.n):
            Rc = self.Rd @ self.R[i] @ Rx[i] @ sel
            px = np.array([[0, -p[i, 2], p[i, 1]], [p[i, 2], 0, -p[i, 0]], [-p[i, 1], p[i, 0], 0]])
            blocks.append(np.vstack([Rc, px @ Rc]))
        F = (np.linalg.pinv(np.hstack(blocks)) @ (w - w_tr)).reshape(self.n, 2)
        F = F + np.stack([lam_tr * np.sin(theta_tr), lam_tr * np.cos(theta_tr)], -1)
        lam = np.linalg.norm(F, axis=1)
        theta = np.arctan2(F[:, 0], F[:, 1])
        self._state = (lam, phi, theta)
        steps, err = self._iterate(w, lam, phi, theta, False, tol, iter_max)
        lam, _, theta = self._state
        return lam, theta, steps, err

    def two_stage(self, w_des, w_tr, phi_guess, theta_guess, tol=1e-6, iter_max=10):
        lam_tr, phi, theta_tr, steps, _ = self.rough(w_tr, phi_guess, theta_guess, tol=tol, iter_max=iter_max)
        lam, theta, steps2, err = self.refined(w_des, w_tr, phi, lam_tr, theta_tr, tol=tol, iter_max=iter_max)
        return lam, phi, theta, steps, steps2, err
