"""The observed roll/pitch disturbance as a CoG offset that belongs to the links, so that it turns with them while
the joints move.

In hover the torque observer (torque_observer.py) learns the unmodelled torque as a constant of the {CoG} frame.
Most of it is gravity acting at a CoG that is not where the description puts it: tau = M d x g ({CoG}), d the
offset. But the offset belongs to the links' masses, each fixed in its own link frame, so when the joints move it
turns with them (a transform of the quad turns q1_yaw by pi: the 2.2 Nm of a 3 cm offset swings to 0.9 Nm about
the other axis within 10 s), and a {CoG}-frame constant goes stale faster than the observer (2.5/s) relearns it.

Only the component of d across gravity is observable at one pose, and nothing says which links carry it. With no
other information every kilogram is taken as equally likely to sit off its described place (the minimum-norm
attribution: minimise sum m_k |delta_k|^2 subject to sum m_k delta_k = M d, which gives every segment the same
shift delta_k = d at the pose where d was learned), each segment's share fixed in its own frame:

    d(q) = sum_k m_k R_k(q) R_k(q_a)^T d_a / M      (root coordinates)

R_k the segment's rotation in the root frame at the current pose q and at the anchor pose q_a. The torque it
predicts relative to the anchor is fed forward as a modelled external torque; the observer keeps learning only
what this prediction misses (an error carried by one link, a thrust-coefficient spread, which also turns with its
link, or a vertical offset the anchor pose could not see).
"""
from __future__ import annotations

import numpy as np

from flightstack.model.momentum import segment_inertias


def offset_from_torque(tau_cog, R_world_cog, mass: float, gravity: float) -> np.ndarray:
    """d ({CoG}) with M d x g = tau, g = R^T (0, 0, -gravity) the gravity in {CoG}: the minimum-norm solution, the
    part of tau about gravity's own axis (no CoG offset makes it) left out: d = g x tau / (M |g|^2)."""
    g = np.asarray(R_world_cog, float).T @ np.array([0.0, 0.0, -gravity])
    return np.cross(g, np.asarray(tau_cog, float)) / (mass * float(g @ g))


def offset_torque(d_cog, R_world_cog, mass: float, gravity: float) -> np.ndarray:
    """tau = M d x g ({CoG}): gravity's torque about the modelled CoG of a mass M whose CoG is at d from it."""
    g = np.asarray(R_world_cog, float).T @ np.array([0.0, 0.0, -gravity])
    return mass * np.cross(np.asarray(d_cog, float), g)


def segment_rotations(model) -> np.ndarray:
    """Root-frame rotation [K,3,3] of every mass segment of `segment_inertias` (a link's, or an inter-joint's)."""
    return np.array([model.joint_R_root[inter] if inter is not None else model.link_R_root[link]
                     for _, _, _, link, inter in segment_inertias(model)])


def spread_offset(model, rotations_anchor, d_root_anchor) -> np.ndarray:
    """d(q) = sum_k m_k R_k(q) R_k(q_a)^T d_a / sum_k m_k (root coordinates): the anchor's offset d_a, spread over
    the segments by mass and carried by each in its own frame, at the model's current pose."""
    segs = segment_inertias(model)
    masses = np.array([s[0] for s in segs])
    R_now = segment_rotations(model)
    local = np.einsum("kji,j->ki", rotations_anchor, np.asarray(d_root_anchor, float))     # R_k(q_a)^T d_a
    return np.einsum("k,kij,kj->i", masses, R_now, local) / masses.sum()


class CogOffsetTracker:
    """The learned CoG offset carried through a joint motion: `anchor` at its start (the observer's roll/pitch
    estimate read as an offset, the segments' rotations kept), `change` on every tick of it (the torque of the
    offset at the current pose minus that at the anchor, {CoG}), `release` at its end."""

    def __init__(self):
        self.active = False
        self._R_anchor: np.ndarray | None = None
        self._d_root = np.zeros(3)
        self._d_cog_anchor = np.zeros(3)

    def anchor(self, model, tau_hat, R_world_cog, gravity: float) -> None:
        d_cog = offset_from_torque(tau_hat, R_world_cog, model.mass, gravity)
        self._d_root = model.R_des.T @ d_cog
        self._d_cog_anchor = d_cog
        self._R_anchor = segment_rotations(model)
        self.active = True

    def change(self, model, R_world_cog, gravity: float) -> np.ndarray:
        """Predicted torque of the offset now minus that of the anchor's offset ({CoG}, both at attitude
        R_world_cog: the change the joints make, not the tilt's)."""
        if not self.active:
            return np.zeros(3)
        d_cog = model.R_des @ spread_offset(model, self._R_anchor, self._d_root)
        return offset_torque(d_cog - self._d_cog_anchor, R_world_cog, model.mass, gravity)

    def release(self) -> None:
        self.active = False
        self._R_anchor = None
