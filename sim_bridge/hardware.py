"""Hardware-unit models of the simulated robot: ESC duty -> fan thrust, servo counts <-> angles, battery.

These are the bridge's side of the unit contract in docs/sitl_protocol.md: the flight stack sends what the real
ESCs and servos get (duty cycle, counts); the bridge turns it back into physics with its own code, from the same
robot description. Pure functions over numpy arrays; no MuJoCo here.
"""
from __future__ import annotations

import bisect
import math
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


def blend_indices(volts, voltage: float, blend: bool) -> tuple[int, int, float]:
    """(i, j, w) of the flight stack's ESC driver at `voltage` (hal.esc.blend_references, the same rule, over the
    reference voltages `volts` in description order): i the nearest (ties -> first), j the closest reference on the
    voltage's other side of V_i, w = |V - V_i| / |V_j - V_i|; (i, i, 0.0) unblended, at a reference voltage or beyond
    the end ones. Plain arithmetic: period_kernel compiles this same function."""
    i, best = 0, abs(volts[0] - voltage)
    for k in range(1, len(volts)):
        err = abs(volts[k] - voltage)
        if err < best:
            i, best = k, err
    vi = volts[i]
    j, gap = i, math.inf
    if blend:
        for k in range(len(volts)):
            d = volts[k] - vi
            if d * (voltage - vi) > 0.0 and abs(d) < gap:
                j, gap = k, abs(d)
    return (i, i, 0.0) if j == i else (i, j, abs(voltage - vi) / gap)


def blended_newton(f, target, w, vi, vj, rpi, rpj, rdpi, rdpj):
    """Three Newton steps in the fan thrust F on (1 - w) p_i(v_i F) + w p_j(v_j F) = target (pwm %), from f; rp* the
    polynomials and rd* their derivatives in Horner order (leading zeros change no bit). Plain arithmetic:
    period_kernel compiles this same function."""
    for _ in range(3):
        xi, xj = vi * f, vj * f
        hi = hj = gi = gj = 0.0
        for c in rpi:
            hi = hi * xi + c
        for c in rpj:
            hj = hj * xj + c
        for c in rdpi:
            gi = gi * xi + c
        for c in rdpj:
            gj = gj * xj + c
        f -= (hi + w * (hj - hi) - target) / (vi * gi + w * (vj * gj - vi * gi))
    return f


_INVERSE_TABLES: dict = {}


def _inverse_table(ref: EscReference):
    """Dense monotone table pwm%(x) on [0, 1.2 x(max_thrust)] for the initial guess of the inversion."""
    key = (ref.voltage, ref.max_thrust, ref.poly)
    if key not in _INVERSE_TABLES:
        x = np.linspace(0.0, 0.12 * ref.max_thrust, 4097)
        poly = np.asarray(ref.poly, dtype=float)
        pwm = _pwm_percent(x, poly)
        if np.any(np.diff(pwm) <= 0):
            raise ValueError(f"ESC polynomial of the {ref.voltage} V reference is not increasing on its range")
        _INVERSE_TABLES[key] = (pwm.tolist(), x.tolist(), tuple(ref.poly),
                                tuple(c * j for j, c in enumerate(ref.poly) if j > 0))
    return _INVERSE_TABLES[key]


class EscThrustMap:
    """`duty_to_thrust` for one ESC description with everything that is constant precomputed (the reference
    voltages, inverse tables, polynomial coefficients in Horner order): the simulator inverts every fan's duty
    in every frame, so the per-call work is plain float arithmetic on a few fans."""

    def __init__(self, esc: Esc, voltage_blend: bool = True):
        self.esc = esc
        # the flight stack's ESC_V_BLEND: its driver blends the nearest table's duty with the other table's around
        # the voltage (hal/esc.py blend_references); False = the nearest table alone
        self.voltage_blend = bool(voltage_blend)
        self.voltages = tuple(r.voltage for r in esc.references)
        # per reference: (pwm table, x table, poly reversed, derivative reversed, constant term)
        self.tables = []
        for ref in esc.references:
            pwm, x, poly, dpoly = _inverse_table(ref)
            self.tables.append((pwm, x, poly[::-1], dpoly[::-1], poly[0]))

    def nearest(self, voltage: float) -> int:
        """Index of the nearest reference voltage (ties -> first, as `nearest_reference`)."""
        best, best_err = 0, abs(self.voltages[0] - voltage)
        for k in range(1, len(self.voltages)):
            err = abs(self.voltages[k] - voltage)
            if err < best_err:
                best, best_err = k, err
        return best

    def blend(self, voltage: float) -> tuple[int, int, float]:
        """(i, j, w) of the flight stack's driver at this voltage (`blend_indices`; the nearest alone, w = 0, when
        voltage_blend is off)."""
        return blend_indices(self.voltages, voltage, self.voltage_blend)

    def thrust(self, duties: list, voltage: float) -> list:
        """Thrust per fan [N] for a list of duties at battery voltage `voltage` (see `duty_to_thrust`)."""
        if not math.isfinite(voltage) or voltage <= 0:
            raise ValueError(f"battery voltage must be positive and finite, got {voltage!r}")
        k_ref, k_far, w = self.blend(voltage)
        if w != 0.0:
            return self._blended_thrust(duties, voltage, k_ref, k_far, w)
        pwm_table, x_table, rpoly, rdpoly, c0 = self.tables[k_ref]
        scale = 10.0 * (voltage / self.voltages[k_ref]) ** 1.5
        idle, dmax = self.esc.duty_idle, self.esc.duty_max
        last = len(pwm_table) - 2
        out = []
        prev_d = prev_f = None
        for d in duties:
            if d == prev_d:  # the fans of a module usually get the same duty: same input, same thrust
                out.append(prev_f)
                continue
            prev_d = d
            target = 100.0 * (dmax if dmax < d else d)  # min(d, duty_max)
            if d <= idle or target <= c0:
                prev_f = 0.0
                out.append(0.0)
                continue
            k = bisect.bisect_right(pwm_table, target) - 1
            k = 0 if k < 0 else (last if k > last else k)
            p0, p1 = pwm_table[k], pwm_table[k + 1]
            x = x_table[k] + (x_table[k + 1] - x_table[k]) * (target - p0) / (p1 - p0)
            for _ in range(2):  # the interpolant is within ~1e-8 of the root; Newton squares the error
                f = 0.0
                for c in rpoly:
                    f = f * x + c
                g = 0.0
                for c in rdpoly:
                    g = g * x + c
                x -= (f - target) / g
            prev_f = scale * (0.0 if x < 0.0 else x)  # max(x, 0.0)
            out.append(prev_f)
        return out

    def _blended_thrust(self, duties: list, voltage: float, i: int, j: int, w: float) -> list:
        """The inverse of the blended duty (1 - w) D_i(F) + w D_j(F), D_k(F) = p_k(0.1 v_k F) / 100 with v_k =
        (V_k / V)^1.5: Newton in F from the blend of the two tables' own inverses (their error is second order in
        the tables' difference), three steps to round-off. As the single-table inverse, the driver's clips are not
        inverted: a duty at duty_min or from a thrust beyond a table's max_thrust maps back to the root of the
        unclipped polynomials."""
        ti, tj = self.thrust(duties, self.voltages[i]), self.thrust(duties, self.voltages[j])   # w = 0 there
        si, sj = (voltage / self.voltages[i]) ** 1.5, (voltage / self.voltages[j]) ** 1.5
        vi, vj = 0.1 / si, 0.1 / sj        # x_k = 0.1 v_k F
        _, _, rpi, rdpi, c0i = self.tables[i]
        _, _, rpj, rdpj, c0j = self.tables[j]
        idle, dmax = self.esc.duty_idle, self.esc.duty_max
        c0 = c0i + w * (c0j - c0i)
        out = []
        for d, fi, fj in zip(duties, ti, tj):
            target = 100.0 * (dmax if dmax < d else d)
            if d <= idle or target <= c0:
                out.append(0.0)
                continue
            fi, fj = fi * si, fj * sj      # each table's inverse at V (the tables' thrusts were at their V_k)
            f = blended_newton(fi + w * (fj - fi), target, w, vi, vj, rpi, rpj, rdpi, rdpj)
            out.append(0.0 if f < 0.0 else f)
        return out


_THRUST_MAPS: dict = {}


def thrust_map(esc: Esc) -> EscThrustMap:
    """The (cached) EscThrustMap of an ESC description."""
    m = _THRUST_MAPS.get(id(esc))
    if m is None or m.esc is not esc:
        m = _THRUST_MAPS[id(esc)] = EscThrustMap(esc)
    return m


def duty_to_thrust(duty, voltage: float, esc: Esc) -> np.ndarray:
    """Thrust per fan [N] that a duty cycle produces at battery voltage `voltage`: the inverse of the description's
    map F_e = (V_ref/V)^1.5 F_fan, x = 0.1 F_e, pwm% = sum_j c_j x^j, duty = pwm%/100 (jsk_dragon.md 2.4).

    Duty at or below duty_idle stops the fan (0 N). Above it the duty is clamped to [.., duty_max] (the ESC's
    saturation, i.e. max_thrust of the reference) and the polynomial, increasing on its range (checked), is
    inverted: table look-up and linear interpolation, then Newton steps to round-off. A duty below the
    polynomial's zero-thrust value gives 0 N. (Plain floats: a few fans are cheaper than numpy calls.)
    """
    arr = np.asarray(duty, dtype=float)
    return np.array(thrust_map(esc).thrust(arr.ravel().tolist(), voltage)).reshape(arr.shape)


def thrust_to_duty(thrust, voltage: float, esc: Esc, voltage_blend: bool = True) -> np.ndarray:
    """Forward map (what the flight stack's ESC driver computes, with ESC_V_BLEND = voltage_blend), per fan: used
    by the bridge's benchmark and tools to produce realistic duties. Per reference k, duty_k = sum_j c_j (0.1
    (V_k/V)^1.5 F)^j / 100; the duty is the nearest reference's, blended with the other's around V
    (EscThrustMap.blend) as duty_i + w (duty_j - duty_i), then clamped to [duty_min, duty_max]."""
    i, j, w = blend_indices(thrust_map(esc).voltages, voltage, voltage_blend)

    def duty(k):
        ref = esc.references[k]
        x = 0.1 * (ref.voltage / voltage) ** 1.5 * np.asarray(thrust, dtype=float)
        return _pwm_percent(x, np.asarray(ref.poly, dtype=float)) / 100.0
    d = duty(i)
    return np.clip(d + w * (duty(j) - d) if w else d, esc.duty_min, esc.duty_max)


# ------------------------------------------------------------------------------------------------ servos
@dataclass(frozen=True)
class ServoScales:
    """Per-servo count scale and zero, in servo order (joints first, then gimbal roll/pitch per link)."""
    scale: np.ndarray
    zero: np.ndarray
    torque_scale: np.ndarray

    # (np.minimum/np.maximum instead of np.clip: the same values, without np.clip's Python-level dispatch, which
    # costs more than the arithmetic on a few servos in every frame)
    def to_angle(self, counts) -> np.ndarray:
        return (np.asarray(counts, dtype=float) - self.zero) * self.scale

    def to_counts(self, angle) -> np.ndarray:
        c = np.rint(np.asarray(angle, dtype=float) / self.scale) + self.zero
        return _int16(c)

    def to_load(self, torque) -> np.ndarray:
        return _int16(np.rint(np.asarray(torque, dtype=float) / self.torque_scale))


def _int16(c: np.ndarray) -> np.ndarray:
    """Whole numbers saturated to the int16 range, as int16."""
    return np.minimum(np.maximum(c, -32768.0), 32767.0).astype(np.int16)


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
        return float(self.spec.current_per_thrust * np.add.reduce(f * np.sqrt(f), axis=None))  # np.sum, minus its wrapper

    def update(self, fan_thrust, dt: float) -> None:
        """Draw the current of the given fan thrusts for dt seconds."""
        self.draw(self.current_for(fan_thrust), dt)

    def draw(self, current: float, dt: float) -> None:
        """Draw `current` for dt seconds."""
        self.current = current
        self.soc = max(self.soc - current * dt / (3600.0 * self.spec.capacity_ah), 0.0)

    @property
    def remaining_percent(self) -> int:
        return int(round(100.0 * self.soc))
