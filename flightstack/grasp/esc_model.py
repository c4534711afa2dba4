"""The thrust the rotors produce for the duty the ESC driver writes: the J w of eq 104 (issue 13).

The ESC driver (hal/esc.py, the lab's firmware pwmConversion) turns a module thrust into duty with the bench table
of the reference voltage NEAREST the battery voltage, scaled by (V_ref / V)^1.5. The bench tables are the thrust a
fan gives at their own voltages; between two of them the fan's thrust at a duty lies between theirs, not on the
nearest one's scaled curve. The two differ by a sawtooth in V of up to ~2 % of the whole thrust (24.7 V: +2.1 %,
23.7 V: +2.2 %, 23.5 V: -1.4 %, exact at the reference voltages), and the battery sags under a grasped object's
extra thrust: the observer fed the command then sees the step of that error at the grasp, 1.2 N (12 % of a 1 kg
object) in SITL. Here the produced thrust is the bench tables read at the written duty and interpolated linearly in
voltage (beyond the end tables the end table scaled by (V / V_ref)^1.5, the firmware's own voltage law).

With ESC_V_BLEND 1 (the default) the driver blends the two tables around the voltage (hal.esc.blend_references)
and the sawtooth is gone: the produced thrust is the command within 0.003-0.08 %; this model follows the
driver's setting (`voltage_blend`).
"""
from __future__ import annotations

import math

import numpy as np

from flightstack.grasp.kernels import produced_thrust
from hal.esc import driver_references, voltage_factor


def _poly(c, x: float) -> float:
    acc = 0.0
    for a in reversed(c):
        acc = acc * x + a
    return acc


def _dpoly(c, x: float) -> float:
    acc = 0.0
    for j in range(len(c) - 1, 0, -1):
        acc = acc * x + j * c[j]
    return acc


def table_fan_thrust(ref, duty: float, x0: float | None = None) -> float:
    """Thrust per fan (N) that the bench table `ref` gives at `duty`: the root x in [0, 0.1 max_thrust] of
    pwm%(x) = 100 duty (Newton from x0, else from the middle; the tables are monotone there), F = 10 x.
    Below the table's zero-thrust duty: 0; above its full-thrust duty: max_thrust."""
    c, x_max = ref.poly, 0.1 * ref.max_thrust
    target = 100.0 * float(duty)
    if target <= _poly(c, 0.0):
        return 0.0
    if target >= _poly(c, x_max):
        return float(ref.max_thrust)
    x = min(max(0.5 * x_max if x0 is None else float(x0), 0.0), x_max)
    for _ in range(30):
        step = (_poly(c, x) - target) / _dpoly(c, x)
        x = min(max(x - step, 0.0), x_max)
        if abs(step) < 1e-12:
            break
    return 10.0 * x


def interpolation_tables(esc, v: float) -> list:
    """The bench tables the produced thrust is read from at pack voltage v, with their weights: the two tables
    around v linearly in voltage; below the lowest or above the highest, that table scaled by (v / V_ref)^1.5."""
    refs = sorted(esc.references, key=lambda r: r.voltage)
    if v <= refs[0].voltage:
        return [(refs[0], (v / refs[0].voltage) ** 1.5)]
    if v >= refs[-1].voltage:
        return [(refs[-1], (v / refs[-1].voltage) ** 1.5)]
    k = next(j for j in range(len(refs) - 1) if refs[j].voltage <= v <= refs[j + 1].voltage)
    w = (v - refs[k].voltage) / (refs[k + 1].voltage - refs[k].voltage)
    return [(refs[k], 1.0 - w), (refs[k + 1], w)]


def produced_module_thrust(esc, fans_per_module: int, thrust, voltage, voltage_blend: bool = True) -> np.ndarray:
    """Per module: the thrust its fans produce for the duty the ESC driver computes from `thrust` (N per module)
    at battery `voltage` (V): the driver's duty (nearest table, clipped to [duty_min, duty_max], blended with the
    other table around the voltage unless voltage_blend is off), then the bench tables at that duty interpolated
    in voltage. `voltage` None (unknown): the command itself (the driver then uses its first table unscaled,
    which is then also the model)."""
    lam = np.asarray(thrust, dtype=float)
    if voltage is None or not (math.isfinite(voltage) and voltage > 0):
        return lam.copy()
    v = float(voltage)
    i, j, w = driver_references(esc, v, voltage_blend)
    near, far = esc.references[i], esc.references[j]
    vf, vf_far = voltage_factor(near.voltage, v), voltage_factor(far.voltage, v)
    pairs = interpolation_tables(esc, v)
    out = np.empty_like(lam)
    for m, t in enumerate(lam.tolist()):
        f_e = min(max(t * vf / fans_per_module, 0.0), near.max_thrust)   # the driver's F_e and its clip
        raw = 0.01 * _poly(near.poly, 0.1 * f_e)
        if w != 0.0:   # the driver blends before its clamp
            f_far = min(max(t * vf_far / fans_per_module, 0.0), far.max_thrust)
            raw = raw + w * (0.01 * _poly(far.poly, 0.1 * f_far) - raw)
        duty = min(max(raw, esc.duty_min), esc.duty_max)
        # unblended, the nearest table gives F_e back at an unclipped duty (no root to find); else Newton from it
        out[m] = fans_per_module * sum(
            wt * (f_e if r is near and duty == raw and w == 0.0 else table_fan_thrust(r, duty, 0.1 * f_e))
            for r, wt in pairs)
    return out


class ProducedThrust:
    """produced_module_thrust for one description's ESC, compiled (grasp.kernels.produced_thrust): the bench tables
    as arrays once, the voltage's tables and weights (the ** 1.5 laws, in Python as above) once per battery reading,
    the per-module Newton solves in one call. Same bits as produced_module_thrust (tests/test_grasp_kernels.py)."""

    def __init__(self, esc, fans_per_module: int, voltage_blend: bool = True):
        self.esc, self.fans = esc, int(fans_per_module)
        self.voltage_blend = bool(voltage_blend)   # the driver's ESC_V_BLEND
        refs = esc.references
        self._n_coef = np.array([len(r.poly) for r in refs], dtype=np.int64)
        self._polys = np.zeros((len(refs), int(self._n_coef.max())))
        for i, r in enumerate(refs):
            self._polys[i, :len(r.poly)] = [float(c) for c in r.poly]
        self._max_thrust = np.array([float(r.max_thrust) for r in refs])
        self._voltage: float | None = None
        self._at_voltage: tuple = ()
        self._pair_ref = np.zeros(2, dtype=np.int64)
        self._pair_w = np.zeros(2)

    def _tables_at(self, v: float) -> tuple:
        """(nearest table, its voltage factor, the driver's other table, its factor and weight, number of tables to
        interpolate) at voltage v; the tables' indices and weights into _pair_ref, _pair_w: produced_module_thrust's
        choice, in its arithmetic."""
        if v == self._voltage:
            return self._at_voltage
        esc = self.esc
        i, j, w = driver_references(esc, v, self.voltage_blend)
        vf = voltage_factor(esc.references[i].voltage, v)
        vf_far = voltage_factor(esc.references[j].voltage, v)
        pairs = interpolation_tables(esc, v)
        for p, (r, wt) in enumerate(pairs):
            self._pair_ref[p] = next(j for j, ref in enumerate(esc.references) if ref is r)
            self._pair_w[p] = wt
        self._voltage, self._at_voltage = v, (i, vf, j, vf_far, w, len(pairs))
        return self._at_voltage

    def at_voltage(self, voltage) -> tuple:
        """(the ESC model applies, nearest table, its voltage factor, the driver's other table, its factor and
        weight, tables interpolated) for a battery reading; None or not a positive finite voltage: the command
        itself is the model (produced_module_thrust)."""
        if voltage is None or not (math.isfinite(voltage) and voltage > 0):
            return False, 0, 1.0, 0, 1.0, 0.0, 0
        return (True, *self._tables_at(float(voltage)))

    def into(self, thrust, voltage, out: np.ndarray) -> np.ndarray:
        """produced_module_thrust(esc, fans, thrust, voltage) written into out (float64, one per module)."""
        lam = np.asarray(thrust, dtype=float)
        use, near, vf, far, vf_far, w_far, n_pairs = self.at_voltage(voltage)
        if not use:
            out[:] = lam
            return out
        produced_thrust(lam, self.fans, self._polys, self._n_coef, self._max_thrust, near, vf, far, vf_far, w_far,
                        self._pair_ref, self._pair_w, n_pairs, float(self.esc.duty_min), float(self.esc.duty_max), out)
        return out

    def tick_args(self, voltage) -> tuple:
        """grasp.kernels.observer_inputs' ESC arguments after the thrust, for a battery reading: (the model applies,
        fans, polys, n_coef, max_thrust, nearest table, its factor, the driver's other table, its factor and weight,
        pair tables, pair weights, their number, duty_min, duty_max)."""
        use, near, vf, far, vf_far, w_far, n_pairs = self.at_voltage(voltage)
        return (use, self.fans, self._polys, self._n_coef, self._max_thrust, near, vf, far, vf_far, w_far,
                self._pair_ref, self._pair_w, n_pairs, float(self.esc.duty_min), float(self.esc.duty_max))
