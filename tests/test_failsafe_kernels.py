"""The thrust-loss monitor's compiled sample (flightstack/runtime/failsafe_kernels.py) against the monitor as first
written (LowPass objects, control.degraded.measured_wrench and identify_thrust_loss in numpy), bit for bit, over
random flights: 3 to 8 modules, dt jitter and dt 0 ticks, resets, a growing deficit on one module so that the fit
finds suspects, the inertia array changing under the monitor (the vehicle passes the model's own: the measured
torque and the fit's metric follow it)."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from flightstack.control.degraded import acceleration_weights, identify_thrust_loss, measured_wrench
from flightstack.runtime.failsafe import METRIC_RTOL, THR_BASELINE_S, THR_FILTER_S, LowPass, ThrustLossMonitor
from flightstack.runtime.failsafe_kernels import BASE, LAM, W_CMD, W_MEAS
from params.rotation import quat_to_rot


class FirstFormMonitor:
    """ThrustLossMonitor before the compiled sample."""

    def __init__(self, mass, inertia, gravity):
        self.mass, self.gravity = float(mass), float(gravity)
        self.W = acceleration_weights(mass, inertia)
        self.M = self.W.T @ self.W
        self.inertia = np.asarray(inertia, dtype=float)
        self._metric_inertia = self.inertia.copy()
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
        moved = np.max(np.abs(self.inertia - self._metric_inertia)) > METRIC_RTOL * np.max(np.abs(self._metric_inertia))
        if moved:                      # the fit's metric follows the inertia, once it has moved by METRIC_RTOL
            self._metric_inertia = self.inertia.copy()
            self.W = acceleration_weights(self.mass, self.inertia)
            self.M = self.W.T @ self.W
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
            inertia *= 1.005                  # the model's inertia moved (same array object under both): within
        if tick == 150:                       # METRIC_RTOL the metric stays, beyond it it is rebuilt
            inertia *= 1.05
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


# ------------------------------------------------------------------------------------ Failsafes.check's fast path
def _detector_state(fs):
    debs = (fs.loc, fs.crash, fs.thr, fs.servo, fs.fence, fs.batt_low._deb, fs.batt_crit._deb)
    return ([(d.active, d._since) for d in debs], sorted(fs.active), fs.effectiveness.tolist(),
            (fs._tk_best, fs._tk_thrust, fs._tk_since), [(t.name, t.action, t.text, t.t) for t in fs.log])


@pytest.mark.parametrize("fence_and_gcs", [False, True])
@pytest.mark.parametrize("seed", range(12))
def test_check_with_its_quiet_fast_path_is_the_full_check(seed, fence_and_gcs):
    """Random ticks around every detector's bound (mode changes, tilt, rate, speed, a thrust-loss suspect, GCS,
    battery, IMU and servo timing, stuck and overloaded servos, a stuck or lagging gimbal, fence, NaN voltage,
    parameter changes): the
    Failsafes whose check may take the quiet path fire the same triggers with the same texts and end every tick
    with every detector's state equal to one that always runs every detector."""
    from types import SimpleNamespace

    from flightstack.parameters import ParameterRegistry
    from flightstack.runtime.failsafe import Failsafes
    from params.frames import rot_from_rpy
    from params.robot_description import load_description
    rng = np.random.default_rng(seed)
    desc = load_description(None)
    regs, sets = [ParameterRegistry(), ParameterRegistry()], []
    if fence_and_gcs:
        sets = [("FENCE_ENABLE", 1), ("FS_GCS_ENABLE", 1), ("FS_LOC_T", 0.0), ("FS_BATT_T", 0.0), ("FS_SERVO_T", 0.0),
                ("FS_THR_LOSS_T", 0.0), ("FS_CRASH_T", 0.1)]
    for reg in regs:
        for k, v in sets:
            reg.set(k, v)
    mass, inertia = 4.0, np.diag([0.1, 0.1, 0.2])
    fast, full = Failsafes(desc, regs[0], mass, inertia), Failsafes(desc, regs[1], mass, inertia)
    full._quiet = lambda *a: False
    quiet, took_quiet = fast._quiet, []
    fast._quiet = lambda *a: took_quiet.append(quiet(*a)) or took_quiet[-1]
    nj, home = desc.n_joints, np.zeros(3)
    modes = ["HOVER"] * 6 + ["LAND", "TAKEOFF", "IDLE", "DISARMED", "GRASP", "POSITION"]
    mode, t = "HOVER", 0.0
    for tick in range(300):
        t += 0.01
        if rng.random() < 0.03:
            mode = str(rng.choice(modes))
        if rng.random() < 0.005:
            tilt_max = float(rng.uniform(0.5, 1.2))
            for reg in regs:
                reg.set("FS_TILT_MAX", tilt_max)
        # one disturbance at a time on a tenth of the ticks (each detector's bound crossed), else a calm hover
        ev = int(rng.integers(16)) if rng.random() < 0.1 else -1
        tilt = float(rng.uniform(0.9, 1.3)) if ev == 0 else float(rng.uniform(0.0, 0.2))
        suspect = (int(rng.integers(4)), float(rng.uniform(3.0, 6.0)), float(rng.uniform(0.5, 0.9))) \
            if ev == 1 else (-1, 0.0, 0.0)
        q_cmd = rng.normal(0, 0.5, nj)
        n = desc.n_links
        g_cmd = (rng.normal(0, 0.5, n), rng.normal(0, 0.5, n))
        inp = SimpleNamespace(
            now=t, cog_position=np.array([rng.normal(0, 2.0 if ev == 2 else 0.1), 0.1, 1.0 + rng.normal(0, 1)]),
            cog_R=rot_from_rpy(tilt, 0.0, 0.1), cog_omega=rng.normal(0, 5.0 if ev == 3 else 0.1, 3),
            cog_velocity=rng.normal(0, 3.0 if ev == 4 else 0.1, 3),
            battery_v=None if ev == 5 else float("nan") if ev == 6 else float(rng.uniform(19.0, 21.0)) if ev == 7
            else 24.0,
            gcs_heartbeat_t=None if rng.random() < 0.5 else t - (6.0 if ev == 8 else 0.5),
            imu_t=t - (0.2 if ev == 9 else 0.0), servo_t=None if ev == 10 else t - (0.4 if ev == 11 else 0.0),
            servo_fault=ev == 12, q_meas=q_cmd + (0.3 if ev == 13 else 0.0),
            servo_torque=rng.normal(0, 1.0, nj) * (10.0 if ev == 13 and rng.random() < 0.5 else 1.0),
            thrust_total=float(rng.uniform(30, 50)), gimbal_roll_cmd=g_cmd[0], gimbal_pitch_cmd=g_cmd[1],
            # ev 14: a gimbal off its command and still (stuck), ev 15: off and moving (catching up)
            gimbal_roll=g_cmd[0] + (0.4 if ev in (14, 15) else 0.0), gimbal_pitch=g_cmd[1] + rng.normal(0, 0.02, n),
            gimbal_roll_rate=np.full(n, 3.0 if ev == 15 else 0.0), gimbal_pitch_rate=rng.normal(0, 0.1, n))
        airborne = mode not in ("IDLE", "DISARMED") and rng.random() > 0.02
        for fs in (fast, full):
            fs.thrust.suspect, fs.thrust.expected = suspect, 10.0
        got = fast.check(inp, mode, home, airborne, q_cmd)
        want = full.check(inp, mode, home, airborne, q_cmd)
        assert [(x.name, x.action, x.text, x.severity, x.mav_state) for x in got] == \
            [(x.name, x.action, x.text, x.severity, x.mav_state) for x in want], tick
        assert _detector_state(fast) == _detector_state(full), tick
        if rng.random() < 0.02:                 # disarm and re-arm: every detector afresh
            fast.reset(), full.reset()
    assert sum(took_quiet) >= 10     # the fast path was taken (latched failsafes keep it off until a reset)
    assert fast.log                  # and failsafes fired


_values = st.floats(allow_nan=True, allow_infinity=True, width=64) | st.sampled_from([0.0, -0.0, 1.0, -1.0])


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(_values, _values), min_size=1, max_size=12))
def test_largest_joint_error_and_torque_kernels_are_pythons_max_over_plain_floats(pairs):
    """The servo check's index and value: max(range(n), key=...) over abs() of the plain floats, the first of equal
    maxima, NaN never replacing (as Python compares)."""
    from flightstack.runtime.failsafe_kernels import largest_abs, largest_abs_difference
    a, b = (np.array(x, dtype=float) for x in zip(*pairs))
    err = [abs(x - y) for x, y in zip(a.tolist(), b.tolist())]
    j = max(range(len(err)), key=err.__getitem__)
    got = largest_abs_difference(a, b)
    assert got[0] == j and _same(got[1], err[j])
    mag = [abs(x) for x in a.tolist()]
    j = max(range(len(mag)), key=mag.__getitem__)
    got = largest_abs(a)
    assert got[0] == j and _same(got[1], mag[j])
