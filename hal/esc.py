"""ESC driver: rotor-module thrust (N) -> duty cycle per fan (0..1).

Source: the lab's spinal firmware `AttitudeController::pwmConversion()` (reference/jsk_dragon.md section 2.4):
a DRAGON module's thrust is split equally between its fans; for the reference entry whose voltage is nearest
the battery voltage V, the per-fan thrust is scaled by the voltage factor v = (V_ref / V)^1.5, then
x = 0.1 F_e, pwm% = sum_j c_j x^j, duty = pwm% / 100 clamped to [duty_min, duty_max].
Armed on the ground the fans idle at duty_idle; disarmed every duty is 0.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from params.robot_description import Esc, RobotDescription


def nearest_reference(esc: Esc, voltage: float) -> int:
    """Index of the reference entry whose voltage is nearest `voltage` (ties: the first listed)."""
    best, best_d = 0, math.inf
    for i, ref in enumerate(esc.references):
        d = abs(ref.voltage - voltage)
        if d < best_d:
            best, best_d = i, d
    return best


def voltage_factor(reference_voltage: float, voltage: float) -> float:
    """v = (V_ref / V)^1.5 (polynomial conversion mode): a weaker battery needs more duty per newton."""
    return (reference_voltage / voltage) ** 1.5


def duty_from_fan_thrust(fan_thrust: np.ndarray, poly: tuple[float, ...], max_thrust: float, duty_min: float,
                         duty_max: float) -> np.ndarray:
    """duty = clip(sum_j c_j (0.1 F_e)^j / 100, duty_min, duty_max), F_e = voltage-compensated thrust per fan.

    F_e is first clipped to [0, max_thrust]: the fitted polynomial holds only there (its leading coefficient
    is negative, so beyond the fit it would turn a larger thrust into a smaller duty)."""
    x = 0.1 * np.clip(fan_thrust, 0.0, max_thrust)
    pwm = np.zeros_like(x)
    for c in reversed(poly):  # Horner
        pwm = pwm * x + c
    return np.clip(pwm * 0.01, duty_min, duty_max)


class EscDriver:
    """Thrust per rotor module -> duty per fan, fans in link order (module i owns fans i*k .. i*k+k-1)."""

    def __init__(self, desc: RobotDescription):
        self.esc = desc.esc
        self.n_modules = desc.n_rotors
        counts = {l.gimbal.fans.count for l in desc.links}
        if len(counts) != 1:
            raise ValueError(f"EscDriver: every module must have the same number of fans, got {sorted(counts)}")
        self.fans_per_module = counts.pop()
        self.n_fans = self.n_modules * self.fans_per_module
        self._idle = np.full(self.n_fans, self.esc.duty_idle)
        # per reference: (leading coefficient, the others from high to low degree, max thrust per fan)
        self._maps = [(r.poly[-1], tuple(reversed(r.poly[:-1])), r.max_thrust) for r in self.esc.references]
        self._kernel_maps = [(float(lead), np.array(rest, dtype=float), float(mt)) for lead, rest, mt in self._maps]
        self._last_voltage: object = None  # the last valid voltage and its reference_for result
        self._last_reference = (0, 1.0)

    def reference_for(self, voltage: float | None) -> tuple[int, float]:
        """(reference index, voltage factor) for a battery voltage; None = unknown: first reference, factor 1."""
        if voltage is None:
            return 0, 1.0
        if voltage == self._last_voltage:  # the battery reading changes at its own (lower) rate
            return self._last_reference
        if not (isinstance(voltage, (int, float)) and math.isfinite(voltage) and voltage > 0.0):
            raise ValueError(f"EscDriver: battery voltage {voltage!r} is invalid; allowed: a positive finite "
                             f"number of volts, or None when unknown")
        i = nearest_reference(self.esc, float(voltage))
        result = i, voltage_factor(self.esc.references[i].voltage, float(voltage))
        self._last_voltage, self._last_reference = voltage, result
        return result

    def max_module_thrust(self, voltage: float | None) -> float:
        """Thrust a module reaches at the reference's full duty for this voltage: fans * max_thrust / v."""
        i, v = self.reference_for(voltage)
        return self.fans_per_module * self.esc.references[i].max_thrust / v

    def duty_from_thrust(self, thrust_per_module, voltage: float | None, armed: bool,
                         on_ground: bool) -> np.ndarray:
        """Duty per fan (n_modules * fans_per_module). Disarmed: zeros. Armed on the ground: idle duty.

        Raises ValueError (and computes nothing) for a wrong length or a non-finite thrust or voltage.
        Same values as `duty_from_fan_thrust` on the repeated, voltage-scaled module thrusts (the tests compare)."""
        return np.array(self.duty_list(thrust_per_module, voltage, armed, on_ground))

    def duty_into(self, out: np.ndarray, thrust_per_module, voltage: float | None, armed: bool,
                  on_ground: bool) -> None:
        """`duty_from_thrust` written into `out` (n_fans floats) by one kernel, the operations of `duty_list`
        (the SITL write's path; tests/test_sitl_command.py compares). Bad input raises `duty_list`'s error."""
        lam = np.asarray(thrust_per_module, dtype=float)
        try:
            i, v = self.reference_for(voltage)
        except ValueError:
            i = None
        if lam.shape != (self.n_modules,) or i is None or not _duty_kernel(
                lam, armed, on_ground, v / self.fans_per_module, *self._kernel_maps[i], self.esc.duty_min,
                self.esc.duty_max, self.fans_per_module, self.esc.duty_idle, out):
            self.duty_list(thrust_per_module, voltage, armed, on_ground)   # raises, checks in their order
            raise AssertionError("EscDriver.duty_into: the kernel refused what duty_list accepts")

    def duty_list(self, thrust_per_module, voltage: float | None, armed: bool, on_ground: bool) -> list[float]:
        """`duty_from_thrust` as a list of Python floats (what the wire packer takes; the SITL write's path)."""
        lam = np.asarray(thrust_per_module, dtype=float)
        if lam.shape != (self.n_modules,):
            raise ValueError(f"EscDriver: thrust_per_module has shape {lam.shape}; allowed: ({self.n_modules},)")
        thrusts = lam.tolist()
        if not all(map(math.isfinite, thrusts)):
            raise ValueError(f"EscDriver: thrust_per_module {thrusts} has non-finite values")
        i, v = self.reference_for(voltage)
        if not armed:
            return [0.0] * self.n_fans
        if on_ground:
            return [self.esc.duty_idle] * self.n_fans
        scale = v / self.fans_per_module
        lead, rest, max_thrust = self._maps[i]
        lo, hi, k = self.esc.duty_min, self.esc.duty_max, self.fans_per_module
        # duty_from_fan_thrust in plain floats, the same operations in the same order (a handful of numpy calls
        # on 8 elements cost more than the arithmetic): clips as np.clip does them (max: a >= b ? a : b, min:
        # a <= b ? a : b), Horner from the leading coefficient (numpy's first step 0 * x + c_n gives c_n)
        duty = []
        for t in thrusts:
            f = t * scale
            f = f if f >= 0.0 else 0.0
            x = 0.1 * (f if f <= max_thrust else max_thrust)
            pwm = lead
            for c in rest:
                pwm = pwm * x + c
            d = pwm * 0.01
            d = d if d >= lo else lo
            duty += [d if d <= hi else hi] * k  # every fan of a module gets the module's duty
        return duty


@njit(cache=True)
def _duty_kernel(thrust, armed, on_ground, scale, lead, rest, max_thrust, lo, hi, k, idle, out) -> bool:
    """EscDriver.duty_list's arithmetic into `out` (zeros disarmed, idle on the ground, else each module's duty
    on its k fans): the same float operations in the same order (np.clip's max/min as a >= b ? a : b). False
    (out untouched) if a thrust is not finite, checked first as duty_list does."""
    for t in thrust:
        if not math.isfinite(t):
            return False
    if not armed:
        out[:] = 0.0
        return True
    if on_ground:
        out[:] = idle
        return True
    for m in range(thrust.shape[0]):
        f = thrust[m] * scale
        f = f if f >= 0.0 else 0.0
        x = 0.1 * (f if f <= max_thrust else max_thrust)
        pwm = lead
        for c in rest:
            pwm = pwm * x + c
        d = pwm * 0.01
        d = d if d >= lo else lo
        d = d if d <= hi else hi
        for j in range(k):
            out[m * k + j] = d
    return True
