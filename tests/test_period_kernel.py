"""The compiled period kernel (sim_bridge/period_kernel.py) against the Python path it replaces, its oracle
(`Simulator(compiled=False)`): the same frames for the same seed and commands. Physics, fan rows, servo reports,
motion capture, battery and ground truth bit for bit; the IMU samples to 1e-12 (the only reordered arithmetic:
the fans' vibration sum, in fan order instead of numpy's BLAS blocking)."""
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from params.robot_description import load_description
from sim_bridge.events import SimEvent
from sim_bridge.hardware import EscThrustMap, thrust_to_duty
from sim_bridge.profiles import load_profile
from sim_bridge.realism import EscCurve
from sim_bridge.sensors import SensorConfig
from sim_bridge.simulator import SimConfig, Simulator
from sim_bridge.wind import WindConfig

REAL = load_profile("realistic")
ROBOTS = {"quad": None, "hex": "params/robots/dragon_hex.yaml", "tri": "params/robots/dragon_tri.yaml"}


def _config(**kw):
    return SimConfig(profile=REAL, sensors=SensorConfig(mocap_latency=0.004, mocap_dropout_prob=0.05), **kw)


def _fly(compiled: bool, desc, scene="empty", cfg=None, events=(), n=80, seed=3):
    """Frames of a fixed, varying command sequence (thrust ramp, servo wiggle, a torque-enable change)."""
    sim = Simulator(desc, scene, cfg or _config(), seed=seed, events=events, compiled=compiled)
    q = sim.backend.servo_angles()
    frames = [sim.last_frame]
    for k in range(n):
        duty = thrust_to_duty(np.full(sim.n_fans, 6.0 + 0.05 * k), 22.8 - 0.01 * k, sim.desc.esc)
        mask = 0xFFFFFFFF if k < 50 or k > 60 else 0xFFFFFFFE  # servo 0 limp for a while
        cmd = sim.command_from_physical(duty, q + 0.05 * np.sin(0.2 * k), armed=k > 5, torque_enable=mask)
        frames.append(sim.step(cmd if k % 7 else None))
    return sim, frames


def _assert_same(fa, fb):
    assert len(fa) == len(fb)
    worst = 0.0
    for a, b in zip(fa, fb):
        assert (a.seq, a.time_s, a.period_s) == (b.seq, b.time_s, b.period_s)
        assert a.truth == b.truth
        assert a.mocap == b.mocap and a.objects == b.objects
        assert a.battery == b.battery and a.events == b.events
        for name in ("position", "velocity", "load", "error"):
            assert np.array_equal(getattr(a.servo, name), getattr(b.servo, name)), name
            assert getattr(a.servo, name).dtype == getattr(b.servo, name).dtype, name
        assert len(a.imu) == len(b.imu)
        for x, y in zip(a.imu, b.imu):
            assert x.time_s == y.time_s
            worst = max(worst, float(np.max(np.abs(np.r_[x.gyro, x.accel] - np.r_[y.gyro, y.accel]))))
    assert worst <= 1e-12, worst
    return worst


@pytest.mark.parametrize("robot", sorted(ROBOTS))
def test_kernel_frames_are_the_python_paths(robot):
    desc = load_description(ROBOTS[robot])
    sim_a, fa = _fly(True, desc)
    sim_b, fb = _fly(False, desc)
    assert sim_a._kernel is not None and sim_b._kernel is None
    _assert_same(fa, fb)
    for name in ("filtered", "bias", "phase"):  # the IMU's state too (the kernel updates it in place)
        assert np.allclose(getattr(sim_a.imu, name), getattr(sim_b.imu, name), rtol=0, atol=1e-12), name


def test_kernel_with_faults_wind_objects_and_a_reset():
    """Scheduled faults (IMU and mocap dropouts, rotor loss, stuck servo, noise scale, battery sag), wind drag
    and turbulence, a scene with an object the motion capture tracks; then reset() and the same flight again."""
    events = (SimEvent(0.1, "imu_dropout", (0.033,)), SimEvent(0.2, "mocap_dropout", (0.05,)),
              SimEvent(0.25, "rotor_loss", (1, 0.6)), SimEvent(0.3, "servo_stuck", (2,)),
              SimEvent(0.4, "noise_scale", (2.5,)), SimEvent(0.5, "battery_soc", (0.2,)),
              SimEvent(0.55, "mocap_latency", (0.02,)))
    cfg = _config(wind=WindConfig(speed=3.0, direction_deg=40.0, turbulence="moderate"))
    desc = load_description()
    sim_a, fa = _fly(True, desc, "box", cfg, events)
    sim_b, fb = _fly(False, desc, "box", cfg, events)
    assert any(not f.imu for f in fa) and fa[-1].objects
    _assert_same(fa, fb)
    for sim in (sim_a, sim_b):
        sim.reset()
    _assert_same([sim_a.step(None) for _ in range(20)], [sim_b.step(None) for _ in range(20)])


def test_kernel_at_other_sensor_rates():
    """IMU at 1 kHz and 250 Hz (sample instants inside and across the 10 ms period), mocap at 200 Hz (two
    samples a period: the no-overtaking rule of the jittered latency between them) and 50 Hz."""
    desc = load_description()
    for imu_hz, mocap_hz in ((1000.0, 200.0), (250.0, 50.0)):
        cfg = replace(_config(), sensors=SensorConfig(imu_hz=imu_hz, mocap_hz=mocap_hz))
        _assert_same(_fly(True, desc, cfg=cfg, n=30)[1], _fly(False, desc, cfg=cfg, n=30)[1])


def test_the_kernel_is_compiled_when_prepared_not_in_the_first_period(monkeypatch):
    """A cold numba cache takes 20-60 s to compile the kernel: that must happen in prepare_kernel (before the
    bridge's first frame), not inside a period (a flight stack holding its first frame gives up after 30 s)."""
    import sim_bridge.period_binding as binding
    compiled = []
    monkeypatch.setattr(binding.run_period, "compile", lambda sig: compiled.append(sig))
    sim = Simulator(None, "empty", _config(), seed=1, compiled=True)
    sim.prepare_kernel()
    assert len(compiled) == 1 and len(compiled[0]) == 2             # the kernel's two arguments (F, I), typed
    assert compiled[0][0].dtype.name == "float64" and compiled[0][-1].dtype.name == "int64"


def test_ideal_world_and_jsbsim_keep_the_python_path():
    sim = Simulator(config=SimConfig(), compiled=True)
    sim.step(None)
    assert sim._kernel is None
    sim = Simulator(config=_config(physics="jsbsim"), compiled=True)
    sim.step(None)
    assert sim._kernel is None


# ------------------------------------------------------------------------------------------------ ESC
_MAP = EscThrustMap(load_description().esc)
_MAP_NEAREST = EscThrustMap(load_description().esc, voltage_blend=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.one_of(st.floats(0.0, 1.0), st.sampled_from([0.0, 1.0, 0.05, 0.5])), min_size=1, max_size=16),
       st.floats(14.0, 30.0), st.booleans(), st.integers(0, 2 ** 32 - 1), st.sampled_from([1.0, 0.93]),
       st.booleans())
def test_fan_targets_are_the_esc_curve_bit_for_bit(duties, voltage, interpolate, seed, density, blend):
    """`fan_targets` against `EscCurve.thrust` x fan scale (x density) over duties from off to saturated and
    battery voltages below, between and above the bench tables', with the flight stack's map blended around the
    voltage (ESC_V_BLEND 1) or not."""
    from sim_bridge.period_kernel import esc_tables, fan_targets
    rng = np.random.default_rng(seed)
    n = len(duties)
    factor, scale = rng.normal(1.0, 0.03, n), np.where(rng.random(n) < 0.2, 0.5, 1.0)
    curve = EscCurve(_MAP if blend else _MAP_NEAREST, factor, interpolate=interpolate)
    want = np.multiply(curve.thrust(list(duties), voltage), scale)
    if density != 1.0:
        want = want * density
    volts, pwm, xs, rpoly, rdpoly, c0 = esc_tables(_MAP)
    out = np.empty(n)
    fan_targets(np.array(duties), voltage, curve.kernel_mode, factor, scale, density, volts, np.array(curve.volts), pwm,
                xs, rpoly, rdpoly, c0, float(_MAP.esc.duty_idle), float(_MAP.esc.duty_max), out)
    assert np.array_equal(out, want)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 300), st.integers(0, 2 ** 32 - 1))
def test_pairwise_sum_is_numpys_sum_bit_for_bit(n, seed):
    """The kernel's sum of the fans' F^1.5 (battery current) against np.add.reduce, every length up to past the
    pairwise block of 128."""
    from sim_bridge.period_kernel import _pairwise_sum
    a = np.random.default_rng(seed).uniform(0.0, 60.0, n) ** 1.5
    assert _pairwise_sum(a) == np.add.reduce(a, axis=None)


@pytest.mark.parametrize("seed", range(4))
def test_servo_rows_are_the_servo_trajectorys_bit_for_bit(seed):
    """The kernel's servo part (`_servo_rows`: counts -> clipped angles, stuck servos, the target history, delay
    groups with mid-period deliveries, slew, limp servos) against `Simulator._servo_inputs`' conversion and
    `ServoTrajectory.receive` / `.setpoints`, the Python path, over random commands."""
    import math

    from sim_bridge.period_kernel import _servo_rows
    from sim_bridge.servos import ServoTrajectory
    rng = np.random.default_rng(200 + seed)
    n, dt, n_sub = 9, 0.001, int(rng.choice([4, 5, 10]))
    delay = rng.choice([0.0, 0.01, 0.0035, 0.007, 0.025], n)
    speed = rng.uniform(0.3, 15.0, n)
    zero, scale = rng.uniform(1900, 2200, n), rng.uniform(0.0005, 0.002, n)
    lo, hi = rng.uniform(-1.5, -0.5, n), rng.uniform(0.5, 1.5, n)
    start = rng.uniform(-0.5, 0.5, n)
    servos = ServoTrajectory(delay, speed, dt, n_sub)
    servos.reset(start)
    cap = int(servos.max_delay / servos.period) + 4
    hist_t, hist_v, hist = np.empty(cap), np.empty((cap, n)), np.array([0, 1], dtype=np.int64)
    hist_t[0], hist_v[0] = -math.inf, start
    setpoint = start.copy()
    qpos, qadr = rng.uniform(-1, 1, n + 3), np.arange(3, n + 3, dtype=np.int64)
    stuck, stuck_angle = np.zeros(n, dtype=bool), rng.uniform(-0.3, 0.3, n)
    counts = np.rint(zero).astype(np.int16)
    out, want = np.empty((n_sub, n)), np.empty((n_sub, n))
    for k in range(150):
        t0 = k * n_sub * dt
        has_cmd = rng.random() < 0.9
        if rng.random() < 0.6:  # new counts for some servos, a few beyond the joint range
            counts = np.where(rng.random(n) < 0.5, rng.integers(0, 4096, n), counts).astype(np.int16)
        if k == 70:
            stuck[2] = True
        enabled = rng.random(n) < 0.9
        qpos[3:] = rng.uniform(-1, 1, n)
        if has_cmd:
            target = np.subtract(counts, zero)
            target *= scale
            np.minimum(np.maximum(target, lo, out=target), hi, out=target)
        else:
            target = start
        if stuck.any():
            target = np.where(stuck, stuck_angle, target)
        servos.receive(t0, target)
        angles = qpos[qadr].copy()
        servos.setpoints(t0, None if enabled.all() else enabled, None if enabled.all() else angles, want)
        _servo_rows(t0, has_cmd, counts.astype(float), enabled, qpos, qadr, start, zero, scale, lo, hi,
                    bool(stuck.any()), stuck, stuck_angle, delay, servos.max_delay, servos.period, dt, servos.slew,
                    hist_t, hist_v, hist, setpoint, out)
        assert np.array_equal(out, want), k
        assert np.array_equal(setpoint, servos.setpoint), k
        assert hist[1] == len(servos.times)


# ------------------------------------------------------------------------------------------------ MuJoCo errors
def _tiny_arena_sim(monkeypatch, compiled: bool):
    """The plate scene (robot resting on the floor: contacts) compiled with a 40 kB arena: MuJoCo's stack runs
    out inside mj_step after a few frames ("mj_stackAlloc: out of memory"), a fatal error."""
    import sim_bridge.simulator as simulator
    build = simulator.build_model

    def small_arena(*args, **kw):
        built = build(*args, **kw)
        built.spec.memory = 40000
        built.model = built.spec.compile()
        return built
    monkeypatch.setattr(simulator, "build_model", small_arena)
    sim = Simulator(None, "plate", _config(), seed=2, compiled=compiled)
    sim.prepare_kernel()
    return sim


def test_a_mujoco_fatal_error_in_a_kernel_step_raises_fatal_error_as_the_python_path(monkeypatch, tmp_path):
    """MuJoCo's fatal error inside a step called by address (the kernel's mj_step) used to end the process
    (MuJoCo's default handler exits); through mj_guard it raises mujoco.FatalError with MuJoCo's message, as the
    Python path's mujoco.mj_step does, at the same frame; the process and later simulators carry on."""
    import mujoco
    monkeypatch.chdir(tmp_path)   # MuJoCo's handler logs the warnings to MUJOCO_LOG.TXT here
    raised = {}
    for compiled in (False, True):
        sim = _tiny_arena_sim(monkeypatch, compiled)
        assert (sim._kernel is not None) == compiled
        with pytest.raises(mujoco.FatalError) as err:
            for k in range(200):
                sim.step(None)
        raised[compiled] = (k, str(err.value))
    assert raised[True] == raised[False]
    assert raised[True][1].startswith("mj_stackAlloc: out of memory")
    monkeypatch.undo()   # the usual arena (and directory): the kernel runs on
    _assert_same(_fly(True, load_description(), n=10)[1], _fly(False, load_description(), n=10)[1])


def test_mj_guard_passes_warnings_on(monkeypatch, tmp_path):
    """Warnings inside a guarded call reach MuJoCo's handler as before (counted in mjData.warning, the call
    completes): only errors jump back."""
    import ctypes

    import mujoco

    from sim_bridge.mj_guard import guarded_call_address
    from sim_bridge.period_kernel import mj_addresses
    monkeypatch.chdir(tmp_path)
    bodies = "".join(f'<body pos="{0.05 * i} 0 {0.1 + 0.02 * i}"><freejoint/><geom type="box" size=".1 .1 .1"/>'
                     f'</body>' for i in range(8))
    m = mujoco.MjModel.from_xml_string(f'<mujoco><size memory="1M"/><worldbody><geom type="plane" size="5 5 .1"/>'
                                       f'{bodies}</worldbody></mujoco>')
    d = mujoco.MjData(m)
    d.qvel[0] = np.nan   # a bad state: MuJoCo warns (mjWARN_BADQVEL) and resets the data
    call = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_int64, ctypes.c_int64, ctypes.c_int64)(guarded_call_address())
    assert call(int(mj_addresses()[0]), m._address, d._address) == 0
    assert d.warning[mujoco.mjtWarning.mjWARN_BADQVEL].number == 1



@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2 ** 63 - 1), st.floats(1e-4, 0.1))
def test_the_kernels_generator_draws_numpys_stream(seed, scale):
    """`_generator` (a numpy Generator rebuilt in compiled code from its bit generator's addresses): the same
    numbers as numpy's own methods, in a mixed order (uniform, exponential, normals: the mocap stream's), and the
    stream advanced in place (numpy's next draw follows on)."""
    from sim_bridge.period_kernel import generator_addresses
    a, b = np.random.default_rng(seed), np.random.default_rng(seed)
    got = _mixed_draws(np.array(generator_addresses(a), dtype=np.int64), 50, scale)
    want = []
    for _ in range(50):
        want += [b.random(), b.exponential(scale), *b.standard_normal(6).tolist()]
    assert np.array_equal(got, np.array(want))
    assert a.standard_normal() == b.standard_normal()


_DRAWS: list = []


def _mixed_draws(addresses, n, scale):
    """n rounds of (uniform, exponential(scale), 6 normals) through `_generator` (compiled once per session)."""
    if not _DRAWS:
        from numba import njit

        from sim_bridge.period_kernel import _generator

        @njit
        def draws(ad, n, scale):
            rng = _generator(ad[0], ad[1], ad[2], ad[3])
            out = np.empty(8 * n)
            for k in range(n):
                out[8 * k], out[8 * k + 1] = rng.random(), rng.exponential(scale)
                for i in range(6):
                    out[8 * k + 2 + i] = rng.standard_normal()
            return out
        _DRAWS.append(draws)
    return _DRAWS[0](addresses, n, scale)


def test_mj_guard_returns_from_an_error_with_its_message(monkeypatch, tmp_path):
    """MuJoCo's own mju_error called through the guard (as MuJoCo calls it inside a step): the guarded call
    returns 1 with the message instead of MuJoCo's default handler ending the process, and the guard works again
    afterwards."""
    import ctypes

    from sim_bridge.mj_guard import _lib, guarded_call_address, last_error
    monkeypatch.chdir(tmp_path)
    call = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_int64, ctypes.c_int64, ctypes.c_int64)(guarded_call_address())
    mju_error = ctypes.cast(_lib().mju_error, ctypes.c_void_p).value
    for text in (b"first failure", b"second failure"):
        msg = ctypes.create_string_buffer(text)
        assert call(mju_error, ctypes.addressof(msg), 0) == 1
        assert last_error() == text.decode()


def test_an_imu_dropout_does_not_freeze_the_servo_states():
    """The servo bus capture runs at the IMU's instants; while the IMU is silent it must go on (it stopped, and a
    flight stack force-landing on mocap flew on servo states frozen at the dropout: a gimbal looked stuck). The
    commands wiggle the servos: their reported positions keep changing through a 0.3 s dropout, in the kernel as
    in the Python path, and equal to a flight without the dropout's servo reports."""
    desc = load_description()
    events = (SimEvent(0.1, "imu_dropout", (0.3,)),)
    sim_a, fa = _fly(True, desc, events=events, n=50)
    sim_b, fb = _fly(False, desc, events=events, n=50)
    _assert_same(fa, fb)
    silent = [f for f in fa if not f.imu]
    assert len(silent) >= 25
    positions = np.array([f.servo.position for f in silent])
    assert np.all(np.any(np.diff(positions, axis=0) != 0, axis=1)), "servo states frozen during the IMU dropout"
    _, fc = _fly(True, desc, n=50)      # the same flight, the IMU on throughout: the same servo reports
    for a, c in zip(fa, fc):
        assert np.array_equal(a.servo.position, c.servo.position) and np.array_equal(a.servo.velocity, c.servo.velocity)
