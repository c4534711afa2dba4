"""ESC_V_BLEND reaches every copy of the ESC map: the HAL's driver (set by the vehicle at start), the observer's
model of the produced thrust, and the ideal world's inverse of the driver (the in-process SITL's simulator)."""
import pytest
from hypothesis import given, settings, strategies as st

from flightstack.parameters import ParameterRegistry
from params.robot_description import load_description
from tools.sitl.inprocess import InProcessSitl


@pytest.mark.parametrize("blend", [1, 0])
def test_the_setting_reaches_the_driver_the_observer_and_the_ideal_world(blend):
    reg = ParameterRegistry()
    reg.set("ESC_V_BLEND", blend)
    s = InProcessSitl(load_description(), reg, warm_up=False)
    try:
        assert s.transport.esc.voltage_blend is bool(blend)
        assert s.vehicle.grasp._esc_model.voltage_blend is bool(blend)
        assert s.sim.thrust_map.voltage_blend is bool(blend)
        # the driver's duty at 24.0 V is the blend of the 24.2 V and 23.2 V tables, or the 24.2 V table alone
        i, _, j, _, w = s.transport.esc.blend_for(24.0)
        assert (i, j) == ((1, 2) if blend else (1, 1)) and w == (pytest.approx(0.2) if blend else 0.0)
    finally:
        s.close()


@settings(deadline=None)
@given(st.floats(15.0, 30.0))
def test_the_simulators_copy_of_the_table_choice_is_the_drivers(voltage):
    """The bridge's own code (sim_bridge.hardware.blend_indices, compiled in the period kernel) chooses the tables
    and weight of the flight stack's driver (hal.esc.blend_references), on and off, at reference voltages too."""
    from hal.esc import driver_references
    from sim_bridge.hardware import blend_indices
    esc = load_description().esc
    volts = tuple(r.voltage for r in esc.references)
    for v in (voltage, *volts):
        for blend in (True, False):
            assert blend_indices(volts, v, blend) == driver_references(esc, v, blend)
