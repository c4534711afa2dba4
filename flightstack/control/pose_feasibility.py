"""Can the rotors hold a pose at hover within their limits? The allocation (sections 3.3, eqs 45-69) of the hover
wrench [0, 0, m g, 0, 0, 0] for the pose, with the description's gimbal roll/pitch limits and thrust limits: what it
leaves unmet (INFO_RESIDUAL, N and Nm) is what the robot cannot hold there. A transform to a pose the robot cannot
hover in, or through one, ends in a crash: a quad whose gimbals pitch at most 0.5 rad fell out of the `transformed`
pose (its links pitched 0.6 rad; 4 N of the hover wrench unmet), in silence.

Used by the vehicle before a transform (XFORM_CHECK) and by `dragon analyze volume` (tools/analyze_volume.py)."""
from __future__ import annotations

import numpy as np

from flightstack.model.robot_model import RobotModel
from params.rotation import so3_exp, so3_log

from . import two_stage as ts

# fractions of the way along a transform's joint and attitude profile at which the pose is checked (the end included)
PATH_FRACTIONS = (0.25, 0.5, 0.75, 1.0)


def gimbal_limits(desc) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(roll_lo, roll_hi, pitch_lo, pitch_hi) per link, from the description."""
    links = desc.links
    return (np.array([l.gimbal.roll_limit[0] for l in links]), np.array([l.gimbal.roll_limit[1] for l in links]),
            np.array([l.gimbal.pitch_limit[0] for l in links]), np.array([l.gimbal.pitch_limit[1] for l in links]))


def hover_allocation(model: RobotModel, cfg, settle_ticks: int = 1):
    """Allocate w_tr = w_des = [0, 0, m g, 0, 0, 0] for the model's pose within the description's limits; returns
    (lam, phi, theta, info). With singularity avoidance enabled, run enough ticks for its hysteresis and ramp."""
    n = model.n
    a = model.arrays
    w = np.array([0.0, 0.0, model.mass * model.desc.gravity, 0.0, 0.0, 0.0])
    lo, hi, plo, phi_ = gimbal_limits(model.desc)
    sing = np.zeros(ts.N_SING)
    lam, phi, theta = np.zeros(n), np.zeros(n), np.zeros(n)
    info = np.zeros(ts.N_INFO)
    for _ in range(settle_ticks):
        out = [np.zeros(n) for _ in range(5)]
        # zero guesses every tick: near gimbal lock stage 1 has several solutions, the analysis wants one
        ts.allocate(ts.METHOD_PROPOSED, w, w, np.zeros(3), model.cog_root, model.link_R_root, model.link_o_root,
                    model.s_fixed, a.total_mass, a.gimbal, model.R_des, np.zeros(n), np.zeros(n), np.zeros((n, 3)),
                    cfg, lo, hi, plo, phi_, sing, *out, info)
        lam, phi, theta = out[0], out[1], out[2]
    return lam, phi, theta, info


def static_config(cfg) -> np.ndarray:
    """The allocation configuration of a static check: singularity avoidance and Alg. 1 off (one tick, no history)."""
    plain = np.array(cfg, dtype=float)
    plain[ts.CFG_SING_ENABLE] = 0.0
    plain[ts.CFG_SR_ENABLE] = 0.0
    return plain


def pose_hover_allocation(desc, pose_name: str, cfg):
    """hover_allocation of a named pose of `desc` (its joints and body attitude; gimbals level before the
    allocation chooses them), with the static check's configuration (static_config)."""
    pose = desc.pose(pose_name)
    model = RobotModel(desc).update(np.asarray(pose.q, dtype=float), np.zeros(desc.n_links), np.zeros(desc.n_links))
    model.set_pose_attitude(pose.body_rpy)
    return hover_allocation(model, static_config(cfg))


def hover_shortfall(model: RobotModel, q, R_body, cfg) -> float:
    """What the hover allocation leaves unmet (||w - Q lambda||) with the joints at q and the body attitude R_body;
    `model` is updated to that pose (gimbals level: the allocation chooses them)."""
    n = model.desc.n_links
    model.update(np.asarray(q, dtype=float), np.zeros(n), np.zeros(n), np.asarray(R_body, dtype=float))
    return float(hover_allocation(model, static_config(cfg))[3][ts.INFO_RESIDUAL])


def path_shortfall(model: RobotModel, q0, R0, q1, R1, cfg, fractions=PATH_FRACTIONS) -> tuple[float, float]:
    """(the largest hover shortfall at `fractions` of the way from (q0, R0) to (q1, R1), the fraction where it is):
    the transform's synchronised joint profile is linear in q, its attitude moves along the geodesic."""
    q0, q1 = np.asarray(q0, dtype=float), np.asarray(q1, dtype=float)
    R0 = np.asarray(R0, dtype=float)
    w = so3_log(R0.T @ np.asarray(R1, dtype=float))
    worst, where = 0.0, 1.0
    for s in fractions:
        short = hover_shortfall(model, q0 + s * (q1 - q0), R0 @ so3_exp(s * w), cfg)
        if short > worst:
            worst, where = short, s
    return worst, where
