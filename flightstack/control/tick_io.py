"""The controller's tick interface: its inputs (CogState, Targets) and output (ControlOutput), and the numeric
configuration it builds from the parameter registry (allocation_config, pose_gains). Split from controller.py, which
re-exports every name here."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from params.frames import rot_from_rpy
from params.robot_description import RobotDescription

from . import pose_control as pc, two_stage as ts
from .two_stage import INFO_BRANCH, INFO_CONVERGED, INFO_ITER, INFO_ITER_REFINED, INFO_RESIDUAL, INFO_SATURATED


def allocation_config(registry, desc: RobotDescription, dt: float) -> np.ndarray:
    """The cfg vector of two_stage.allocate from the registry (layout constants in two_stage)."""
    get = registry.get
    c = np.zeros(ts.N_CFG)
    c[ts.CFG_TOL] = get("ALLOC_TOL")
    c[ts.CFG_ITER_MAX] = get("ALLOC_ITER_MAX")
    c[ts.CFG_SING_ENABLE] = get("SING_ENABLE")
    c[ts.CFG_SING_F_MIN] = get("SING_F_MIN")
    c[ts.CFG_SING_TAU_MIN] = get("SING_TAU_MIN")
    c[ts.CFG_SING_DPHI] = get("SING_DPHI")
    c[ts.CFG_SING_DPHI_MAX] = max(get("SING_DPHI_MAX"), get("SING_DPHI"))
    c[ts.CFG_SING_STEP] = get("SING_PHI_RATE") * dt
    c[ts.CFG_SING_HYST] = get("SING_HYST_TICKS")
    c[ts.CFG_SR_ENABLE] = get("ALLOC_SR_ENABLE")
    c[ts.CFG_SR_DLAM] = get("ALLOC_SR_DLAM")
    c[ts.CFG_SR_DW] = get("ALLOC_SR_DW")
    c[ts.CFG_SR_EPS0] = get("ALLOC_SR_EPS0")
    c[ts.CFG_SR_ITER] = get("ALLOC_SR_ITER")
    c[ts.CFG_THRUST_MIN] = desc.rotor.thrust_min
    c[ts.CFG_THRUST_MAX] = desc.rotor.thrust_max
    c[ts.CFG_LOCK_ANGLE] = get("SING_LOCK_ANGLE")
    c[ts.CFG_S2_GAIN] = get("ALLOC_S2_GAIN")
    c[ts.CFG_S2_JOINT] = get("ALLOC_S2_JOINT")
    c[ts.CFG_S2_JOINT_BOUND] = get("ALLOC_S2_JBOUND")
    return c


def pose_gains(registry) -> np.ndarray:
    """The gains vector of pose_control from the registry (layout constants in pose_control)."""
    g = np.zeros(pc.N_GAINS)
    get = registry.get
    for base, prefix, axes in ((pc.KP_POS, "POS_KP_", "XYZ"), (pc.KI_POS, "POS_KI_", "XYZ"),
                               (pc.KD_POS, "POS_KD_", "XYZ"), (pc.KP_ATT, "ATT_KP_", "RPY"),
                               (pc.KI_ATT, "ATT_KI_", "RPY"), (pc.KD_ATT, "ATT_KD_", "RPY")):
        for k, a in enumerate(axes):
            g[base + k] = get(prefix + a)
    g[pc.I_MAX_POS] = get("POS_I_MAX_XY")
    g[pc.I_MAX_POS + 1] = get("POS_I_MAX_Z")
    g[pc.ACC_MAX_POS] = get("POS_ACC_MAX_XY")
    g[pc.ACC_MAX_POS + 1] = get("POS_ACC_MAX_Z")
    g[pc.ERR_MAX_POS] = get("POS_ERR_MAX")
    g[pc.I_MAX_ATT] = get("ATT_I_MAX")
    g[pc.ACC_MAX_ATT] = get("ATT_ACC_MAX")
    g[pc.ERR_MAX_ATT] = get("ATT_ERR_MAX")
    return g


@dataclass
class CogState:
    """CoG state of the quasi-static model (world ENU; {CoG} rate)."""
    position: np.ndarray
    velocity: np.ndarray
    R: np.ndarray          # R_{W,CoG}
    omega: np.ndarray      # CoG-frame angular velocity


@dataclass
class Targets:
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    R: np.ndarray = field(default_factory=lambda: np.eye(3))       # desired R_{W,CoG}
    omega: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))   # reference acceleration (world)
    in_air: bool = False      # the robot is off the ground (the commander's airborne): the torque observer runs
    joints_still: bool = True  # no joint trajectory under way (the observer's quasi-static balance holds)
    joint_rate: np.ndarray | None = None   # planned joint trajectory's q_dot (rad/s), None: no planned motion
    joint_acc: np.ndarray | None = None    # and its q_ddot (rad/s^2): the joint reaction feed-forward (momentum)

    @staticmethod
    def hold(position, yaw: float = 0.0) -> "Targets":
        return Targets(np.asarray(position, float).copy(), np.zeros(3), rot_from_rpy(0.0, 0.0, yaw), np.zeros(3),
                       np.zeros(3))


@dataclass
class ControlOutput:
    thrust: np.ndarray
    phi: np.ndarray
    theta: np.ndarray
    thrust_tr: np.ndarray
    theta_tr: np.ndarray
    w_des: np.ndarray
    w_tr: np.ndarray
    errors: np.ndarray       # [e_r world (3), e_R body (3)]
    info: np.ndarray         # two_stage.INFO_* layout

    @property
    def iterations(self) -> int:
        return int(self.info[INFO_ITER])

    @property
    def iterations_refined(self) -> int:
        return int(self.info[INFO_ITER_REFINED])

    @property
    def residual(self) -> float:
        return float(self.info[INFO_RESIDUAL])

    @property
    def branch(self) -> int:
        return int(self.info[INFO_BRANCH])

    @property
    def f_min_fixed_roll(self) -> float:
        return float(self.info[ts.INFO_F_FIXED])

    @property
    def tau_min_fixed_roll(self) -> float:
        return float(self.info[ts.INFO_TAU_FIXED])

    @property
    def saturated(self) -> bool:
        return bool(self.info[INFO_SATURATED])

    @property
    def converged(self) -> bool:
        return bool(self.info[INFO_CONVERGED])
