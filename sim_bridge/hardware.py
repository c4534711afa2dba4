"""Hardware-unit models of the simulated robot: ESC duty -> fan thrust, servo counts <-> angles, battery.

These are the bridge's side of the unit contract in docs/sitl_protocol.md: the flight stack sends what the real
ESCs and servos get (duty cycle, counts); the bridge turns it back into physics with its own code, from the same
robot description. Pure functions over numpy arrays; no MuJoCo here.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from params.robot_description import Battery, Esc, EscReference


# ------------------------------------------------------------------------------------------------ ESC map
def nearest_reference(esc: Esc, voltage: float) -> EscReference:
    """The ESC reference entry whose voltage is nearest the battery voltage (jsk_dragon.md 2.4; ties -> first)."""
    return min(esc.references, key=lambda r: abs(r.voltage - voltage))


def _pwm_percent(x, poly):
    """pwm% = sum_j c_j x^j (Horner)."""
    acc = np.zeros_like(x) + poly[-1]
    for c in reversed(poly[:-1]):
        acc = acc * x + c
    return acc


def duty_to_thrust(duty, voltage: float, esc: Esc) -> np.ndarray:
    """Thrust per fan [N] that a duty cycle produces at battery voltage `voltage`: the inverse of the description's
    map F_e = (V_ref/V)^1.5 F_fan, x = 0.1 F_e, pwm% = sum_j c_j x^j, duty = pwm%/100 (jsk_dragon.md 2.4).

    Duty at or below duty_idle stops the fan (0 N). Above it the duty is clamped to [.., duty_max] (the ESC's
    saturation, i.e. max_thrust of the reference) and the polynomial is inverted for x >= 0 by safeguarded Newton
    iterations on [0, x(duty_max)]; a duty below the polynomial's zero-thrust value gives 0 N.
    """
    duty = np.asarray(duty, dtype=float)
    if not np.isfinite(voltage) or voltage <= 0:
        raise ValueError(f"battery voltage must be positive and finite, got {voltage!r}")
    ref = nearest_reference(esc, voltage)
    poly = np.asarray(ref.poly, dtype=float)
    target = 100.0 * np.minimum(duty, esc.duty_max)
    x_hi = 0.1 * ref.max_thrust
    # bracket [lo, hi] on which pwm%(x) - target changes sign; the map is monotone on [0, x_hi] for every
    # reference of the description (checked by the tests), so bisection-safeguarded Newton converges
    lo = np.zeros_like(target)
    hi = np.full_like(target, x_hi * 1.2)
    x = np.clip((target - poly[0]) / max(poly[1], 1e-9) if len(poly) > 1 else lo, 0.0, hi)
    dpoly = poly[1:] * np.arange(1, len(poly)) if len(poly) > 1 else np.zeros(1)
    for _ in range(60):
        f = _pwm_percent(x, poly) - target
        lo = np.where(f < 0, x, lo)
        hi = np.where(f > 0, x, hi)
        df = _pwm_percent(x, dpoly) if len(dpoly) else np.ones_like(x)
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = x - f / df
        bad = ~np.isfinite(xn) | (xn <= lo) | (xn >= hi)
        xn = np.where(bad, 0.5 * (lo + hi), xn)
        if np.all(np.abs(xn - x) < 1e-13):
            x = xn
            break
        x = xn
    below_zero_thrust = target <= poly[0]
    thrust_e = np.where(below_zero_thrust, 0.0, 10.0 * x)
    thrust = thrust_e * (voltage / ref.voltage) ** 1.5
    return np.where(duty <= esc.duty_idle, 0.0, thrust)


def thrust_to_duty(thrust, voltage: float, esc: Esc) -> np.ndarray:
    """Forward map (what the flight stack's ESC driver computes), per fan: used by the bridge's benchmark and
    tools to produce realistic duties. duty = clamp(sum_j c_j (0.1 (V_ref/V)^1.5 F)^j / 100, duty_min, duty_max)."""
    ref = nearest_reference(esc, voltage)
    x = 0.1 * (ref.voltage / voltage) ** 1.5 * np.asarray(thrust, dtype=float)
    return np.clip(_pwm_percent(x, np.asarray(ref.poly, dtype=float)) / 100.0, esc.duty_min, esc.duty_max)


# ------------------------------------------------------------------------------------------------ servos
@dataclass(frozen=True)
class ServoScales:
    """Per-servo count scale and zero, in servo order (joints first, then gimbal roll/pitch per link)."""
    scale: np.ndarray
    zero: np.ndarray
    torque_scale: np.ndarray

    def to_angle(self, counts) -> np.ndarray:
        return (np.asarray(counts, dtype=float) - self.zero) * self.scale

    def to_counts(self, angle) -> np.ndarray:
        c = np.rint(np.asarray(angle, dtype=float) / self.scale) + self.zero
        return np.clip(c, -32768, 32767).astype(np.int16)

    def to_load(self, torque) -> np.ndarray:
        return np.clip(np.rint(np.asarray(torque, dtype=float) / self.torque_scale), -32768, 32767).astype(np.int16)


# ------------------------------------------------------------------------------------------------ battery
@dataclass
class BatteryModel:
    """LiPo pack: open-circuit voltage linear in state of charge between cells*cell_empty_v and cells*cell_full_v,
    sagging by the internal resistance under load; current I = current_per_thrust * sum_fans F^1.5 (a fan's
    power grows with thrust^1.5 by momentum theory)."""
    spec: Battery
    soc: float = 1.0
    current: float = 0.0

    def __post_init__(self):
        if not 0.0 <= self.soc <= 1.0:
            raise ValueError(f"battery state of charge must be in [0, 1], got {self.soc}")

    @property
    def open_circuit_voltage(self) -> float:
        b = self.spec
        return b.cells * (b.cell_empty_v + (b.cell_full_v - b.cell_empty_v) * self.soc)

    @property
    def voltage(self) -> float:
        return max(self.open_circuit_voltage - self.spec.internal_resistance * self.current, 0.1)

    def current_for(self, fan_thrust) -> float:
        f = np.maximum(np.asarray(fan_thrust, dtype=float), 0.0)
        return float(self.spec.current_per_thrust * np.sum(f * np.sqrt(f)))

    def update(self, fan_thrust, dt: float) -> None:
        """Draw the current of the given fan thrusts for dt seconds."""
        self.current = self.current_for(fan_thrust)
        self.soc = max(self.soc - self.current * dt / (3600.0 * self.spec.capacity_ah), 0.0)

    @property
    def remaining_percent(self) -> int:
        return int(round(100.0 * self.soc))
