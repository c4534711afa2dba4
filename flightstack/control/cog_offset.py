"""The observed roll/pitch disturbance as a CoG offset that belongs to the links, so that it turns with them while
the joints move.

In hover the torque observer (torque_observer.py) learns the unmodelled torque as a constant of the {CoG} frame.
Most of it is gravity acting at a CoG that is not where the description puts it: tau = M d x g ({CoG}), d the
offset. But the offset belongs to the links' masses, each fixed in its own link frame, so when the joints move it
turns with them (a transform of the quad turns q1_yaw by pi: the 2.2 Nm of a 3 cm offset swings to 0.9 Nm about
the other axis within 10 s), and a {CoG}-frame constant goes stale faster than the observer (2.5/s) relearns it.

Only the component of d across gravity is observable at one pose, and nothing says which links carry it. The
unknowns are the segments' mass moments theta_k = m_k delta_k, each fixed in its own frame, so that at a pose q

    M d(q) = sum_k R_k(q) theta_k      (root coordinates, R_k the segment's rotation in the root frame)

and every pose at which the offset was learned (the start of each transform) gives the two components of M d across
gravity: linear equations H theta = y. With no other information every kilogram is taken as equally likely to sit
off its described place (prior theta_k ~ N(0, s^2 m_k I)), and theta is the minimum-norm solution of all the
equations so far, theta = W H^T (H W H^T)^-1 y with W = diag(m_k) (the posterior mean). After one pose it gives
every segment the same shift; after the normal and the transformed pose it has seen the offset from two sides
(the way back of a transform then predicts the 3 cm offset's torque within 0.02 Nm, a 0.3 kg error on one link
within 0.1-0.4 Nm, instead of 0.5-1.5 Nm from one pose). The torque this predicts at the current pose, relative to
the anchor pose, is fed forward as a modelled external torque; the observer keeps learning what it misses.
"""
from __future__ import annotations

import numpy as np

from flightstack.control.linalg import cross3
from flightstack.model.momentum import segment_arrays


def offset_from_torque(tau_cog, R_world_cog, mass: float, gravity: float) -> np.ndarray:
    """d ({CoG}) with M d x g = tau, g = R^T (0, 0, -gravity) the gravity in {CoG}: the minimum-norm solution, the
    part of tau about gravity's own axis (no CoG offset makes it) left out: d = g x tau / (M |g|^2)."""
    g = np.asarray(R_world_cog, float).T @ np.array([0.0, 0.0, -gravity])
    return cross3(g, np.asarray(tau_cog, float)) / (mass * float(g @ g))


def offset_torque(d_cog, R_world_cog, mass: float, gravity: float) -> np.ndarray:
    """tau = M d x g ({CoG}): gravity's torque about the modelled CoG of a mass M whose CoG is at d from it."""
    g = np.asarray(R_world_cog, float).T @ np.array([0.0, 0.0, -gravity])
    return mass * cross3(np.asarray(d_cog, float), g)


def segment_rotations(model) -> np.ndarray:
    """Root-frame rotation [K,3,3] of every mass segment of `segment_arrays` (a link's, or an inter-joint's), the
    same order, without the rest of the segment arrays (every tick of a transform)."""
    a = model.arrays
    extra_link = a.extra_link.astype(np.int64) % model.n
    return np.concatenate([np.repeat(model.link_R_root, 3, axis=0), model.joint_R_root,
                           model.link_R_root[extra_link]])


def offset_rows(model, R_world_cog, gravity: float) -> tuple[np.ndarray, np.ndarray]:
    """(H (2 x 3K), E (2 x 3)) of one pose: E an orthonormal basis of the plane across gravity (root coordinates),
    H theta = E M d the two components of M d = sum_k R_k theta_k that gravity's torque can see."""
    g_root = model.R_des.T @ (np.asarray(R_world_cog, float).T @ np.array([0.0, 0.0, -gravity]))
    E = np.linalg.svd(g_root.reshape(1, 3))[2][1:]
    R = segment_rotations(model)
    return np.einsum("ai,kij->akj", E, R).reshape(2, -1), E


def segment_masses(model) -> np.ndarray:
    return segment_arrays(model)[0]


def min_norm_moments(rows, values, masses) -> np.ndarray:
    """theta = W H^T (H W H^T)^-1 y, W = diag(m_k) per component (the mass-weighted minimum-norm solution of
    H theta = y; a relative 1e-9 ridge keeps two near-equal poses solvable)."""
    H, y = np.asarray(rows, float), np.asarray(values, float)
    w = np.repeat(np.asarray(masses, float), 3)
    G = (H * w) @ H.T
    G[np.diag_indices_from(G)] += 1e-9 * np.trace(G) / len(y)
    return w * (H.T @ np.linalg.solve(G, y))


def moments_offset(model, theta, mass: float) -> np.ndarray:
    """d(q) = sum_k R_k(q) theta_k / M (root coordinates) at the model's current pose."""
    R = segment_rotations(model)
    return np.einsum("kij,kj->i", R, np.asarray(theta, float).reshape(-1, 3)) / mass


def spread_offset(model, rotations_anchor, d_root_anchor) -> np.ndarray:
    """d(q) = sum_k m_k R_k(q) R_k(q_a)^T d_a / sum_k m_k (root coordinates): the anchor's offset d_a, spread over
    the segments by mass and carried by each in its own frame, at the model's current pose."""
    masses = segment_masses(model)
    R_now = segment_rotations(model)
    local = np.einsum("kji,j->ki", rotations_anchor, np.asarray(d_root_anchor, float))     # R_k(q_a)^T d_a
    return np.einsum("k,kij,kj->i", masses, R_now, local) / masses.sum()


class CogOffsetTracker:
    """The learned CoG offset carried through joint motions. `anchor` at the start of each (the observer's
    roll/pitch estimate read as an offset at this pose: one more pair of equations, replacing an older one of the
    same pose), `change` on every tick of it (the predicted offset's torque now minus at the anchor, {CoG}),
    `release` at its end, `reset` on the ground or when the description changes (a payload)."""

    MAX_POSES = 8
    SAME_POSE_RAD = 0.05

    def __init__(self):
        self.active = False
        self._poses: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []    # (q, H, y)
        self._theta: np.ndarray | None = None
        self._d_cog_anchor = np.zeros(3)
        self._desc = None

    def reset(self) -> None:
        self.release()
        self._poses.clear()

    def anchor(self, model, tau_hat, R_world_cog, gravity: float) -> None:
        if model.desc is not self._desc:
            self._poses.clear()
            self._desc = model.desc
        d_root = model.R_des.T @ offset_from_torque(tau_hat, R_world_cog, model.mass, gravity)
        H, E = offset_rows(model, R_world_cog, gravity)
        y = E @ (model.mass * d_root)
        q = model.q.copy()
        self._poses = [p for p in self._poses if float(np.max(np.abs(p[0] - q), initial=0.0)) > self.SAME_POSE_RAD]
        self._poses = (self._poses + [(q, H, y)])[-self.MAX_POSES:]
        self._theta = min_norm_moments(np.vstack([p[1] for p in self._poses]),
                                       np.concatenate([p[2] for p in self._poses]), segment_masses(model))
        self._d_cog_anchor = model.R_des @ moments_offset(model, self._theta, model.mass)
        self.active = True

    def change(self, model, R_world_cog, gravity: float) -> np.ndarray:
        """Predicted torque of the offset now minus that at the anchor ({CoG}, both at attitude R_world_cog: the
        change the joints make, not the tilt's)."""
        if not self.active:
            return np.zeros(3)
        d_cog = model.R_des @ moments_offset(model, self._theta, model.mass)
        return offset_torque(d_cog - self._d_cog_anchor, R_world_cog, model.mass, gravity)

    def release(self) -> None:
        self.active = False
