"""The bridge's per-frame actuator models against independent references over random inputs: the ESC inversion
(duty -> thrust) against a vectorised numpy version of the same table + Newton algorithm (bit for bit), and the
servos' delayed, speed-limited trajectory against a plain step-by-step simulation of every servo."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from params.robot_description import load_description
from sim_bridge.hardware import EscThrustMap, duty_to_thrust, thrust_to_duty
from sim_bridge.servos import ServoTrajectory

ESC = load_description().esc


def reference_thrust(duty, voltage):
    """duty -> thrust in numpy, vectorised: nearest reference (ties -> first), duty clamped to duty_max, a
    4097-point table of pwm%(x) on [0, 0.12 max_thrust], linear interpolation, two Newton steps; 0 N at or below
    idle or below the polynomial's zero-thrust value; thrust = 10 (V/V_ref)^1.5 x."""
    ref = min(ESC.references, key=lambda r: abs(r.voltage - voltage))
    poly = np.asarray(ref.poly, dtype=float)

    def pwm(x, c):  # Horner from the highest coefficient, starting from 0 (the same rounding order)
        acc = np.zeros_like(x)
        for cj in c[::-1]:
            acc = acc * x + cj
        return acc

    x_tab = np.linspace(0.0, 0.12 * ref.max_thrust, 4097)
    p_tab = pwm(x_tab, poly)
    d = np.asarray(duty, dtype=float)
    target = 100.0 * np.minimum(d, ESC.duty_max)
    k = np.clip(np.searchsorted(p_tab, target, side="right") - 1, 0, len(p_tab) - 2)
    x = x_tab[k] + (x_tab[k + 1] - x_tab[k]) * (target - p_tab[k]) / (p_tab[k + 1] - p_tab[k])
    dpoly = poly[1:] * np.arange(1, len(poly))
    for _ in range(2):
        x = x - (pwm(x, poly) - target) / pwm(x, dpoly)
    thrust = 10.0 * (voltage / ref.voltage) ** 1.5 * np.maximum(x, 0.0)
    return np.where((d <= ESC.duty_idle) | (target <= poly[0]), 0.0, thrust)


def _horner(x, c):  # from the highest coefficient, starting from 0 (the same rounding order)
    acc = np.zeros_like(x)
    for cj in c[::-1]:
        acc = acc * x + cj
    return acc


def reference_blended_thrust(duty, voltage):
    """The inverse of the driver's blended duty (ESC_V_BLEND 1), vectorised: the nearest reference i and the closest
    one j on the voltage's other side, w = |V - V_i| / |V_j - V_i|; each table's own inverse (reference_thrust at
    its voltage) scaled to V, blended as the guess, then three Newton steps on (1 - w) p_i(0.1 v_i F) + w p_j(0.1 v_j
    F) = 100 duty, v_k = (V_k / V)^1.5; 0 N at or below idle or below the blended zero-thrust value."""
    refs = ESC.references
    i = min(range(len(refs)), key=lambda k: abs(refs[k].voltage - voltage))
    vi = refs[i].voltage
    side = [k for k in range(len(refs)) if (refs[k].voltage - vi) * (voltage - vi) > 0]
    if not side:
        return reference_thrust(duty, voltage)
    j = min(side, key=lambda k: abs(refs[k].voltage - vi))
    w = abs(voltage - vi) / abs(refs[j].voltage - vi)
    si, sj = (voltage / vi) ** 1.5, (voltage / refs[j].voltage) ** 1.5
    ci, cj = np.asarray(refs[i].poly, dtype=float), np.asarray(refs[j].poly, dtype=float)
    di, dj = ci[1:] * np.arange(1, len(ci)), cj[1:] * np.arange(1, len(cj))
    d = np.asarray(duty, dtype=float)
    target = 100.0 * np.minimum(d, ESC.duty_max)
    fi, fj = reference_thrust(d, vi) * si, reference_thrust(d, refs[j].voltage) * sj
    f = fi + w * (fj - fi)
    ki, kj = 0.1 / si, 0.1 / sj
    for _ in range(3):
        hi, hj = _horner(ki * f, ci), _horner(kj * f, cj)
        gi, gj = _horner(ki * f, di), _horner(kj * f, dj)
        f = f - (hi + w * (hj - hi) - target) / (ki * gi + w * (kj * gj - ki * gi))
    c0 = ci[0] + w * (cj[0] - ci[0])
    return np.where((d <= ESC.duty_idle) | (target <= c0), 0.0, np.maximum(f, 0.0))


@pytest.mark.parametrize("seed", range(5))
def test_esc_inversion_matches_the_vectorised_reference_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    nearest, blended = EscThrustMap(ESC, voltage_blend=False), EscThrustMap(ESC)
    for _ in range(50):
        duty = rng.uniform(0.4, 1.0, 8)
        duty[1::2] = np.where(rng.random(4) < 0.7, duty[::2], duty[1::2])  # pairs of equal duties, as flown
        duty[rng.random(8) < 0.1] = ESC.duty_idle
        voltage = float(rng.uniform(20.0, 26.5))
        expected = reference_thrust(duty, voltage)
        assert nearest.thrust(duty.tolist(), voltage) == expected.tolist()
        expected = reference_blended_thrust(duty, voltage)
        assert blended.thrust(duty.tolist(), voltage) == expected.tolist()
        assert np.array_equal(duty_to_thrust(duty, voltage, ESC), expected)


@settings(max_examples=100, deadline=None)
@given(st.floats(21.0, 26.0), st.lists(st.floats(3.0, 15.0), min_size=1, max_size=8))
def test_the_blended_inverse_round_trips_the_driver(voltage, fan_thrust):
    """duty_to_thrust inverts the driver's blended duty (thrust_to_duty) wherever the duty is inside its clamp."""
    duty = thrust_to_duty(np.array(fan_thrust), voltage, ESC)
    back = duty_to_thrust(duty, voltage, ESC)
    inside = (duty > ESC.duty_min) & (duty < ESC.duty_max)
    assert np.allclose(back[inside], np.array(fan_thrust)[inside], rtol=1e-12, atol=1e-12)


def reference_servo_period(history, delay, speed, dt, n_sub, t0, setpoint, enabled, angles):
    """One period stepped physics step by physics step: each servo moves toward the newest target received
    at least its delay ago, by at most speed*dt per step; a limp servo's setpoint is its measured angle."""
    sp = np.where(enabled, setpoint, angles)
    rows = []
    for j in range(n_sub):
        t = t0 + j * dt
        eff = np.array([[v for (tr, v) in history if tr <= t - delay[i] + 1e-9][-1][i] for i in range(len(sp))])
        sp = sp + np.clip(eff - sp, -speed * dt, speed * dt)
        rows.append(sp)
    return np.array(rows), np.where(enabled, rows[-1], angles)


@pytest.mark.parametrize("seed", range(6))
def test_servo_trajectory_matches_a_step_by_step_reference(seed):
    rng = np.random.default_rng(100 + seed)
    n, dt, n_sub = 9, 0.001, int(rng.choice([4, 5, 10]))
    delay = rng.choice([0.0, 0.01, 0.0035, 0.007], n)  # mid-period deliveries included
    speed = rng.uniform(0.3, 15.0, n)
    start = rng.uniform(-1, 1, n)
    servos = ServoTrajectory(delay, speed, dt, n_sub)
    servos.reset(start)
    history, sp_ref = [(-math.inf, start.copy())], start.copy()
    out = np.empty((n_sub, n))
    target = start.copy()
    for k in range(120):
        t0 = k * n_sub * dt
        if rng.random() < 0.6:  # a new target for some servos (else the last one again)
            target = np.where(rng.random(n) < 0.5, rng.uniform(-1, 1, n), target)
        if not np.array_equal(target, history[-1][1]):
            history.append((t0, target.copy()))
        enabled = rng.random(n) < 0.9
        angles = rng.uniform(-1, 1, n)
        servos.receive(t0, target.copy())
        servos.setpoints(t0, None if enabled.all() else enabled, None if enabled.all() else angles, out)
        rows, sp_ref = reference_servo_period(history, delay, speed, dt, n_sub, t0, sp_ref, enabled, angles)
        np.testing.assert_allclose(out, rows, rtol=0, atol=1e-12)
        np.testing.assert_allclose(servos.setpoint, sp_ref, rtol=0, atol=1e-12)
        assert len(servos.times) <= 2 + math.ceil((delay.max() + n_sub * dt) / (n_sub * dt))  # history trimmed


def test_servo_reports_and_targets_match_the_scales():
    """The simulator's servo conversions (vectorised for speed) against ServoScales' own: reported positions,
    loads and error codes from the physics state, and received targets clipped to the joint range."""
    from sim_bridge.events import SimEvent
    from sim_bridge.simulator import SimConfig, Simulator
    sim = Simulator(load_description(), "empty", SimConfig(), seed=1, events=(SimEvent(0.05, "servo_stuck", (3,)),))
    rng = np.random.default_rng(7)
    b, sc = sim.backend, sim.scales
    for _ in range(40):
        q = b.servo_angles() + rng.normal(0, 0.3, sim.n_servos)  # some beyond the joint range
        cmd = sim.command_from_physical(rng.uniform(0.0, 0.6, sim.n_fans), q, torque_enable=0x3FFF)
        f = sim.step(cmd)
        assert np.array_equal(f.servo.position, sc.to_counts(b.servo_angles()))
        assert np.array_equal(f.servo.load, sc.to_load(b.servo_torques()))
        assert f.servo.position.dtype == f.servo.load.dtype == np.int16
        assert np.array_equal(f.servo.velocity, b.servo_velocities())
        overload = np.abs(b.servo_torques()) >= 0.999 * sim.max_torque
        assert np.array_equal(f.servo.error, np.where(sim.stuck, 1, np.where(overload, 2, 0)))
        target = np.clip(sc.to_angle(cmd.servo_target), b.servo_range[:, 0], b.servo_range[:, 1])
        assert np.array_equal(np.where(sim.stuck, sim.stuck_angle, target), sim.servos.targets[-1])
    assert sim.stuck[3] and 1 in f.servo.error


@pytest.mark.parametrize("kernel", [True, False])
def test_a_realistic_stuck_servo_shows_only_in_its_position(kernel):
    """The stuck flag (error 1) is the ideal world's: a Dynamixel's status has no such bit, so in a profile's world
    a frozen servo reports its frozen position and an overload only at the torque limit, through the period kernel
    and through the Python path alike (the HIL bridge, which reports through the servo's control table, agrees)."""
    from sim_bridge.events import SimEvent
    from sim_bridge.profiles import load_profile
    from sim_bridge.simulator import SimConfig, Simulator
    sim = Simulator(load_description(), "empty", SimConfig(profile=load_profile("realistic")), seed=1,
                    events=(SimEvent(0.05, "servo_stuck", (0,)),), compiled=kernel)
    assert not sim.reports_stuck
    b = sim.backend
    q = b.servo_angles()
    for k in range(60):
        q[0] = -0.01 * k                                   # joint 1 commanded away from where it froze
        f = sim.step(sim.command_from_physical(np.full(sim.n_fans, 0.3), q))
        assert 1 not in f.servo.error.tolist()
        overload = np.abs(b.servo_torques()) >= 0.999 * sim.max_torque
        assert np.array_equal(f.servo.error != 0, overload)
    assert sim.stuck[0]
    assert abs(sim.scales.to_angle(f.servo.position)[0] - sim.stuck_angle[0]) < 0.01   # it stayed where it froze
    assert abs(q[0] - sim.stuck_angle[0]) > 0.5
