"""One manipulation planning step as the commander calls it at MANIP_RATE_HZ: eqs 170-172 from the object pose,
eqs 173-176 for the whole body, eq 177 for the contact wrench, and the targets handed to the flight controller
(Appendix E: "the desired CoG pose ... from the desired root pose and the desired joint angles based on forward
kinematics"). Pure: every input is an argument, the outputs a frozen dataclass; only the WholeBodyModel's scratch
snapshot is reused."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flightstack.control.external import ExternalWrench

from . import feedback as fb
from .approach import ApproachPlan
from .qp import DEFAULT_SOLVER
from .whole_body import Configuration, PlanStep, WholeBodyModel, plan_step


@dataclass(frozen=True)
class ManipulationTask:
    """What stays fixed while one object is moved: its goal pose, the travel frame (n_1, n_2, eq 170), the contact
    reaction f_eta (eq 177) and, for planning without object feedback, the object's offset ahead of the end
    effector at contact."""
    r_obj_des: np.ndarray      # [2]
    psi_obj_des: float
    n1: np.ndarray             # [3]
    n2: np.ndarray             # [3]
    reaction: np.ndarray       # [3] f_eta, world, on the robot
    contact_offset: np.ndarray  # [2] r_obj - r_ee (horizontal) at contact

    @classmethod
    def from_approach(cls, plan: ApproachPlan, r_obj, r_obj_des, psi_obj_des: float) -> "ManipulationTask":
        r = fb._vec(r_obj, 2, "object position")
        return cls(r_obj_des=fb._vec(r_obj_des, 2, "object goal position").copy(),
                   psi_obj_des=fb._scalar(psi_obj_des, "object goal yaw"), n1=plan.n1.copy(), n2=plan.n2.copy(),
                   reaction=plan.reaction.copy(), contact_offset=r - plan.contact[:2])


@dataclass(frozen=True)
class ManipulationOutput:
    xi: Configuration            # xi^des = xi(t+1) (eq 176)
    q_des: np.ndarray            # joint targets for the servos
    cog_position_des: np.ndarray  # world CoG position at xi^des (forward kinematics)
    R_world_root_des: np.ndarray  # root attitude at xi^des; the {CoG} target is R_world_root_des R_des^T
    external: ExternalWrench     # eq 177 at the end effector, for Controller.set_external_wrenches (eqs 25, 29)
    delta_r: np.ndarray          # eq 170
    e_r: float                   # eq 171
    e_psi: float                 # eq 172
    step: PlanStep


def open_loop_object_position(task: ManipulationTask, r_ee) -> np.ndarray:
    """Planning without object feedback (Table 3, "Zhao et al. 2020"): the object is taken to sit rigidly ahead of
    the end effector as it did at contact, at its goal yaw."""
    return fb._vec(r_ee, 3, "end-effector position")[:2] + task.contact_offset


def limit_step(ask, n1, n2, max_step: float, keep_direction: bool = False) -> np.ndarray:
    """The end-effector displacement asked of the QP in one planning step, each component along n_1, n_2 and e_z
    at most max_step (m).

    keep_direction False: each horizontal component is clipped on its own (a saturated n_1 motion does not scale
    down the yaw correction along n_2; the side push, where the ball slides along the edge and an n_2 motion only
    moves the push point). True: the horizontal part is scaled down as a whole, so its direction stays eq 170's
    Delta r, n_2 : n_1 = k_psi sat(e_psi) : sat(e_r) (the bottom contact: the ball's grip carries the object along
    n_2 with it, so the n_2 motion is the object's sideways drift and must stay that fraction of the travel).
    The vertical component is clipped on its own in both cases."""
    a = fb._vec(ask, 3, "end-effector displacement")
    n1, n2 = fb._vec(n1, 3, "n_1"), fb._vec(n2, 3, "n_2")
    step = fb._scalar(max_step, "max step", nonneg=True)
    s1, s2, sz = float(a @ n1), float(a @ n2), float(a @ fb.E_Z)
    if keep_direction:
        big = max(abs(s1), abs(s2))
        k = 1.0 if big <= step else step / big
        s1, s2 = k * s1, k * s2
    else:
        s1, s2 = float(np.clip(s1, -step, step)), float(np.clip(s2, -step, step))
    return n1 * s1 + n2 * s2 + fb.E_Z * float(np.clip(sz, -step, step))


def manipulation_step(wb: WholeBodyModel, cfg, task: ManipulationTask, xi: Configuration, r_obj=None,
                      psi_obj=None, r_ee=None, solver: str = DEFAULT_SOLVER,
                      max_step: float | None = None, correction=None,
                      keep_direction: bool = False) -> ManipulationOutput:
    """One planning step from the configuration xi (the previous step's xi^des, or the measured one).

    r_obj, psi_obj: the object pose from the motion capture (feedback.object_pose_from_mocap); None for both plans
    without object feedback (open_loop_object_position, e_psi = 0). r_ee: r_ee(t) of eq 169, default the end
    effector at xi; pass the measured one to close the loop through the flight controller's tracking.
    max_step: each component of the end-effector displacement asked of the QP in one step, along n_1, n_2 and e_z,
    is cut to this (m; None: eq 169's full Delta r, up to e-bar_r = 0.32 m a step, which makes every joint run at
    its speed bound). Per component, so the yaw correction along n_2 is not scaled down by a saturated e_r along
    n_1. Delta r itself (the wrench direction of eq 177, the reported step) is unchanged.
    correction: a world 3-vector added to the displacement asked of the QP before that cut (the caller's
    correction of the flight controller's tracking error, e.g. the measured end-effector height).
    keep_direction: cut the horizontal part as a whole instead (limit_step), keeping eq 170's ratio of the n_2 to
    the n_1 motion (the bottom contact, where the ball's grip carries the object along n_2 with it)."""
    ee_xi = wb.ee_position(xi)
    r_ee_t = ee_xi if r_ee is None else fb._vec(r_ee, 3, "end-effector position")
    if (r_obj is None) != (psi_obj is None):
        raise ValueError("give both the object position and yaw, or neither (planning without object feedback)")
    if r_obj is None:
        r_obj, psi_obj = open_loop_object_position(task, r_ee_t), task.psi_obj_des
    delta_r, e_r, e_psi = fb.object_feedback(r_obj, psi_obj, task.r_obj_des, task.psi_obj_des, task.n1, task.n2, cfg)
    f_ee = fb.contact_force(delta_r, cfg.f_fric, task.reaction)
    # eq 175 compares J delta xi with the displacement from xi's own end effector to the target of eq 169
    ask = fb.end_effector_target(r_ee_t, delta_r) - ee_xi
    if correction is not None:
        ask = ask + fb._vec(correction, 3, "correction")
    if max_step is not None:
        ask = limit_step(ask, task.n1, task.n2, max_step, keep_direction)
    step = plan_step(wb, xi, ask, f_ee, cfg, solver=solver)
    new = step.xi
    m = wb._at(new.q)
    return ManipulationOutput(xi=new, q_des=new.q.copy(), cog_position_des=new.r_root + new.R_root @ m.cog_root,
                              R_world_root_des=new.R_root.copy(),
                              external=fb.contact_wrench(wb.ee_link, wb.ee.position, delta_r, cfg.f_fric,
                                                         task.reaction),
                              delta_r=delta_r, e_r=e_r, e_psi=e_psi, step=step)
