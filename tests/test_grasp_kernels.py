"""The compiled wrench-observer chain (flightstack/grasp/kernels.py) against its plain forms, bit for bit: the ESC
model's produced thrust (esc_model.produced_module_thrust, table_fan_thrust), WrenchObserver.update against the
update as first written (np.cross, two generalized_drive calls, observer_update, model_changed with copies), and
GraspSequence.observe over a random flight against the observe path as it was before (the plain functions every
tick)."""
from types import SimpleNamespace

import numpy as np
from hypothesis import given, settings, strategies as st

from flightstack.control.controller import CogState
from flightstack.grasp import kernels
from flightstack.grasp.esc_model import ProducedThrust, produced_module_thrust, table_fan_thrust
from flightstack.grasp.observer import WrenchObserver, generalized_momentum, low_pass_step, observer_update
from flightstack.model.robot_model import RobotModel
from flightstack.parameters import ParameterRegistry
from flightstack.runtime.grasp_sequence import PRE_GRASP_AVG_S, GraspSequence
from params.robot_description import load_description
from params.rotation import quat_to_rot

DESC = load_description(None)
ESC = DESC.esc
FANS = DESC.links[0].gimbal.fans.count
VOLTS = sorted(r.voltage for r in ESC.references)


def _same(a, b) -> bool:
    """Bit for bit (NaN equal to NaN, -0.0 distinct from 0.0)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


# voltages at, between and beyond the bench tables, and the unknown / invalid ones (the command itself)
_voltage = st.one_of(st.floats(VOLTS[0] - 3.0, VOLTS[-1] + 3.0), st.sampled_from(VOLTS + [None, float("nan"), -1.0]))
_thrust = st.floats(-5.0, 80.0) | st.sampled_from([0.0, -0.0, 1e-300, 65.6])


@settings(max_examples=300, deadline=None)
@given(st.lists(_thrust, min_size=1, max_size=8), _voltage)
def test_produced_thrust_kernel_is_produced_module_thrust_bit_for_bit(thrust, voltage):
    model = ProducedThrust(ESC, FANS)
    out = np.empty(len(thrust))
    assert _same(model.into(thrust, voltage, out), produced_module_thrust(ESC, FANS, thrust, voltage))
    # the voltage's tables are cached: a second reading at another voltage, then back
    model.into(thrust, 24.0, out)
    assert _same(model.into(thrust, voltage, out), produced_module_thrust(ESC, FANS, thrust, voltage))


def test_produced_thrust_kernel_with_tables_of_different_degrees_and_order():
    """A description whose tables are listed out of voltage order and have 3 and 5 coefficients."""
    r0, r1, r2 = ESC.references[0], ESC.references[1], ESC.references[2]
    short = SimpleNamespace(voltage=r2.voltage, max_thrust=r2.max_thrust, poly=tuple(r2.poly[:3]))
    esc = SimpleNamespace(references=(r1, short, r0), duty_min=ESC.duty_min, duty_max=ESC.duty_max)
    model = ProducedThrust(esc, 2)
    rng = np.random.default_rng(3)
    for _ in range(300):
        lam = rng.uniform(-2.0, 40.0, 4)
        v = float(rng.uniform(22.0, 27.0))
        assert _same(model.into(lam, v, np.empty(4)), produced_module_thrust(esc, 2, lam, v))


@settings(max_examples=300, deadline=None)
@given(st.integers(0, len(ESC.references) - 1), st.floats(-0.2, 1.2), st.floats(-3.0, 3.0))
def test_table_fan_thrust_kernel_is_the_plain_newton_bit_for_bit(i, duty, x0):
    ref = ESC.references[i]
    c = np.array(ref.poly, dtype=float)
    got = kernels.table_fan_thrust(c, len(ref.poly), float(ref.max_thrust), duty, x0)
    assert _same(got, table_fan_thrust(ref, duty, x0))


class FirstFormObserver:
    """WrenchObserver as first written (before the compiled step): every product from scratch, np.cross."""

    def __init__(self, K, gravity):
        self.K, self.gravity = np.asarray(K, dtype=float), float(gravity)
        self.w_hat, self._integral, self._drive, self._wrench = np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6)
        self._P0 = self._last = None

    def _drive_of(self, mass, inertia, R, w, om):
        out = np.empty(6)
        out[:3] = np.asarray(R, dtype=float) @ np.asarray(w, dtype=float)[:3]
        out[2] -= float(mass) * self.gravity
        out[3:] = np.asarray(w, dtype=float)[3:] - np.cross(om, np.asarray(inertia, dtype=float) @ om)
        return out

    def update(self, dt, mass, inertia, v, om, R, wrench):
        P = generalized_momentum(mass, inertia, v, om)
        om = np.asarray(om, dtype=float)
        if self._P0 is None:
            self._P0 = P.copy()
        else:
            end = self._drive_of(mass, inertia, R, self._wrench, om)
            self._integral, self.w_hat = observer_update(self._integral, self.w_hat, 0.5 * (self._drive + end), P,
                                                         self._P0, self.K, dt)
        self._wrench = np.array(wrench, dtype=float)
        self._drive = self._drive_of(mass, inertia, R, self._wrench, om)
        self._last = (float(mass), np.array(inertia, dtype=float), np.array(v, dtype=float), om.copy())
        return self.w_hat.copy()

    def model_changed(self, new_mass, new_inertia):
        if self._last is None or self._P0 is None:
            return
        m, inertia, v, om = self._last
        dP = generalized_momentum(new_mass, new_inertia, v, om) - generalized_momentum(m, inertia, v, om)
        self._P0 = self._P0 + dP
        shift = np.zeros(6)
        shift[2] = (float(new_mass) - m) * self.gravity
        self.w_hat = self.w_hat + shift
        with np.errstate(divide="ignore", invalid="ignore"):
            self._integral = self._integral - np.where(self.K > 0, shift / self.K, 0.0)
        self._drive[2] -= shift[2]
        self._last = (float(new_mass), np.array(new_inertia, dtype=float), v, om)


def _random_inertia(rng):
    A = rng.normal(size=(3, 3))
    return A @ A.T + 0.05 * np.eye(3)


def _random_R(rng):
    return quat_to_rot(rng.normal(size=4) / 2.0 + np.array([1.0, 0, 0, 0]))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2 ** 32 - 1))
def test_wrench_observer_step_is_the_first_form_with_rebasings_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    K = np.where(rng.random(6) < 0.2, 0.0, rng.uniform(0, 10, 6))   # a zero gain: model_changed's where()
    got, ref = WrenchObserver(K, 9.80665), FirstFormObserver(K, 9.80665)
    got.model_changed(2.0, np.eye(3))           # before any update: nothing to re-base
    ref.model_changed(2.0, np.eye(3))
    for t in range(30):
        m, inertia, R = rng.uniform(3, 12), _random_inertia(rng), _random_R(rng)
        v, om, w = rng.normal(0, 1, 3), rng.normal(0, 3, 3), rng.normal(0, 20, 6)
        dt = rng.uniform(0.002, 0.02)
        assert _same(got.update(dt, m, inertia, v, om, R, w), ref.update(dt, m, inertia, v, om, R, w))
        if rng.random() < 0.2:
            m2, I2 = rng.uniform(3, 12), _random_inertia(rng)
            got.model_changed(m2, I2)
            ref.model_changed(m2, I2)
            assert _same(got.w_hat, ref.w_hat) and _same(got._P0, ref._P0) and _same(got._integral, ref._integral)
        if t == 15:
            got.reset()
            ref.__init__(K, 9.80665)


class PlainObservePath:
    """GraspSequence.observe's numerics as they were before the compiled chain (the plain function every tick)."""

    def __init__(self, seq):
        self.seq = seq
        self.obs = FirstFormObserver(seq.observer.K, seq.observer.gravity)
        self.lam = self.v = self.om = self.fz_free = None
        self.obs_dt = 0.0

    def observe(self, model, cog, out, dt, voltage):
        seq = self.seq
        tc = float(seq.desc.rotor.time_constant)
        produced = produced_module_thrust(seq.desc.esc, seq._fans, out.thrust, voltage)
        if self.lam is None:
            self.lam = produced
        else:
            self.lam += (produced - self.lam) * (dt / (tc + dt) if tc > 0 else 1.0)
        fc = seq.obs_cfg.vel_lpf_hz
        self.v = low_pass_step(self.v, cog.velocity, dt, fc)
        self.om = low_pass_step(self.om, cog.omega, dt, fc)
        self.obs_dt += dt
        if self.obs_dt + 1e-9 < 1.0 / seq.obs_cfg.rate_hz:
            return
        step_dt, self.obs_dt = self.obs_dt, 0.0
        w_hat = self.obs.update(step_dt, model.mass, model.inertia, self.v, self.om, cog.R, model.wrench(self.lam))
        k = min(1.0, step_dt / PRE_GRASP_AVG_S)
        fz = float(w_hat[2])
        self.fz_free = fz if self.fz_free is None else self.fz_free + k * (fz - self.fz_free)


@settings(max_examples=6, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.sampled_from([(100.0, 10.0), (50.0, 0.0), (100.0, 3.0)]))
def test_grasp_sequence_observe_is_the_plain_path_over_a_random_flight_bit_for_bit(seed, rates):
    """Random joints, gimbals, commands, battery readings (held for a few ticks, some unknown) and loop dt; the
    observer at OBS_RATE_HZ with OBS_VEL_LPF_HZ on and off."""
    rng = np.random.default_rng(seed)
    reg = ParameterRegistry()
    reg.set("OBS_RATE_HZ", rates[0])
    reg.set("OBS_VEL_LPF_HZ", rates[1])
    seq = GraspSequence(DESC, reg, controller=None)
    plain = PlainObservePath(seq)
    model = RobotModel(DESC)
    n, nj = DESC.n_links, DESC.n_joints
    voltage = 24.7
    for tick in range(60):
        model.update(rng.uniform(-1.2, 1.2, nj), rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n))
        cog = CogState(rng.normal(0, 1, 3), rng.normal(0, 0.5, 3), _random_R(rng), rng.normal(0, 1, 3))
        out = SimpleNamespace(thrust=rng.uniform(0.0, 30.0, DESC.n_rotors))
        if rng.random() < 0.3:
            voltage = None if rng.random() < 0.15 else float(rng.uniform(VOLTS[0] - 1.0, VOLTS[-1] + 1.0))
        dt = 0.01 if rng.random() < 0.7 else float(rng.uniform(0.005, 0.015))
        seq._voltage = voltage
        seq.observe(model, cog, out, dt)
        plain.observe(model, cog, out, dt, voltage)
        assert _same(seq._lam, plain.lam) and _same(seq._v_obs, plain.v) and _same(seq._om_obs, plain.om)
        assert _same(seq.observer.w_hat, plain.obs.w_hat), tick
        assert (seq._fz_free is None and plain.fz_free is None) or _same(seq._fz_free, plain.fz_free)
    assert seq._fz_free is not None
