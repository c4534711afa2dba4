"""The thrust-loss monitor's compiled sample (flightstack/runtime/failsafe_kernels.py) against the monitor as first
written (LowPass objects, control.degraded.measured_wrench and identify_thrust_loss in numpy), bit for bit, over
random flights: 3 to 8 modules, dt jitter and dt 0 ticks, resets, a growing deficit on one module so that the fit
finds suspects, the inertia array changing under the monitor (the vehicle passes the model's own)."""
import numpy as np
from hypothesis import given, settings, strategies as st

from flightstack.control.degraded import acceleration_weights, identify_thrust_loss, measured_wrench
from flightstack.runtime.failsafe import THR_BASELINE_S, THR_FILTER_S, LowPass, ThrustLossMonitor
from flightstack.runtime.failsafe_kernels import BASE, LAM, W_CMD, W_MEAS
from params.rotation import quat_to_rot


class FirstFormMonitor:
    """ThrustLossMonitor before the compiled sample."""

    def __init__(self, mass, inertia, gravity):
        self.mass, self.gravity = float(mass), float(gravity)
        self.W = acceleration_weights(mass, inertia)
        self.M = self.W.T @ self.W
        self.inertia = np.asarray(inertia, dtype=float)
        self.w_cmd, self.w_meas = LowPass(THR_FILTER_S), LowPass(THR_FILTER_S)
        self._v_prev = self._w_prev = None
        self.suspect = (-1, 0.0, 0.0)
        self.lam_f, self.baseline = LowPass(THR_FILTER_S), LowPass(THR_BASELINE_S)
        self.learnt_s = 0.0

    def reset(self):
        self.w_cmd.reset(), self.w_meas.reset(), self.lam_f.reset(), self.baseline.reset()
        self.learnt_s = 0.0
        self._v_prev = self._w_prev = None
        self.suspect = (-1, 0.0, 0.0)

    def sample(self, Q, lam_effective, R, velocity, omega, dt):
        v, w = np.asarray(velocity, dtype=float), np.asarray(omega, dtype=float)
        if self._v_prev is None or dt <= 0:
            self._v_prev, self._w_prev = v.copy(), w.copy()
            return self.suspect
        acc, alpha = (v - self._v_prev) / dt, (w - self._w_prev) / dt
        self._v_prev, self._w_prev = v.copy(), w.copy()
        lam = self.lam_f.update(lam_effective, dt)
        wc = self.w_cmd.update(np.asarray(Q) @ np.asarray(lam_effective, float), dt)
        wm = self.w_meas.update(measured_wrench(self.mass, self.inertia, self.gravity, R, acc, w, alpha), dt)
        unexplained = wc - wm
        base = self.baseline.y.copy() if self.baseline.y is not None else unexplained
        self.baseline.update(unexplained, dt)
        self.learnt_s += dt
        if self.learnt_s < THR_BASELINE_S:
            self.suspect = (-1, 0.0, 0.0)
        else:
            self.suspect = identify_thrust_loss(Q, unexplained - base, self.W, self.M)
        k = self.suspect[0]
        self.expected = float(lam[k]) if k >= 0 else 0.0
        return self.suspect


def _same(a, b):
    return np.asarray(a, dtype=float).tobytes() == np.asarray(b, dtype=float).tobytes()


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(3, 8))
def test_compiled_sample_is_the_first_form_monitor_bit_for_bit(seed, n):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(3, 3))
    inertia = A @ A.T + 0.05 * np.eye(3)
    mass, g = rng.uniform(3, 12), 9.80665
    got, ref = ThrustLossMonitor(mass, inertia, g), FirstFormMonitor(mass, inertia, g)
    Q = rng.normal(size=(6, n))
    Q[2] = np.abs(Q[2]) + 0.5
    v, w, lam = rng.normal(0, 0.2, 3), rng.normal(0, 0.2, 3), rng.uniform(5, 20, n)
    lost, found = int(rng.integers(n)), 0
    for tick in range(220):
        if tick % 7 == 0:
            Q = Q + rng.normal(0, 0.01, (6, n))
        if tick == 100:
            inertia *= 1.01                   # the model's inertia moved (same array object under both)
        R = quat_to_rot(rng.normal(size=4) * 0.1 + np.array([1.0, 0, 0, 0]))
        v, w = v + rng.normal(0, 0.05, 3), w + rng.normal(0, 0.05, 3)
        lam_eff = lam * (1.0 + 0.05 * rng.normal(size=n))
        lam_eff[lost] *= 1.0 + 0.02 * max(tick - 80, 0)     # the command grows, the motion does not: a deficit
        dt = 0.0 if rng.random() < 0.03 else float(rng.choice([0.04, rng.uniform(0.02, 0.06)]))
        if rng.random() < 0.01:
            got.reset(), ref.reset()
        s_got, s_ref = got.sample(Q, lam_eff, R, v, w, dt), ref.sample(Q, lam_eff, R, v, w, dt)
        assert s_got == s_ref and _same(s_got[1:], s_ref[1:]), tick
        if ref.w_cmd.y is not None:
            st_ = got._state
            assert _same(st_[W_CMD:W_CMD + 6], ref.w_cmd.y) and _same(st_[W_MEAS:W_MEAS + 6], ref.w_meas.y)
            assert _same(st_[BASE:BASE + 6], ref.baseline.y) and _same(st_[LAM:LAM + n], ref.lam_f.y)
            assert got.learnt_s == ref.learnt_s
        if hasattr(ref, "expected"):
            assert _same(got.expected, ref.expected)
        found += s_ref[0] >= 0
    assert found > 0 or ref.learnt_s < THR_BASELINE_S   # the flight reached the fit with suspects
