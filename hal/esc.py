"""ESC driver: rotor-module thrust (N) -> duty cycle per fan (0..1).

Source: the lab's spinal firmware `AttitudeController::pwmConversion()` (reference/jsk_dragon.md section 2.4):
a DRAGON module's thrust is split equally between its fans; for the reference entry whose voltage is nearest
the battery voltage V, the per-fan thrust is scaled by the voltage factor v = (V_ref / V)^1.5, then
x = 0.1 F_e, pwm% = sum_j c_j x^j, duty = pwm% / 100 clamped to [duty_min, duty_max].
Armed on the ground the fans idle at duty_idle; disarmed every duty is 0.

Beyond the firmware (ESC_V_BLEND 1, the default): the duty (before its clamp) is blended linearly in V between
that of the nearest reference and that of the reference on the other side of V (`blend_references`). The firmware's nearest choice
jumps where V crosses the midpoint of two reference voltages, and the two voltage-scaled fits disagree there by
up to ~2 % of the thrust (flightstack/grasp/esc_model.py): a thrust step in flight that the z integrator takes
~5 s to absorb (a 5.5 cm sag at 24.7 V, SITL seed 0). The blend is continuous, and at a reference voltage it is
that reference's map, bit for bit.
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


def blend_references(esc: Esc, voltage: float) -> tuple[int, int, float]:
    """(i, j, w): at battery voltage V the duty is (1 - w) x reference i's + w x reference j's. i is the nearest
    reference (`nearest_reference`), j the reference beyond V seen from V_i that is closest to V_i, w =
    |V - V_i| / |V_j - V_i| in [0, 0.5] (0.5 at the midpoint, from either side). At a reference voltage, or
    beyond the end references, or with one reference: (i, i, 0.0)."""
    i = nearest_reference(esc, voltage)
    vi = esc.references[i].voltage
    j, gap = i, math.inf
    for k, ref in enumerate(esc.references):
        d = ref.voltage - vi
        if d * (voltage - vi) > 0.0 and abs(d) < gap:   # on V's side of V_i
            j, gap = k, abs(d)
    return (i, i, 0.0) if j == i else (i, j, abs(voltage - vi) / gap)


def driver_references(esc: Esc, voltage: float, voltage_blend: bool = True) -> tuple[int, int, float]:
    """The driver's (i, j, w) at `voltage`: `blend_references`, or with voltage_blend off (ESC_V_BLEND 0) the
    nearest reference alone, (i, i, 0.0)."""
    if voltage_blend:
        return blend_references(esc, voltage)
    i = nearest_reference(esc, voltage)
    return i, i, 0.0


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

    def __init__(self, desc: RobotDescription, voltage_blend: bool = True):
        self.esc = desc.esc
        self.voltage_blend = bool(voltage_blend)   # ESC_V_BLEND: False = the firmware's nearest table alone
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
        self._last_voltage: object = None  # the last valid voltage and its blend_for result
        self._last_blend = (0, 1.0, 0, 1.0, 0.0)
        self._last_blend_on = self.voltage_blend

    def blend_for(self, voltage: float | None) -> tuple[int, float, int, float, float]:
        """(i, v_i, j, v_j, w) for a battery voltage: the references and voltage factors (V_ref / V)^1.5 of
        `blend_references` and the weight of j; voltage_blend off: the nearest alone (j = i, w = 0). None =
        unknown: the first reference, factor 1."""
        if voltage is None:
            return 0, 1.0, 0, 1.0, 0.0
        if voltage == self._last_voltage and self._last_blend_on == self.voltage_blend:
            return self._last_blend   # the battery reading changes at its own (lower) rate
        if not (isinstance(voltage, (int, float)) and math.isfinite(voltage) and voltage > 0.0):
            raise ValueError(f"EscDriver: battery voltage {voltage!r} is invalid; allowed: a positive finite "
                             f"number of volts, or None when unknown")
        v = float(voltage)
        i, j, w = driver_references(self.esc, v, self.voltage_blend)
        refs = self.esc.references
        result = i, voltage_factor(refs[i].voltage, v), j, voltage_factor(refs[j].voltage, v), w
        self._last_voltage, self._last_blend, self._last_blend_on = voltage, result, self.voltage_blend
        return result

    def max_module_thrust(self, voltage: float | None) -> float:
        """Thrust a module reaches at the reference's full duty for this voltage: fans * max_thrust / v, blended
        as the duty is."""
        i, vi, j, vj, w = self.blend_for(voltage)
        refs = self.esc.references
        a = refs[i].max_thrust / vi
        return self.fans_per_module * (a + w * (refs[j].max_thrust / vj - a) if w else a)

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
            i, vi, j, vj, w = self.blend_for(voltage)
        except ValueError:
            i = None
        k = self.fans_per_module
        if lam.shape != (self.n_modules,) or i is None or not _duty_kernel(
                lam, armed, on_ground, vi / k, *self._kernel_maps[i], vj / k, *self._kernel_maps[j], w,
                self.esc.duty_min, self.esc.duty_max, k, self.esc.duty_idle, out):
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
        i, vi, j, vj, w = self.blend_for(voltage)
        if not armed:
            return [0.0] * self.n_fans
        if on_ground:
            return [self.esc.duty_idle] * self.n_fans
        lo, hi, k = self.esc.duty_min, self.esc.duty_max, self.fans_per_module
        duty = []
        for t in thrusts:
            d = _table_duty(t, vi / k, *self._maps[i])
            if w:
                d = d + w * (_table_duty(t, vj / k, *self._maps[j]) - d)
            d = d if d >= lo else lo
            duty += [d if d <= hi else hi] * k  # every fan of a module gets the module's duty
        return duty


def _table_duty(t: float, scale: float, lead: float, rest, max_thrust: float) -> float:
    """One reference's duty for module thrust t before the duty clamp (applied after the blend, so that a blend
    of two unclamped duties inverts exactly): duty_from_fan_thrust in plain floats, the same operations in the
    same order (a handful of numpy calls on 8 elements cost more than the arithmetic): clips as np.clip does them
    (max: a >= b ? a : b, min: a <= b ? a : b), Horner from the leading coefficient (numpy's first step 0 * x +
    c_n gives c_n)."""
    f = t * scale
    f = f if f >= 0.0 else 0.0
    x = 0.1 * (f if f <= max_thrust else max_thrust)
    pwm = lead
    for c in rest:
        pwm = pwm * x + c
    return pwm * 0.01


_kernel_table_duty = njit(cache=True)(_table_duty)   # the same operations, compiled for _duty_kernel


@njit(cache=True)
def _duty_kernel(thrust, armed, on_ground, scale, lead, rest, max_thrust, scale_j, lead_j, rest_j, max_j, w, lo, hi,
                 k, idle, out) -> bool:
    """EscDriver.duty_list's arithmetic into `out` (zeros disarmed, idle on the ground, else each module's duty
    on its k fans, blended with reference j's by w when w != 0): the same float operations in the same order
    (np.clip's max/min as a >= b ? a : b). False (out untouched) if a thrust is not finite, checked first as
    duty_list does."""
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
        d = _kernel_table_duty(thrust[m], scale, lead, rest, max_thrust)
        if w != 0.0:
            d = d + w * (_kernel_table_duty(thrust[m], scale_j, lead_j, rest_j, max_j) - d)
        d = d if d >= lo else lo
        d = d if d <= hi else hi
        for j in range(k):
            out[m * k + j] = d
    return True
