"""The manipulation settings as the commander reads them: MANIP_* flight parameters plus the limits of the robot
description (joint range, joint speed and torque, rotor thrust range). Built once when the registry's version
changes, never per planning step (the pattern of flightstack.grasp.config)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ManipulationConfig:
    e_r_max: float        # m, e-bar_r of eq 170 (Table 2: 0.32)
    e_psi_max: float      # rad, e-bar_psi of eq 170 (Table 2: 0.5)
    k_psi: float          # m/rad, k_psi of eq 170 (Table 2: 1)
    w1: float             # W_1 = w1 E of eq 173 (Table 2: 0.001)
    w2: float             # W_2 = w2 E of eq 173 (Table 2: 1)
    f_fric: float         # N, f_fric of eq 177 (sec. 5.3: 3.5)
    f_eta: float          # N, |f_eta| of eq 177 (sec. 5.3: 0 side contact, 5 bottom contact)
    rate_hz: float        # planning rate; one QP per step of 1/rate_hz
    root_v_max: float     # m/s, bound on each root translation component per second (0 = none)
    root_w_max: float     # rad/s, bound on each root rotation component per second (0 = none)
    joint_lower: np.ndarray   # [Nj] rad, joint range of the description
    joint_upper: np.ndarray   # [Nj]
    joint_v_max: float    # rad/s (Table 1: 0.31)
    tau_max: float        # Nm, static joint torque bound (Table 1/2: 7)
    thrust_min: float     # N per rotor module
    thrust_max: float     # N per rotor module (Table 1: 30)
    root_z_min: float = -np.inf   # m, world height the root may not plan below (the floor; -inf = none)
    # m, world height no link's rod axis may plan above, the end effector's link excepted (+inf = none): from
    # below a plate, the frames it rests on (whole_body.ceiling_rows)
    ceiling: float = np.inf

    def __post_init__(self):
        for name in ("e_r_max", "e_psi_max", "k_psi", "f_fric", "f_eta", "root_v_max", "root_w_max"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"manipulation setting {name}={v!r} must be a finite number >= 0")
        for name in ("w1", "w2", "rate_hz", "joint_v_max", "tau_max", "thrust_max"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"manipulation setting {name}={v!r} must be a positive number")
        if not (0 <= self.thrust_min < self.thrust_max):
            raise ValueError(f"thrust range [{self.thrust_min}, {self.thrust_max}] N is empty")
        lo, hi = np.asarray(self.joint_lower), np.asarray(self.joint_upper)
        if lo.shape != hi.shape or lo.ndim != 1 or np.any(lo >= hi):
            raise ValueError("joint range: lower and upper must be equal-length vectors with lower < upper")

    @property
    def dt(self) -> float:
        """Planning step (s)."""
        return 1.0 / self.rate_hz

    @classmethod
    def from_registry(cls, registry, desc) -> "ManipulationConfig":
        g = registry.get
        lo, hi = [], []
        for j in desc.joints:
            lo += [j.pitch_limit[0], j.yaw_limit[0]]
            hi += [j.pitch_limit[1], j.yaw_limit[1]]
        return cls(e_r_max=float(g("MANIP_ER_MAX")), e_psi_max=float(g("MANIP_EPSI_MAX")),
                   k_psi=float(g("MANIP_K_PSI")), w1=float(g("MANIP_W1")), w2=float(g("MANIP_W2")),
                   f_fric=float(g("MANIP_F_FRIC")), f_eta=float(g("MANIP_F_ETA")), rate_hz=float(g("MANIP_RATE_HZ")),
                   root_v_max=float(g("MANIP_ROOT_VMAX")), root_w_max=float(g("MANIP_ROOT_WMAX")),
                   joint_lower=np.array(lo, dtype=float), joint_upper=np.array(hi, dtype=float),
                   joint_v_max=float(desc.joint_servo.max_speed), tau_max=float(desc.joint_servo.max_torque),
                   thrust_min=float(desc.rotor.thrust_min), thrust_max=float(desc.rotor.thrust_max))
