"""The grasp and observer settings as the commander reads them from the flight parameter registry (GRASP_*, OBS_*).

Built once when the registry's version changes, never per tick (the same pattern as Controller._refresh_params)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GraspConfig:
    w1: float          # W_1 = w1 E of eq 92 (Table 2: 4)
    w2: float          # W_2 = w2 E of eq 92 (Table 2: 1)
    f_bar: float       # N, lateral bound of eq 101 (Table 2: 30)
    tau_max: float     # Nm, joint torque bound of eq 102 (Table 2: 7)
    f_c_ref: float     # N, desired contact force norm substituted into eq 90 (sec. 5.4.2: 10)
    t_max: float       # s, duration of Alg. 2 (Table 2: 1)

    @classmethod
    def from_registry(cls, registry) -> "GraspConfig":
        g = registry.get
        return cls(w1=float(g("GRASP_W1")), w2=float(g("GRASP_W2")), f_bar=float(g("GRASP_F_MAX")),
                   tau_max=float(g("GRASP_TAU_MAX")), f_c_ref=float(g("GRASP_FC_REF")), t_max=float(g("GRASP_T_MAX")))


@dataclass(frozen=True)
class ObserverConfig:
    kw_force: float    # 1/s, K_w(1:3) of eq 104 (Table 2: 5)
    kw_torque: float   # 1/s, K_w(4:6) of eq 104 (Table 2: 2.5)
    rate_hz: float     # observer update rate
    vel_lpf_hz: float = 0.0  # Hz, first-order low-pass of the CoG velocity and rate fed to eq 103 (0 = none)

    @property
    def gains(self) -> np.ndarray:
        """The diagonal of K_w (eq 104)."""
        return np.array([self.kw_force] * 3 + [self.kw_torque] * 3)

    @classmethod
    def from_registry(cls, registry) -> "ObserverConfig":
        g = registry.get
        return cls(kw_force=float(g("OBS_KW_F")), kw_torque=float(g("OBS_KW_T")), rate_hz=float(g("OBS_RATE_HZ")),
                   vel_lpf_hz=float(g("OBS_VEL_LPF_HZ")))
