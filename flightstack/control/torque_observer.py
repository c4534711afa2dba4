"""Momentum-based estimate of the unmodelled torque on the robot (jsk_dragon.md 6.1, the lab's external wrench
observer, rotational part), fed forward so that a CoG offset or a mass distribution unlike the description is
cancelled in about 1 / K seconds instead of by the attitude integrator (K_tau,i = 0.3 of Table 2 with K_tau,p = 15
integrates a constant torque away with a time constant K_p / K_i = 50 s).

Body-frame angular momentum L = I omega + h obeys dL/dt = tau_cmd + tau_ext - omega x L, h the momentum of the
joint motion relative to the root (flightstack/model/momentum.py; 0 when the joints are still: the quasi-static
model). With P = integral of (tau_cmd - omega x L + tau_hat) dt the estimate tau_hat = K (L - L_0 - P) converges to
tau_ext as a first-order lag of rate K, with no differentiation of the gyro. Without h, a joint motion's reaction
torque dh/dt (fed forward by the controller) would be learned as a disturbance of the opposite sign.
"""
from __future__ import annotations

import numpy as np

from flightstack.control.linalg import cross3


class TorqueObserver:
    """tau_hat of the unmodelled torque ({CoG} frame). `update` once per tick with the torque commanded on the
    previous tick; `reset` on the ground (the floor's reaction is not a disturbance to learn)."""

    def __init__(self):
        self.tau_hat = np.zeros(3)
        self._p = np.zeros(3)
        self._l0 = np.zeros(3)       # L_0, the momentum at the first step (valid once anchored)
        self.anchored = False

    def reset(self) -> None:
        self.tau_hat[:] = 0.0
        self._p[:] = 0.0
        self._l0[:] = 0.0
        self.anchored = False

    def _anchor(self, L) -> None:
        if not self.anchored:
            self._l0[:] = L
            self.anchored = True

    @staticmethod
    def _momentum(inertia, omega, h):
        L = inertia @ omega
        return L if h is None else L + h

    def hold(self, inertia, omega, gain: float, h=None) -> np.ndarray:
        """Keep tau_hat (while the joints move: I changes and the internal motion's momentum is not in I omega,
        so the quasi-static balance would learn garbage), re-anchored so that `update` resumes from it."""
        L = self._momentum(inertia, omega, h)
        self._anchor(L)
        if gain > 0.0:
            self._p[:] = L - self._l0 - self.tau_hat / gain
        return self.tau_hat

    def update(self, inertia, omega, tau_cmd, dt: float, gain: float, limit, h=None) -> np.ndarray:
        """One step: tau_hat = K (L - L_0 - P), then P += (tau_cmd - omega x L + tau_hat) dt, L = I omega + h (h:
        the joint motion's momentum, None = still); each component of tau_hat clamped to +-limit (Nm). The
        controller's tick runs the same step in numba (tick_kernel.observer_update, bit for bit this one)."""
        L = self._momentum(inertia, omega, h)
        self._anchor(L)
        self.tau_hat[:] = np.clip(gain * (L - self._l0 - self._p), -limit, limit)
        self._p += (np.asarray(tau_cmd, float) - cross3(omega, L) + self.tau_hat) * dt
        return self.tau_hat
