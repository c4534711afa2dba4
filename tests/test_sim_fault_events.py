"""The bridge's fault events for the failsafe scenarios: battery_soc (a sagging pack) and imu_dropout (the IMU
stops), validated like every event (a bad one is refused with a message and changes nothing), and applied."""
import pytest

from params.robot_description import load_description
from sim_bridge.events import EVENT_BY_ID, EventError, event_from_command, parse_event
from sim_bridge.simulator import SimConfig, Simulator

DESC = load_description()


def _parse(text):
    return parse_event(text, DESC.n_rotors, 12, "empty")


def test_fault_events_are_validated():
    assert _parse("2:battery_soc:0.25").args == (0.25,)
    assert _parse("2:imu_dropout:1.5").args == (1.5,)
    for bad in ("2:battery_soc:1.5", "2:battery_soc:-0.1", "2:imu_dropout:0", "2:imu_dropout:-1", "2:battery_soc"):
        with pytest.raises(EventError):
            _parse(bad)
    # live too (the scenario driver places the fault scenarios' events at a simulation time), validated alike
    assert {"battery_soc", "imu_dropout"} <= set(EVENT_BY_ID.values())
    by_name = {name: k for k, name in EVENT_BY_ID.items()}
    assert event_from_command(by_name["battery_soc"], 0.25, 0, DESC.n_rotors, 12, "empty", 2.0).args == (0.25,)
    for name, arg in (("battery_soc", 1.5), ("imu_dropout", 0.0)):
        with pytest.raises(EventError):
            event_from_command(by_name[name], arg, 0, DESC.n_rotors, 12, "empty", 2.0)


def test_battery_soc_and_imu_dropout_act_on_the_frames():
    sim = Simulator(DESC, "empty", SimConfig(), seed=0,
                    events=(_parse("0.05:battery_soc:0.1"), _parse("0.1:imu_dropout:0.2")))
    imu_counts = []
    for _ in range(40):                        # 0.4 s at 100 Hz
        f = sim.step()
        imu_counts.append((round(f.time_s, 3), len(f.imu)))
    assert sim.battery.soc == pytest.approx(0.1, abs=1e-3)
    spec = DESC.battery
    assert sim.battery.open_circuit_voltage == pytest.approx(spec.cells * (spec.cell_empty_v + 0.1 * (
        spec.cell_full_v - spec.cell_empty_v)), abs=0.01)
    gap = [t for t, n in imu_counts if 0.11 <= t <= 0.3]
    assert gap and all(n == 0 for t, n in imu_counts if 0.11 <= t <= 0.3)
    assert all(n > 0 for t, n in imu_counts if t >= 0.32 or t <= 0.1)


def _frames(sim, n):
    return [(f.time_s, len(f.imu), round(sim.battery.soc, 9)) for f in (sim.step() for _ in range(n))]


def test_an_event_queued_for_a_time_is_applied_as_one_scheduled_at_the_start():
    """Simulator.queue_event(..., at=T): the same frames as the event given to the simulator when it was built;
    a time already past, or not a number, is refused and changes nothing."""
    built = Simulator(DESC, "empty", SimConfig(), seed=3,
                      events=(_parse("0.15:imu_dropout:0.1"), _parse("0.2:battery_soc:0.3")))
    live = Simulator(DESC, "empty", SimConfig(), seed=3)
    head = _frames(live, 5)
    live.queue_event("battery_soc", (0.3,), at=0.2)     # queued out of time order: applied in it
    live.queue_event("imu_dropout", (0.1,), at=0.15)
    assert head + _frames(live, 35) == _frames(built, 40)
    for at in (0.3, float("nan")):                      # now t = 0.4
        with pytest.raises(EventError, match="past"):
            live.queue_event("battery_soc", (0.5,), at=at)
    assert live.battery.soc == built.battery.soc and live._due == []
