"""Controllability of a pose at hover: the feasible control force polygon and torque convex with free angles, with
the rolls frozen at the hover allocation, and after singularity avoidance (Figs. 4, 7, 8; eqs 5-10, 77-89)."""
from __future__ import annotations

import numpy as np

from flightstack.control import two_stage as ts
from flightstack.control.controller import allocation_config
from flightstack.control.pose_feasibility import hover_allocation
from flightstack.model import controllability as ctl
from flightstack.model.robot_model import RobotModel


def volume_at_hover(desc, pose_name: str, registry) -> dict:
    """f_min/tau_min free (eqs 7, 10), with the rolls frozen at the hover allocation (eqs 77-81), and after the
    singularity avoidance of sec. 3.6.2 has settled."""
    pose = desc.pose(pose_name)
    model = RobotModel(desc).update(pose.q, np.zeros(desc.n_links), np.zeros(desc.n_links))
    model.set_pose_attitude(pose.body_rpy)
    cfg = allocation_config(registry, desc, 0.01)
    plain = cfg.copy()
    plain[ts.CFG_SING_ENABLE] = 0.0
    plain[ts.CFG_SR_ENABLE] = 0.0
    lam0, phi0, theta0, info0 = hover_allocation(model, plain)
    avoid = cfg.copy()
    avoid[ts.CFG_SING_ENABLE] = 1.0
    avoid[ts.CFG_SING_HYST] = 0.0       # static analysis: no hysteresis, no ramp
    avoid[ts.CFG_SING_STEP] = 10.0
    lam1, phi1, theta1, info1 = hover_allocation(model, avoid, settle_ticks=2)
    f_free, tau_free = ctl.controllability(model)
    f79_fixed = eq79_force_minimum(model, phi0, theta0)
    f79_avoid = eq79_force_minimum(model, phi1, theta1)
    locked = int(info1[ts.INFO_LOCKED])
    return {
        "pose": pose_name, "n_rotors": desc.n_rotors, "mass_kg": model.mass,
        "f_min": f_free, "tau_min": tau_free,
        "hover_thrust": lam0.tolist(), "hover_phi": phi0.tolist(), "hover_theta": theta0.tolist(),
        "f_min_fixed_roll": float(info0[ts.INFO_F_FIXED]), "tau_min_fixed_roll": float(info0[ts.INFO_TAU_FIXED]),
        "f_min_after_avoidance": float(info1[ts.INFO_F_FIXED]),
        "tau_min_after_avoidance": float(info1[ts.INFO_TAU_FIXED]),
        "avoidance_active": bool(int(info1[ts.INFO_BRANCH]) & ts.BRANCH_SINGULARITY),
        "avoidance_roll_offset": float(info1[ts.INFO_SING_OFFSET]),
        "avoidance_phi": phi1.tolist(), "avoidance_thrust": lam1.tolist(),
        "f_min_fixed_roll_eq79": f79_fixed, "f_min_after_avoidance_eq79": f79_avoid,
        "locked_rotors": [i for i in range(desc.n_rotors) if locked >> i & 1],
        "offset_rotor": int(info1[ts.INFO_SING_ROTOR]),
        "bounds_met_after_avoidance": not bool(info1[ts.INFO_BOUND_UNMET]),
        "bounds": {"f_min": float(cfg[ts.CFG_SING_F_MIN]), "tau_min": float(cfg[ts.CFG_SING_TAU_MIN])},
        "_model": model, "_phi_fixed": phi0, "_theta_fixed": theta0, "_phi_avoid": phi1, "_theta_avoid": theta1,
    }


def eq79_force_minimum(model, phi, theta) -> float:
    """f'_min of V'_F (eq 77) with eq 79's generators as written (the exact d u / d theta form is f_min_fixed_roll).

    Where they differ (every pose whose links are not level, e.g. the rhombus: 0.107 exact against 0.016 eq 79 at the
    hover rolls), the exact form is what a frozen roll allows: eq 79 takes the lateral force direction from the link
    yaw and the roll alone, which for a link rolled -pi/2 in a vertical plane no longer describes the pitch axis."""
    m = RobotModel(model.desc).update(model.q, np.asarray(phi, float), np.asarray(theta, float), model.R_des)
    return float(ctl.guaranteed_min_force(ctl.eq79_force_generators(m.link_R, np.asarray(phi, float))))


def _zonotope_vertices(gen):
    signs = np.array(np.meshgrid(*[[-1.0, 1.0]] * gen.shape[0])).reshape(gen.shape[0], -1).T
    return signs @ gen


def plot_volume(report: dict, path: str) -> None:
    """Force polygons (top row) and torque convexes with their inscribed circle/sphere (bottom row) for free angles,
    rolls frozen at hover, and after singularity avoidance, as in Figs. 4, 7 and 8."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    from scipy.spatial import ConvexHull

    m = report["_model"]
    cases = [("free angles", ctl.free_force_generators(m.n), ctl.free_torque_generators(m.rotor_p),
              report["f_min"], report["tau_min"])]
    for label, phi, theta, fk, tk in (("rolls fixed at hover", report["_phi_fixed"], report["_theta_fixed"],
                                       "f_min_fixed_roll", "tau_min_fixed_roll"),
                                      ("after singularity avoidance", report["_phi_avoid"], report["_theta_avoid"],
                                       "f_min_after_avoidance", "tau_min_after_avoidance")):
        mm = RobotModel(m.desc).update(m.q, phi, theta, m.R_des)
        cases.append((label, ctl.fixed_roll_force_generators(mm.link_R, phi, theta),
                      ctl.fixed_roll_torque_generators(mm.link_R, mm.rotor_p, phi), report[fk], report[tk]))
    fig = plt.figure(figsize=(13, 8.5))
    fig.suptitle(f"Feasible control volume, pose '{report['pose']}'")
    t = np.linspace(0, 2 * np.pi, 200)
    for c, (label, fg, tg, fmin, tmin) in enumerate(cases):
        ax = fig.add_subplot(2, 3, c + 1)
        pts = _zonotope_vertices(fg)
        if np.linalg.matrix_rank(pts - pts.mean(0)) == 2:
            hull = ConvexHull(pts)
            poly = pts[hull.vertices]
            ax.fill(poly[:, 0], poly[:, 1], alpha=0.3, color="tab:blue")
        else:
            ax.plot(pts[:, 0], pts[:, 1], color="tab:blue")
        ax.plot(fmin * np.cos(t), fmin * np.sin(t), color="tab:red", label=f"f_min = {fmin:.3f}")
        ax.set_aspect("equal")
        ax.set_title(f"force polygon: {label}")
        ax.set_xlabel("f_x (normalised)")
        ax.set_ylabel("f_y (normalised)")
        ax.legend(loc="upper right", fontsize=8)
        ax3 = fig.add_subplot(2, 3, c + 4, projection="3d")
        pts3 = _zonotope_vertices(tg)
        if np.linalg.matrix_rank(pts3 - pts3.mean(0)) == 3:
            hull = ConvexHull(pts3)
            ax3.add_collection3d(Poly3DCollection(pts3[hull.simplices], alpha=0.15, facecolor="tab:blue",
                                                  edgecolor="none"))
        u, v = np.mgrid[0:2 * np.pi:24j, 0:np.pi:12j]
        ax3.plot_wireframe(tmin * np.cos(u) * np.sin(v), tmin * np.sin(u) * np.sin(v), tmin * np.cos(v),
                           color="tab:red", linewidth=0.4)
        lim = max(np.abs(pts3).max(), 1e-3)
        ax3.set_xlim(-lim, lim)
        ax3.set_ylim(-lim, lim)
        ax3.set_zlim(-lim, lim)
        ax3.set_title(f"torque convex, tau_min = {tmin:.3f} Nm", fontsize=9)
        ax3.set_xlabel("tau_x")
        ax3.set_ylabel("tau_y")
        ax3.set_zlabel("tau_z")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
