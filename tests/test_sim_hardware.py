"""Bridge unit conversions against the description's maps: ESC duty <-> thrust, servo counts, battery."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from params.robot_description import load_description
from sim_bridge.hardware import (
    BatteryModel,
    EscThrustMap,
    ServoScales,
    duty_to_thrust,
    nearest_reference,
    thrust_to_duty,
)

DESC = load_description()
ESC = DESC.esc
NEAREST = EscThrustMap(ESC, voltage_blend=False)


def oracle_duty(thrust_per_fan, voltage, blend=True):
    """The description's forward map written independently (jsk_dragon.md 2.4, YAML esc: comment): per
    reference F_e = (V_ref/V)^1.5 F, x = 0.1 F_e, pwm% = sum c_j x^j; the nearest reference's pwm%, blended
    (ESC_V_BLEND 1) linearly in V with that of the closest reference on V's other side, then duty = pwm%/100
    clamped."""
    def pwm(ref):
        x = 0.1 * (ref.voltage / voltage) ** 1.5 * np.asarray(thrust_per_fan, dtype=float)
        return np.polynomial.polynomial.polyval(x, ref.poly)
    ref = sorted(ESC.references, key=lambda r: (abs(r.voltage - voltage), ESC.references.index(r)))[0]
    side = [r for r in ESC.references if (r.voltage - ref.voltage) * (voltage - ref.voltage) > 0]
    p = pwm(ref)
    if blend and side:
        other = min(side, key=lambda r: abs(r.voltage - ref.voltage))
        w = abs(voltage - ref.voltage) / abs(other.voltage - ref.voltage)
        p = (1.0 - w) * p + w * pwm(other)
    return np.clip(p / 100.0, ESC.duty_min, ESC.duty_max)


@pytest.mark.parametrize("ref", ESC.references, ids=lambda r: f"{r.voltage}V")
def test_duty_thrust_duty_round_trip_at_each_reference(ref):
    duty = np.linspace(ESC.duty_min, ESC.duty_max, 81)
    thrust = duty_to_thrust(duty, ref.voltage, ESC)
    assert np.all(np.diff(thrust) > 0), "thrust must grow with duty"
    np.testing.assert_allclose(oracle_duty(thrust, ref.voltage), duty, atol=1e-10)
    # at the reference voltage the top of the range is the reference's max_thrust
    assert thrust[-1] == pytest.approx(ref.max_thrust, abs=0.05)


@settings(max_examples=200, deadline=None)
@given(voltage=st.floats(20.0, 26.2), thrust=st.floats(0.5, 14.0))
def test_thrust_duty_thrust_round_trip_any_voltage(voltage, thrust):
    duty = float(oracle_duty(thrust, voltage))
    if ESC.duty_min < duty < ESC.duty_max:  # inside the clamp the map is invertible
        assert float(duty_to_thrust(duty, voltage, ESC)) == pytest.approx(thrust, rel=1e-9, abs=1e-9)
        # and the firmware's nearest table alone (ESC_V_BLEND 0)
        duty0 = float(oracle_duty(thrust, voltage, blend=False))
        if ESC.duty_min < duty0 < ESC.duty_max:
            assert NEAREST.thrust([duty0], voltage)[0] == pytest.approx(thrust, rel=1e-9, abs=1e-9)
    np.testing.assert_allclose(thrust_to_duty(thrust, voltage, ESC), duty, atol=1e-12)


def test_voltage_compensation_direction():
    """Same duty on a sagging battery gives less thrust: F = F_e (V/V_ref)^1.5 within one reference (the nearest
    table alone); blended, the thrust still falls with the voltage."""
    ref = nearest_reference(ESC, 24.2)
    hi, lo = NEAREST.thrust([0.75], 24.4)[0], NEAREST.thrust([0.75], 24.0)[0]
    assert nearest_reference(ESC, 24.4) is ref and nearest_reference(ESC, 24.0) is ref
    assert float(hi / lo) == pytest.approx((24.4 / 24.0) ** 1.5, rel=1e-12)
    volts = np.linspace(21.0, 26.0, 501)
    assert np.all(np.diff([float(duty_to_thrust(0.75, v, ESC)) for v in volts]) > 0)


def test_stopped_and_saturated_fans():
    assert np.all(duty_to_thrust([0.0, 0.3, ESC.duty_idle], 25.0, ESC) == 0.0)
    top = duty_to_thrust(ESC.duty_max, 25.2, ESC)
    assert duty_to_thrust(1.0, 25.2, ESC) == top  # the ESC saturates at duty_max
    with pytest.raises(ValueError):
        duty_to_thrust(0.7, 0.0, ESC)


def test_servo_counts_round_trip_and_quantization():
    js, gs = DESC.joint_servo, DESC.gimbal_servo
    scales = ServoScales(np.array([js.count_scale, gs.count_scale]), np.array([js.count_zero, gs.count_zero], float),
                         np.array([js.torque_scale, gs.torque_scale]))
    counts = np.array([[c, c] for c in range(0, 4096, 7)])
    for row in counts:
        np.testing.assert_array_equal(scales.to_counts(scales.to_angle(row)), row)
    angles = np.random.default_rng(1).uniform(-3.0, 3.0, (500, 2))
    for a in angles:
        err = scales.to_angle(scales.to_counts(a)) - a
        assert np.all(np.abs(err) <= 0.5 * scales.scale + 1e-12)
    # pi/2 on a joint is 2047 + 2048 counts (0.00076699 rad/count)
    assert scales.to_counts([np.pi / 2, 0.0])[0] == 4095
    np.testing.assert_array_equal(scales.to_load([0.0106 * 100, -0.0106 * 3]), [100, -3])


def test_battery_sags_with_load_and_discharges():
    b = BatteryModel(DESC.battery, soc=1.0)
    bs = DESC.battery
    assert b.voltage == pytest.approx(bs.cells * bs.cell_full_v)
    fans = np.full(8, 9.3)
    b.update(fans, 1.0)
    expected_i = bs.current_per_thrust * 8 * 9.3 ** 1.5
    assert b.current == pytest.approx(expected_i)
    assert b.voltage == pytest.approx(b.open_circuit_voltage - bs.internal_resistance * expected_i)
    assert b.soc == pytest.approx(1.0 - expected_i / (3600 * bs.capacity_ah))
    with pytest.raises(ValueError):
        BatteryModel(DESC.battery, soc=1.5)
