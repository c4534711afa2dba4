"""Target trajectories: a straight move along a bounded-speed, bounded-acceleration (trapezoidal velocity) profile.

A position target is never applied as a step: a step of e_r saturates the P term (POS_ERR_MAX) and, through the
attitude the translation needs, the allocation; the integrators then wind up on an error the robot cannot follow
and the move overshoots. Moving the target along this profile, with its velocity and acceleration as feed-forward
(eq 23 with the reference's own derivatives), keeps e_r at the tracking error of the feedback loop.
"""
from __future__ import annotations

import math

import numpy as np


def trapezoid(distance: float, v_max: float, a_max: float, t: float) -> tuple[float, float, float]:
    """(s, ds/dt, d2s/dt2) at time t of the time-optimal rest-to-rest move over `distance` with |ds/dt| <= v_max
    and |d2s/dt2| <= a_max: accelerate at a_max, cruise at v_max, brake at a_max; when the distance is too short
    to reach v_max (distance < v_max^2 / a_max) the profile is triangular with peak speed sqrt(distance a_max)."""
    if not (v_max > 0.0 and a_max > 0.0):
        raise ValueError("trapezoid: v_max and a_max must be positive")
    if distance <= 0.0:
        return 0.0, 0.0, 0.0
    v_peak = min(v_max, math.sqrt(distance * a_max))
    t_acc = v_peak / a_max
    t_cruise = (distance - v_peak * t_acc) / v_peak
    T = 2.0 * t_acc + t_cruise
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t >= T:
        return distance, 0.0, 0.0
    if t < t_acc:
        return 0.5 * a_max * t * t, a_max * t, a_max
    if t < t_acc + t_cruise:
        return 0.5 * v_peak * t_acc + v_peak * (t - t_acc), v_peak, 0.0
    y = T - t
    return distance - 0.5 * a_max * y * y, a_max * y, -a_max


def trapezoid_duration(distance: float, v_max: float, a_max: float) -> float:
    """Total time of `trapezoid` over `distance`."""
    if distance <= 0.0:
        return 0.0
    v_peak = min(v_max, math.sqrt(distance * a_max))
    return v_peak / a_max + distance / v_peak


class LinearMove:
    """A straight move of a point from p0 to p1 starting at t0 along `trapezoid`; sample(t) -> (p, v, a)."""

    def __init__(self, p0, p1, t0: float, v_max: float, a_max: float):
        self.p0 = np.array(p0, dtype=float)
        self.p1 = np.array(p1, dtype=float)
        delta = self.p1 - self.p0
        self.distance = float(np.linalg.norm(delta))
        self.direction = delta / self.distance if self.distance > 0.0 else np.zeros(3)
        self.t0, self.v_max, self.a_max = float(t0), float(v_max), float(a_max)
        self.duration = trapezoid_duration(self.distance, v_max, a_max)

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, v, a = trapezoid(self.distance, self.v_max, self.a_max, t - self.t0)
        return self.p0 + s * self.direction, v * self.direction, a * self.direction

    def done(self, t: float) -> bool:
        return t - self.t0 >= self.duration
