"""The observer's model of the thrust the fans produce for the ESC driver's duty (flightstack.grasp.esc_model),
against the simulator's ESC curve (sim_bridge.realism.EscCurve: bench tables inverted by table lookup and Newton,
interpolated in voltage), an independent implementation of the same reading of the description's bench tables."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from flightstack.grasp.esc_model import produced_module_thrust, table_fan_thrust
from hal.esc import EscDriver
from params.robot_description import load_description
from sim_bridge.hardware import thrust_map
from sim_bridge.realism import EscCurve

DESC = load_description(None)
ESC = DESC.esc
FANS = DESC.links[0].gimbal.fans.count
DRIVERS = {True: EscDriver(DESC), False: EscDriver(DESC, voltage_blend=False)}   # ESC_V_BLEND 1 / 0
CURVE = EscCurve(thrust_map(ESC), np.ones(DESC.n_rotors * FANS), interpolate=True)


def _simulated(thrust, voltage, blend=True):
    duty = DRIVERS[blend].duty_from_thrust(np.asarray(thrust, float), voltage, armed=True, on_ground=False)
    return np.asarray(CURVE.thrust(list(duty), voltage)).reshape(-1, FANS).sum(axis=1)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(4.0, 29.0), min_size=DESC.n_rotors, max_size=DESC.n_rotors), st.floats(21.0, 26.0),
       st.booleans())
def test_produced_thrust_equals_the_simulators_esc_curve(thrust, voltage, blend):
    assert np.allclose(produced_module_thrust(ESC, FANS, thrust, voltage, blend), _simulated(thrust, voltage, blend),
                       atol=1e-9)


@pytest.mark.parametrize("blend", [True, False])
def test_exact_at_the_reference_voltages(blend):
    lam = np.array([19.0, 21.4, 18.2, 25.0])
    for ref in ESC.references:          # the nearest table is the fan's own: the command is what it gets
        assert np.allclose(produced_module_thrust(ESC, FANS, lam, ref.voltage, blend), lam, rtol=1e-12)


def test_the_firmwares_sawtooth_and_the_blend_without_it():
    lam = np.array([19.0, 21.4, 18.2, 25.0])
    # the firmware's nearest table (ESC_V_BLEND 0): between two tables its scaled curve is off by ~2 %, of
    # opposite sign across the midpoint
    above = produced_module_thrust(ESC, FANS, lam, 23.71, False) / lam
    below = produced_module_thrust(ESC, FANS, lam, 23.69, False) / lam
    assert np.all(above > 1.015) and np.all(below < 0.985)
    # the blended duty: the fans give the command within 0.01 % at every voltage between the tables
    worst = max(np.max(np.abs(produced_module_thrust(ESC, FANS, lam, v) / lam - 1.0))
                for v in np.linspace(22.2, 25.2, 301))
    assert worst < 1e-4


def test_unknown_voltage_and_saturation():
    lam = np.array([19.0, 21.4, 18.2, 25.0])
    assert np.array_equal(produced_module_thrust(ESC, FANS, lam, None), lam)
    assert np.array_equal(produced_module_thrust(ESC, FANS, lam, float("nan")), lam)
    # beyond the driver's duty_max the fans give the table's thrust at duty_max, whatever is asked
    big = produced_module_thrust(ESC, FANS, [80.0, 90.0, 0.0, 25.0], 24.2)
    assert big[0] == pytest.approx(big[1]) and big[0] < 2 * ESC.references[1].max_thrust
    assert big[2] == pytest.approx(FANS * table_fan_thrust(ESC.references[1], ESC.duty_min))


def test_table_inversion_round_trips():
    for ref in ESC.references:
        for f in (0.5, 5.0, 9.5, ref.max_thrust - 0.1):
            x = 0.1 * f
            duty = 0.01 * sum(c * x ** j for j, c in enumerate(ref.poly))
            assert table_fan_thrust(ref, duty) == pytest.approx(f, abs=1e-9)
