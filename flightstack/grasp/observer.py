"""Momentum-based external wrench observer (paper eqs 103-104, De Luca and Mattone 2005).

Generalised velocity v = [{W} v_CoG; {CoG} omega], momentum P = M v with M = diag(m E, I) (eq 103), and
P_dot = J w + w_ex - N with J = diag(R_{W,CoG}, E), N = [m g e_z; omega x I omega], w the rotors' wrench in {CoG}.
The estimate w_ex^ = K_w [P(t) - P(t_0) - int (J w + w_ex^ - N) dt] (eq 104) is, in continuous time, the first-order
filter dw^/dt = K_w (w_ex - w^): each axis follows a step of the external wrench with time constant 1/K_w
(Table 2: 0.2 s for the force, 0.4 s for the torque). Sign: w_ex is the wrench the environment exerts ON the robot
(force in {W}, torque in {CoG}), the convention of flightstack.control.external.

Discretisation: the wrench commanded at tick k-1 acts over [t_{k-1}, t_k] (zero-order hold), so the integral is
advanced with the mean of that wrench's drive J w - N at both ends of the interval (trapezoid: the attitude and the
gyroscopic term change inside it) plus the previous estimate (explicit, as the lab's observer); the discrete pole is
1 - K_w dt, stable for K_w dt < 2 (K_w = 5/s at 100 Hz: 0.95, a 0.195 s time constant for the nominal 0.2 s).
"""
from __future__ import annotations

import numpy as np

from flightstack.control.linalg import cross3
from flightstack.grasp.kernels import observer_update as observer_update_kernel


def generalized_momentum(mass: float, inertia, v_world, omega_cog) -> np.ndarray:
    """P = M v = [m v; I omega] (eq 103)."""
    out = np.empty(6)
    out[:3] = float(mass) * np.asarray(v_world, dtype=float)
    out[3:] = np.asarray(inertia, dtype=float) @ np.asarray(omega_cog, dtype=float)
    return out


def generalized_drive(mass: float, inertia, R_world_cog, wrench_cog, omega_cog, gravity: float) -> np.ndarray:
    """J w - N of eq 103: the rotor wrench (force turned into {W}) less gravity and the gyroscopic term."""
    om = np.asarray(omega_cog, dtype=float)
    gyro = cross3(om, np.asarray(inertia, dtype=float) @ om)  # = np.cross, bit for bit
    return _drive(np.asarray(R_world_cog, dtype=float), np.asarray(wrench_cog, dtype=float), gyro,
                  float(mass) * gravity)


def _drive(R, w, gyro, weight: float) -> np.ndarray:
    """generalized_drive with N's parts given: gyro = omega x I omega, weight = m g (shared by both wrenches of
    an update: the one of the last tick and the new one, at the same attitude and rate)."""
    out = np.empty(6)
    out[:3] = R @ w[:3]
    out[2] -= weight
    out[3:] = w[3:] - gyro
    return out


def low_pass_step(prev, x, dt: float, cutoff_hz: float):
    """One step of a first-order low-pass with the 3 dB cutoff `cutoff_hz`, exact for an input held over dt
    (y += (1 - exp(-2 pi f dt)) (x - y)); the lab filters the CoG velocity and rate it feeds eq 103 this way
    (OBS_VEL_LPF_HZ). prev None starts the filter at x; cutoff <= 0 passes x through."""
    x = np.asarray(x, dtype=float)
    if prev is None or cutoff_hz <= 0.0:
        return x.copy()
    a = 1.0 - np.exp(-2.0 * np.pi * float(cutoff_hz) * max(float(dt), 0.0))
    return prev + a * (x - prev)


def observer_update(integral, w_hat, drive_mean, P, P0, K, dt: float):
    """One step of eq 104: integral += (mean of J w - N over the step + w^_{k-1}) dt, then
    w^ = K_w (P - P0 - integral). Returns the new (integral, w_hat); pure (inputs are not modified)."""
    integral = np.asarray(integral, dtype=float) + (np.asarray(drive_mean, dtype=float)
                                                    + np.asarray(w_hat, dtype=float)) * float(dt)
    w_new = np.asarray(K, dtype=float) * (np.asarray(P, dtype=float) - np.asarray(P0, dtype=float) - integral)
    return integral, w_new


class WrenchObserver:
    """Eq 104 with its state: call update() every observer tick with the model snapshot's mass and inertia, the CoG
    velocity (world) and rate ({CoG}), R_{W,CoG} and the wrench the allocation commanded this tick (Q lambda)."""

    def __init__(self, gains, gravity: float = 9.80665):
        K = np.asarray(gains, dtype=float).reshape(-1)
        if K.shape != (6,) or not np.all(np.isfinite(K)) or np.any(K < 0):
            raise ValueError("observer gains K_w must be six finite values >= 0")
        self.K = K
        self.gravity = float(gravity)
        self.reset()

    def reset(self) -> None:
        """Forget everything: the next update takes its momentum as P(t_0) and estimates zero."""
        self.w_hat = np.zeros(6)
        self._integral = np.zeros(6)
        self._drive = np.zeros(6)
        self._wrench = np.zeros(6)
        self._P0 = np.zeros(6)
        self._based = False           # P(t_0) taken (the first update after a reset takes it)
        # mass, inertia, v, omega of the last update (model_changed re-bases with them), filled in place
        self._last_mass: float | None = None
        self._last_inertia = np.zeros((3, 3))
        self._last_v = np.zeros(3)
        self._last_om = np.zeros(3)

    @property
    def estimate(self) -> np.ndarray:
        """w_ex^ = [force {W}; torque {CoG}]."""
        return self.w_hat.copy()

    def update(self, dt: float, mass: float, inertia, v_world, omega_cog, R_world_cog, wrench_cog) -> np.ndarray:
        """step(), returning a copy of the new estimate."""
        self.step(dt, mass, inertia, v_world, omega_cog, R_world_cog, wrench_cog)
        return self.w_hat.copy()

    def step(self, dt: float, mass: float, inertia, v_world, omega_cog, R_world_cog, wrench_cog) -> None:
        """One update of eq 104 in place (w_hat), one compiled call (grasp.kernels.observer_update: the arithmetic
        of generalized_momentum, _drive and observer_update in their order; I omega serves both P and the gyroscopic
        term, R f both drives, as numpy's own BLAS products; tests/test_grasp_kernels.py). The arrays are taken
        C-contiguous (the vehicle's are), the layout numpy's products had."""
        first = not self._based
        m = float(mass)
        c = np.ascontiguousarray
        observer_update_kernel(first, float(dt), m, c(inertia, dtype=float), c(R_world_cog, dtype=float),
                        c(v_world, dtype=float), c(omega_cog, dtype=float), c(wrench_cog, dtype=float),
                        m * self.gravity, self.K, self._P0, self._integral, self.w_hat, self._drive, self._wrench,
                        self._last_inertia, self._last_v, self._last_om)
        self._based = True
        self._last_mass = m

    def model_changed(self, new_mass: float, new_inertia) -> None:
        """The model gained or lost a payload (Alg. 2, release): re-base the state so the estimate continues
        smoothly. The momentum P = M v is redefined (P(t_0) absorbs the jump M' v - M v) and the weight now modelled
        in N leaves the force estimate (w^_z += dm g); the torque estimate converges with its own time constant."""
        if self._last_mass is None or not self._based:
            return
        m, inertia, v, om = self._last_mass, self._last_inertia, self._last_v, self._last_om
        dP = generalized_momentum(new_mass, new_inertia, v, om) - generalized_momentum(m, inertia, v, om)
        self._P0 = self._P0 + dP
        shift = np.zeros(6)
        shift[2] = (float(new_mass) - m) * self.gravity
        self.w_hat = self.w_hat + shift
        with np.errstate(divide="ignore", invalid="ignore"):
            self._integral = self._integral - np.where(self.K > 0, shift / self.K, 0.0)
        # drive of the last tick with the new model: the rotors' wrench is unchanged, N is the new one
        self._drive[2] -= shift[2]
        self._last_mass = float(new_mass)
        self._last_inertia[:] = np.asarray(new_inertia, dtype=float)
