"""External and internal wrenches in the control framework (sec. 3.5).

Sign convention (one, everywhere): an ExternalWrench is the force and torque the ENVIRONMENT exerts ON the robot
(world frame, eq 16-17), acting at a point fixed to a link. Pose control compensates it by feed-forward,
f_ff = m g - sum f_ex (eq 25) and tau_ff = -sum(tau_ex + p_ex x f_ex) (eq 29), so the rotors produce the opposite:
a wall pushing the end effector with +x makes the allocated net force contain -x. (The lab's two controllers disagree
on this sign; reference jsk_dragon.md 6.1. Tested in tests/test_control_wrenches.py.)

Internal forces (eqs 70-72) are per-rotor vectored forces with zero net force and moment about the CoG that still
load the joints; `internal_forces_from` projects any set of forces onto that null space (eq 97's A_2).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ExternalWrench:
    link: int                                  # link index the acting point is fixed to
    point: tuple[float, float, float]          # acting point in {L_link}
    force: tuple[float, float, float]          # world frame, exerted on the robot
    torque: tuple[float, float, float] = (0.0, 0.0, 0.0)   # world frame


def external_feedforward(model, R_world_cog, wrenches):
    """(sum f_ex world, tau_ff of eq 29 in {CoG}, sum f_ex in {CoG}) for the model snapshot and CoG attitude."""
    R = np.asarray(R_world_cog, dtype=float)
    f_world = np.zeros(3)
    tau = np.zeros(3)
    for w in wrenches:
        f = np.asarray(w.force, dtype=float)
        f_c = R.T @ f
        p = model.point_cog(w.link, w.point)
        tau -= R.T @ np.asarray(w.torque, dtype=float) + np.cross(p, f_c)
        f_world += f
    return f_world, tau, R.T @ f_world


def null_space_projector(model) -> np.ndarray:
    """E - A2^T (A2 A2^T)^-1 A2 with A2 = [E; [p_{F_i} x]] blocks (eq 97), {CoG} coordinates (3N x 3N)."""
    blocks = []
    for p in model.rotor_p:
        px = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
        blocks.append(np.vstack([np.eye(3), px]))
    A2 = np.hstack(blocks)
    return np.eye(A2.shape[1]) - A2.T @ np.linalg.solve(A2 @ A2.T, A2)


def internal_forces_from(model, forces_cog) -> np.ndarray:
    """Project per-rotor forces ({CoG}, N x 3) onto the internal-wrench space (eqs 70-71) and return them in the
    link frames (N x 3), ready for Controller.set_internal_forces."""
    f = np.asarray(forces_cog, dtype=float).reshape(-1)
    f_in = (null_space_projector(model) @ f).reshape(-1, 3)
    return np.array([model.link_R[i].T @ f_in[i] for i in range(model.n)])
