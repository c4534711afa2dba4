"""The bridge's fault events for the failsafe scenarios: battery_soc (a sagging pack) and imu_dropout (the IMU
stops), validated like every event (a bad one is refused with a message and changes nothing), and applied."""
import pytest

from params.robot_description import load_description
from sim_bridge.events import EVENT_BY_ID, EventError, parse_event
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
    # scheduled-only events: no MAVLink id, so a live command can never name them
    assert "battery_soc" not in EVENT_BY_ID.values() and "imu_dropout" not in EVENT_BY_ID.values()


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
