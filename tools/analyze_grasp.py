"""`dragon analyze grasp-force`: the maximum contact force of a two-point grasp with and without the vectored thrust
as internal wrench (paper eqs 98-102, sec. 5.4.1), and the per-tick plan of eq 93 at the reference contact force."""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares

from flightstack.grasp.contact_force import lateral_forces, max_contact_force_for
from flightstack.grasp.statics import grasp_geometry, plan_internal_wrench
from flightstack.model.robot_model import RobotModel


class GraspInputError(ValueError):
    """Input the analysis cannot use; the message says which and why."""


def _grasp_points(model, desc):
    """Contact reference points (end-effector centres) and the first/last yaw-joint axis points, root coordinates."""
    e0, e1 = desc.end_effectors[0], desc.end_effectors[-1]
    a = model.arrays
    def yaw_point(j):
        return model.joint_o_root[j] + model.joint_R_root[j][:, 0] * a.joint_offset[j]
    return (model.point_root(e0.link, e0.position), model.point_root(e1.link, e1.position),
            yaw_point(0), yaw_point(desc.n_links - 2))


def grasp_joint_angles_for_width(desc, width: float) -> np.ndarray:
    """Joint angles of the planar grasp form of sec. 5.4.1 for an object of `width`: every pitch joint 0, the inner yaw
    joints at the regular polygon's 2 pi / N (pi/2 for the quad), and the first and last yaw joints chosen so that the
    two contacts and the first and last joint points form a trapezoid (contact line parallel to the joint line) with
    the end-effector surfaces `width` apart."""
    n = desc.n_links
    if n < 3 or len(desc.end_effectors) < 2:
        raise GraspInputError("the grasp form needs at least three links and two end effectors")
    e0, e1 = desc.end_effectors[0], desc.end_effectors[-1]
    gap = width + e0.radius + e1.radius
    model = RobotModel(desc)
    q = np.zeros(desc.n_joints)
    q[1::2] = 2.0 * math.pi / n
    lo = [desc.joints[0].yaw_limit[0], desc.joints[-1].yaw_limit[0]]
    hi = [desc.joints[0].yaw_limit[1], desc.joints[-1].yaw_limit[1]]
    zeros = np.zeros(n)

    def residual(x):
        qq = q.copy()
        qq[1], qq[-1] = x
        model.update(qq, zeros, zeros)
        c1, c2, j1, j2 = _grasp_points(model, desc)
        d, dj = c1 - c2, j1 - j2
        return [np.linalg.norm(d) - gap, (d[0] * dj[1] - d[1] * dj[0]) / max(np.linalg.norm(dj), 1e-9)]

    # the two conditions have several local minima: start from the best points of a coarse grid, and of the exact
    # solutions keep the one nearest the regular polygon (the quad's nearest the normal form)
    nominal = np.array([q[1], q[-1]])
    grid = [np.array([a, b]) for a in np.linspace(lo[0], hi[0], 13)[1:-1] for b in np.linspace(lo[1], hi[1], 13)[1:-1]]
    starts = [np.clip(nominal, np.array(lo) + 1e-6, np.array(hi) - 1e-6)]
    starts += sorted(grid, key=lambda x: float(np.sum(np.square(residual(x)))))[:6]
    found = []
    for x0 in starts:
        sol = least_squares(residual, x0, bounds=(lo, hi), xtol=1e-14, ftol=1e-14, gtol=1e-14)
        if np.all(np.abs(residual(sol.x)) < 1e-7):
            found.append(sol.x)
    if not found:
        raise GraspInputError(f"--width {width:g}: no planar grasp form of this robot holds an object of that width "
                              f"(pass the joint angles with --q)")
    q[1], q[-1] = min(found, key=lambda x: float(np.sum(np.square(x - nominal))))
    return q


def grasp_force_report(desc, width: float, q=None, f_bar: float = 10.0, tau_max: float | None = None,
                       f_c_ref: float = 10.0, w1: float = 4.0, w2: float = 1.0) -> dict:
    """The figures of `dragon analyze grasp-force` (sec. 5.4.1) for the description `desc`."""
    if not (np.isfinite(width) and width > 0):
        raise GraspInputError(f"width must be a finite number > 0 (m), got {width!r}")
    q_given = q is not None
    if q_given:
        q = np.asarray(q, dtype=float)
        if q.shape != (desc.n_joints,) or not np.all(np.isfinite(q)):
            raise GraspInputError(f"q must be {desc.n_joints} finite joint angles (rad)")
    else:
        q = grasp_joint_angles_for_width(desc, width)
    tau_max = desc.joint_servo.max_torque if tau_max is None else float(tau_max)
    model = RobotModel(desc).update(q, np.zeros(desc.n_links), np.zeros(desc.n_links))
    geo = grasp_geometry(model)
    assisted, joint_only = max_contact_force_for(geo, f_bar, tau_max)
    if not np.isfinite(joint_only):
        raise GraspInputError("at these joint angles the contact forces load no joint (the contacts lie on one line "
                              "with every joint axis): no grasp to evaluate")
    plan = plan_internal_wrench(geo, f_c_ref, w1, w2)
    c1, c2, _, _ = _grasp_points(model, desc)
    r = geo.radii
    return {
        "robot": desc.name,
        "width_m": float(width),
        "q": q.tolist(),
        "q_from_width": not q_given,
        "contact_gap_m": float(np.linalg.norm(c1 - c2) - r[0] - r[1]),
        "f_bar_n": float(f_bar),
        "tau_max_nm": tau_max,
        "robot_mass_kg": float(model.mass),
        "f_c_max_thrust_assisted_n": assisted.f_c,
        "f_c_max_joint_only_n": joint_only,
        "assisted_over_joint_only": assisted.f_c / joint_only if joint_only > 0 else None,
        "joint_torque_at_max_nm": assisted.tau_q.tolist(),
        "lateral_force_at_max_n": lateral_forces(assisted.F_in, geo.R_cog_root).tolist(),
        "solver": {"method": "SLSQP", "success": assisted.success, "message": assisted.message,
                   "iterations": assisted.iterations},
        "f_c_ref_n": float(f_c_ref),
        "weights": {"w1": float(w1), "w2": float(w2)},
        "joint_torque_planned_joint_only_nm": plan.tau_joint_only.tolist(),
        "joint_torque_planned_assisted_nm": plan.tau_planned.tolist(),
        "internal_force_link_n": plan.f_in_link.tolist(),
    }
