"""ESC map against hand-evaluated polynomials and voltage factors (reference/jsk_dragon.md section 2.4)."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from hal.esc import EscDriver, blend_references, nearest_reference
from params.robot_description import load_description

DESC = load_description()


@pytest.fixture(scope="module")
def esc():
    return EscDriver(DESC)


def test_sizes(esc):
    assert esc.n_modules == 4 and esc.fans_per_module == 2 and esc.n_fans == 8


def test_reference_hover_example_by_hand(esc):
    # ref1 (25.2 V, v = 1): module thrust 17.12 N -> 8.56 N per fan, x = 0.856 (the lab's example: duty ~ 0.74)
    x = 0.856
    pwm = 51.9765 + 32.1770 * x - 16.6202 * x ** 2 + 13.6194 * x ** 3 - 3.4723 * x ** 4
    duty = esc.duty_from_thrust([17.12] * 4, 25.2, armed=True, on_ground=False)
    assert duty.shape == (8,)
    assert np.allclose(duty, pwm / 100.0, atol=1e-12)
    assert duty[0] == pytest.approx(0.74020, abs=1e-4)


def _ref_duty(k, lam, volts):
    """Reference k's duty before the clamp for module thrusts lam at `volts`, by hand: (V_k / V)^1.5, x = 0.1 F_e
    (within the table's max_thrust here), the quartic."""
    r = DESC.esc.references[k]
    x = 0.1 * (r.voltage / volts) ** 1.5 * np.asarray(lam) / 2.0
    c = r.poly
    return (c[0] + c[1] * x + c[2] * x ** 2 + c[3] * x ** 3 + c[4] * x ** 4) / 100.0


def test_voltage_compensation_uses_nearest_reference():
    # ESC_V_BLEND 0, the firmware: 24.0 V -> the nearest reference 24.2 V (ref2), factor (24.2 / 24.0)^1.5
    esc = EscDriver(DESC, voltage_blend=False)
    v = (24.2 / 24.0) ** 1.5
    lam = np.array([10.0, 12.0, 14.0, 16.0])
    x = 0.1 * v * lam / 2.0
    c = [51.9765, 32.7766, -17.2454, 14.3950, -3.7384]
    pwm = c[0] + c[1] * x + c[2] * x ** 2 + c[3] * x ** 3 + c[4] * x ** 4
    duty = esc.duty_from_thrust(lam, 24.0, armed=True, on_ground=False)
    assert np.allclose(duty, np.repeat(np.clip(pwm / 100.0, 0.55, 0.95), 2), atol=1e-12)
    # both fans of a module get the same duty, modules in link order
    assert np.all(duty[0::2] == duty[1::2]) and np.all(np.diff(duty[0::2]) > 0)


def test_voltage_blend_by_hand(esc):
    # ESC_V_BLEND 1 (default): 24.0 V lies between 24.2 V (ref2, nearest) and 23.2 V (ref3): w = 0.2 / 1.0
    assert blend_references(DESC.esc, 24.0) == (1, 2, pytest.approx(0.2))
    lam = np.array([10.0, 12.0, 14.0, 16.0])
    want = _ref_duty(1, lam, 24.0) + 0.2 * (_ref_duty(2, lam, 24.0) - _ref_duty(1, lam, 24.0))
    assert np.all((want > 0.55) & (want < 0.95))
    assert np.allclose(esc.duty_from_thrust(lam, 24.0, True, False), np.repeat(want, 2), atol=1e-12)
    # the blend's end points: at a reference voltage, and beyond the end ones, that reference alone
    assert blend_references(DESC.esc, 24.2) == (1, 1, 0.0)
    assert blend_references(DESC.esc, 26.0) == (0, 0, 0.0) and blend_references(DESC.esc, 21.0) == (3, 3, 0.0)
    # just above 24.2 V the other reference is 25.2 V
    i, j, w = blend_references(DESC.esc, 24.3)
    assert (i, j) == (1, 0) and w == pytest.approx(0.1)


@pytest.mark.parametrize("midpoint", [24.7, 23.7, 22.7])
def test_no_duty_step_where_the_nearest_reference_changes(esc, midpoint):
    """The firmware's nearest table jumps at the midpoint of two reference voltages (~2 % of the thrust at 24.7
    V); the blend is continuous there: the duty just below and just above differ by the map's slope only."""
    lam = [16.0, 18.0, 20.0, 22.0]
    below = esc.duty_from_thrust(lam, midpoint - 1e-7, True, False)
    above = esc.duty_from_thrust(lam, midpoint + 1e-7, True, False)
    assert np.max(np.abs(above - below)) < 1e-7
    firmware = EscDriver(DESC, voltage_blend=False)
    jump = firmware.duty_from_thrust(lam, midpoint + 1e-7, True, False) - \
        firmware.duty_from_thrust(lam, midpoint - 1e-7, True, False)
    assert np.max(np.abs(jump)) > 1e-3      # what the blend removes


@settings(deadline=None)
@given(st.floats(20.0, 26.0), st.lists(st.floats(0.0, 28.0), min_size=4, max_size=4))
def test_blend_is_the_nearest_table_at_reference_voltages_and_between_the_two(v, lam):
    """At a reference voltage the blended duty is the firmware's, bit for bit; elsewhere it lies between the two
    references' clamped duties (a convex blend, then the clamp)."""
    blended, firmware = EscDriver(DESC), EscDriver(DESC, voltage_blend=False)
    for r in DESC.esc.references:
        assert np.array_equal(blended.duty_from_thrust(lam, r.voltage, True, False),
                              firmware.duty_from_thrust(lam, r.voltage, True, False))
    i, j, w = blend_references(DESC.esc, v)
    d = blended.duty_from_thrust(lam, v, True, False)[0::2]
    a, b = np.clip(_ref_duty(i, lam, v), 0.55, 0.95), np.clip(_ref_duty(j, lam, v), 0.55, 0.95)
    assert np.all(d >= np.minimum(a, b) - 1e-12) and np.all(d <= np.maximum(a, b) + 1e-12)
    assert 0.0 <= w <= 0.5


def test_nearest_reference_choice():
    assert [nearest_reference(DESC.esc, v) for v in (26.0, 25.0, 24.5, 23.9, 22.9, 22.5, 18.0)] == [0, 0, 1, 1, 2, 3, 3]


def test_lower_voltage_needs_more_duty(esc):
    # same reference (22.2 V), lower voltage -> larger factor -> larger duty
    hi = esc.duty_from_thrust([12.0] * 4, 22.4, True, False)
    lo = esc.duty_from_thrust([12.0] * 4, 21.8, True, False)
    assert np.all(lo > hi)


def test_clamping(esc):
    duty = esc.duty_from_thrust([0.0, -3.0, 60.0, 1e4], 25.2, True, False)
    # zero and negative thrust: pwm = c0 = 51.98 % < duty_min -> duty_min; beyond the fit -> duty_max
    assert np.allclose(duty, [0.55, 0.55, 0.55, 0.55, 0.95, 0.95, 0.95, 0.95])


def test_full_thrust_of_the_fit_reaches_duty_max(esc):
    # ref1 max_thrust 16.4 N per fan: x = 1.64, pwm = 95.0 % (the fit ends at duty_max)
    x = 1.64
    pwm = 51.9765 + 32.1770 * x - 16.6202 * x ** 2 + 13.6194 * x ** 3 - 3.4723 * x ** 4
    assert pwm == pytest.approx(95.0, abs=0.05)
    assert np.allclose(esc.duty_from_thrust([2 * 16.4] * 4, 25.2, True, False), min(pwm / 100, 0.95))
    # thrust above the fit is not mapped through the polynomial (which turns down beyond it)
    x = 3.0
    assert 51.9765 + 32.1770 * x - 16.6202 * x ** 2 + 13.6194 * x ** 3 - 3.4723 * x ** 4 < 90.0
    assert np.all(esc.duty_from_thrust([60.0] * 4, 25.2, True, False) == 0.95)


def test_idle_and_disarmed_rules(esc):
    assert np.all(esc.duty_from_thrust([20.0] * 4, 24.0, armed=True, on_ground=True) == 0.50)
    assert np.all(esc.duty_from_thrust([20.0] * 4, 24.0, armed=False, on_ground=False) == 0.0)
    assert np.all(esc.duty_from_thrust([20.0] * 4, 24.0, armed=False, on_ground=True) == 0.0)


def test_unknown_voltage_uses_first_reference_uncompensated(esc):
    assert np.array_equal(esc.duty_from_thrust([15.0] * 4, None, True, False),
                          esc.duty_from_thrust([15.0] * 4, 25.2, True, False))


def test_max_module_thrust(esc):
    assert esc.max_module_thrust(25.2) == pytest.approx(2 * 16.4)
    assert esc.max_module_thrust(22.0) == pytest.approx(2 * 15.5 / (22.2 / 22.0) ** 1.5)


@pytest.mark.parametrize("thrust,voltage", [([1.0] * 3, 24.0), ([1.0, 2.0, np.nan, 1.0], 24.0),
                                            ([1.0] * 4, float("nan")), ([1.0] * 4, -1.0), ([1.0] * 4, 0.0),
                                            ([1.0] * 4, "24")])
def test_bad_input_is_a_clear_error(esc, thrust, voltage):
    with pytest.raises(ValueError, match="EscDriver"):
        esc.duty_from_thrust(thrust, voltage, True, False)


@settings(deadline=None)  # wall-clock deadlines flake on a loaded machine
@given(st.lists(st.floats(0.0, 40.0), min_size=4, max_size=4), st.floats(20.0, 26.0))
def test_duty_in_range_and_monotone_in_thrust(lam, v):
    esc = EscDriver(DESC)
    d = esc.duty_from_thrust(lam, v, True, False)
    assert np.all((d >= 0.55) & (d <= 0.95))
    d2 = esc.duty_from_thrust(np.asarray(lam) + 0.5, v, True, False)
    assert np.all(d2 >= d - 1e-12)  # the map is monotone over the flight envelope


@settings(deadline=None)
@given(st.lists(st.tuples(st.lists(st.floats(-5.0, 60.0), min_size=4, max_size=4),
                          st.one_of(st.none(), st.sampled_from([24.0, 22.4]), st.floats(18.0, 27.0)),
                          st.booleans(), st.booleans()), min_size=1, max_size=6))
def test_duty_is_bit_identical_to_the_numpy_reference(calls):
    """The plain-float driver against the numpy formula (duty_from_fan_thrust on the repeated, voltage-scaled
    module thrusts, of the two references blended around the voltage), one driver over a sequence of calls (its
    cached voltage blend must follow the voltage)."""
    from hal.esc import duty_from_fan_thrust, voltage_factor
    esc = EscDriver(DESC)
    for lam, v, armed, on_ground in calls:
        d = esc.duty_from_thrust(np.array(lam), v, armed, on_ground)
        if not armed:
            ref = np.zeros(8)
        elif on_ground:
            ref = np.full(8, DESC.esc.duty_idle)
        else:
            i, j, w = (0, 0, 0.0) if v is None else blend_references(DESC.esc, v)

            def table(k):      # unclamped: the driver clamps after the blend
                r = DESC.esc.references[k]
                f = 1.0 if v is None else voltage_factor(r.voltage, v)
                fan = np.repeat(np.asarray(lam) * (f / 2), 2)
                return duty_from_fan_thrust(fan, r.poly, r.max_thrust, -np.inf, np.inf)
            ref = table(i)
            if w:
                ref = ref + w * (table(j) - ref)
            ref = np.clip(ref, DESC.esc.duty_min, DESC.esc.duty_max)
        assert d.dtype == np.float64 and np.array_equal(d, ref)
