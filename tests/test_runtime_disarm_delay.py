"""DISARM_DELAY: armed on the ground without a takeoff, the vehicle disarms itself (PX4 COM_DISARM_PRFLT,
ArduPilot DISARM_DELAY: 10 s), says so, and counts from the last arming; 0 keeps it armed."""
import pytest

from flightstack.link.modes import FlightMode
from flightstack.link.statustext import SEVERITY_WARNING
from flightstack.parameters import ParameterRegistry

from .test_runtime_commander import DT, Plant


def armed_plant(delay=None) -> Plant:
    reg = ParameterRegistry()
    if delay is not None:
        reg.set("DISARM_DELAY", delay)
    p = Plant(reg)
    p.tick(5)
    assert p.c.arm(False).ok
    return p


@pytest.mark.parametrize("delay", [None, 3.0])
def test_an_armed_vehicle_left_on_the_ground_disarms_after_the_delay(delay):
    p = armed_plant(delay)
    limit = 10.0 if delay is None else delay
    armed_at = p.t
    p.tick(int(round(limit / DT)) - 2)
    assert p.c.mode == FlightMode.IDLE and p.c.armed
    assert p.run_until(lambda: not p.c.armed, 3 * DT)
    assert p.c.mode == FlightMode.DISARMED
    assert p.t - armed_at == pytest.approx(limit, abs=2 * DT)
    assert p.texts[-1] == (SEVERITY_WARNING, f"Disarmed: no takeoff within {limit:g} s of arming (DISARM_DELAY)")
    # disarmed as a disarm command would: it arms again and the delay counts from the new arming
    p.tick()
    assert p.c.arm(False).ok
    p.tick(int(round(limit / DT)) - 2)
    assert p.c.armed


def test_a_takeoff_before_the_delay_is_never_cut_and_zero_keeps_it_armed():
    p = armed_plant()
    p.tick(int(round(9.5 / DT)))
    assert p.c.takeoff(1.0).ok
    assert p.run_until(lambda: p.c.mode == FlightMode.HOVER, 20.0)
    p.tick(200)
    assert p.c.mode == FlightMode.HOVER and p.c.armed
    q = armed_plant(0.0)
    q.tick(int(round(30.0 / DT)))
    assert q.c.mode == FlightMode.IDLE and q.c.armed
    assert not any("DISARM_DELAY" in text for _, text in q.texts)


def test_a_disarm_and_re_arm_restarts_the_count():
    p = armed_plant()
    p.tick(int(round(6.0 / DT)))
    assert p.c.disarm(False).ok
    p.tick()
    assert p.c.arm(False).ok
    p.tick(int(round(9.0 / DT)))      # 15 s after the first arming, 9 s after the second
    assert p.c.armed and p.c.mode == FlightMode.IDLE
