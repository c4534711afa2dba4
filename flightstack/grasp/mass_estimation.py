"""Mass of a grasped object from the external wrench estimate (paper eq 105 and Alg. 2).

Sign: the observer estimates the wrench ON the robot (flightstack.grasp.observer), so a hanging object appears as
w_ex^_z = -m g; eq 105 is m = -(w^_z - offset) / g, the offset being the estimate before contact (the paper notes
an offset and drift from model error, sec. 5.4.2; the lab's code subtracts the pre-grasp value the same way).

Once Alg. 2 has put m_max into the model, the observer sees only the remaining error, so the object's mass at a
sample is the mass already in the model plus what the observer still sees; that makes the running maximum the same
whether or not the model is updated during the window.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def object_mass_from_wrench(f_z_world: float, gravity: float, offset: float = 0.0,
                            mass_in_model: float = 0.0) -> float:
    """m_obj = mass_in_model - (w^_ex(3) - offset) / g (eq 105)."""
    return float(mass_in_model) - (float(f_z_world) - float(offset)) / float(gravity)


@dataclass(frozen=True)
class MassEstimate:
    mass: float                               # m_max at the end of the window (kg)
    time_of_max: float                        # s, when the final maximum was reached
    updates: tuple[tuple[float, float], ...]  # (t, m_max) every time Alg. 2 updated the model


def estimate_object_mass(times, f_z_world, t_contact: float, t_max: float, gravity: float, offset: float = 0.0,
                         mass_in_model=None) -> MassEstimate:
    """Alg. 2 over a recorded window: the running maximum of eq 105 over t_contact <= t < t_contact + t_max.

    mass_in_model (optional, one value per sample) is the object mass the model held when each sample was taken;
    without it the model is taken as unchanged (an offline replay of the observer)."""
    t = np.asarray(times, dtype=float)
    fz = np.asarray(f_z_world, dtype=float)
    if t.shape != fz.shape or t.ndim != 1:
        raise ValueError("times and f_z_world must be 1-D arrays of one length")
    if not (np.isfinite(t_max) and t_max > 0):
        raise ValueError("t_max must be a finite number > 0")
    mim = np.zeros_like(t) if mass_in_model is None else np.asarray(mass_in_model, dtype=float)
    m_max, t_at, updates = 0.0, float(t_contact), []
    for k in np.flatnonzero((t >= t_contact) & (t < t_contact + t_max)):
        m = object_mass_from_wrench(fz[k], gravity, offset, mim[k])
        if m > m_max:
            m_max, t_at = m, float(t[k])
            updates.append((t_at, m_max))
    return MassEstimate(mass=m_max, time_of_max=t_at, updates=tuple(updates))


class MassEstimator:
    """Alg. 2 run live: start() at contact, step() every observer tick; step returns the new m_max when the model
    should be updated (and None otherwise); done once t_max has passed."""

    def __init__(self, t_max: float, gravity: float = 9.80665):
        if not (np.isfinite(t_max) and t_max > 0):
            raise ValueError("t_max must be a finite number > 0")
        self.t_max = float(t_max)
        self.gravity = float(gravity)
        self.t_start = None
        self.offset = 0.0
        self.m_max = 0.0

    def start(self, t: float, offset_f_z: float = 0.0) -> None:
        self.t_start, self.offset, self.m_max = float(t), float(offset_f_z), 0.0

    @property
    def running(self) -> bool:
        return self.t_start is not None

    def done(self, t: float) -> bool:
        return self.t_start is not None and t >= self.t_start + self.t_max

    def step(self, t: float, f_z_world: float, mass_in_model: float = 0.0):
        if self.t_start is None or self.done(t):
            return None
        m = object_mass_from_wrench(f_z_world, self.gravity, self.offset, mass_in_model)
        if m > self.m_max:
            self.m_max = m
            return m
        return None
