"""Fault scenarios in lockstep SITL (tools/sitl/fault_scenarios.py): the fault is injected by the bridge at an exact
simulation time (FAULT_T, or 2 s after a slower takeoff has completed) and the vehicle's failsafe must announce it,
act, and end disarmed on the ground without a fly-away. A few short flights (the others run with `dragon sitl
--scenario fs-...`; docs/failsafes.md has their measured figures): 50 % thrust loss of one module in hover, a
takeoff with rotors too weak to climb, a gimbal servo stuck during a transform, and the bridge killed in flight
(the flight stack must say so and exit non-zero)."""
import pytest

from tools.sitl.fault_scenarios import FAULT_T, IMPACT_MAX_MPS
from tools.sitl.runner import SitlOptions, run_scenario

pytestmark = pytest.mark.sitl


def _fly(name: str, tmp_path, profile: str = "realistic") -> dict:
    return run_scenario(SitlOptions(scenario=name, seed=1, profile=profile, report=str(tmp_path / f"{name}.json")))


def test_half_thrust_loss_of_one_module_in_hover_is_detected_degraded_and_landed(tmp_path):
    # the ideal profile, so that the estimated fraction can be checked against the bridge's 50 % (the realistic
    # robot's own thrust spread and ESC curve add to what the monitor sees: it reads about 72 % there)
    r = _fly("fs-rotor-50", tmp_path, profile="ideal")
    assert r["completed"] and r["passed"] and not r["crashed"], r.get("error")
    f = r["fault"]
    # detected within 0.2 s of the fault, the right module and about the right fraction (the bridge keeps 50 %)
    assert f["reaction_s"] is not None and f["reaction_s"] <= 0.2
    assert "thrust loss on module 2" in f["text"]
    left = float(f["text"].split("(")[1].split(" %")[0])
    assert 30 <= left <= 70
    assert f["disarmed_on_ground"] and f["impact_mps"] < IMPACT_MAX_MPS and f["max_excursion_m"] < 3.0
    assert r["max_true_tilt_rad"] < 0.6
    texts = [e for e in r["events"] if e["event"] == "text"]
    assert any(e["severity"] == 0 and "thrust loss" in e["text"] for e in texts)   # EMERGENCY severity
    assert [c["ok"] for c in r["criteria"]] == [True] * len(r["criteria"])


def test_the_six_link_zig_zag_names_the_module_it_lost(tmp_path):
    # the hex's normal pose puts every module on one line through the CoG: only the vertical force and one torque
    # tell them apart, so the fit needs the flying pose's metric (it had the straight pose's, fixed at start) and
    # the vote over the debounce window; before, this flight named module 1 (57 % left), tilted 0.83 rad and
    # raised a servo error
    r = run_scenario(SitlOptions(scenario="fs-rotor-50", seed=1, profile="ideal", robot="params/robots/dragon_hex.yaml",
                                 report=str(tmp_path / "hex.json")))
    assert r["completed"] and r["passed"] and not r["crashed"], r.get("error")
    f = r["fault"]
    assert "thrust loss on module 2" in f["text"]
    left = float(f["text"].split("(")[1].split(" %")[0])
    assert 30 <= left <= 70
    assert [t for _, t in f["failsafe_texts"]] == [f["text"]]          # nothing else fired
    assert r["max_true_tilt_rad"] < 0.5


def test_a_fault_waits_for_a_slow_takeoff_of_a_robot_heavier_than_its_description(tmp_path):
    """20 % heavier: the climb stalls until the integrators carry the weight and the takeoff completes after
    FAULT_T. The 0.5 s mocap dropout comes 2 s after the takeoff (it came during the climb, and the scenario
    failed with the vehicle's landing)."""
    opt = dict(scenario="fs-mocap-0.5", seed=3, faults={"mass-error": 0.2})
    r = run_scenario(SitlOptions(**opt, report=str(tmp_path / "heavy.json")))
    assert r["completed"] and r["passed"] and not r["crashed"], r.get("error")
    texts = [(e["t"], e["text"]) for e in r["events"] if e["event"] == "text"]
    done = [t for t, text in texts if text.startswith("Takeoff complete")]
    assert done and done[0] > FAULT_T and r["fault"]["t"] == pytest.approx(round(done[0] + 2.0, 1), abs=0.11)
    assert not [text for t, text in texts if text.startswith("Failsafe")]     # the estimate bridged the dropout


def test_takeoff_that_cannot_climb_is_aborted_and_disarms_on_the_ground(tmp_path):
    r = _fly("fs-weak-takeoff", tmp_path)
    assert r["completed"] and r["passed"], r.get("error")
    f = r["fault"]
    assert "takeoff without progress" in f["text"] and f["disarmed_on_ground"]
    assert f["max_excursion_m"] < 0.5


@pytest.mark.parametrize("robot", ["dragon_quad", "dragon_tri", "dragon_hex"])
def test_the_weak_takeoff_weakens_every_module_of_any_robot_below_its_weight(robot):
    """fs-weak-takeoff's events are sized to the robot: one per module (it named modules 0-3, so the tri's bridge
    refused to start and the hex kept two modules at full thrust), each parsed as the bridge does, together
    lifting less than the weight."""
    from params.robot_description import load_description
    from sim_bridge.events import parse_event
    from tools.sitl.fault_scenarios import WEAK_LIFT_MAX, weak_takeoff_events
    from tools.sitl.scenario_core import SCENARIOS
    desc = load_description(f"params/robots/{robot}.yaml")
    args = SCENARIOS["fs-weak-takeoff"].bridge_args_for(desc)
    assert args[0::2] == ("--event",) * desc.n_links and args[1::2] == weak_takeoff_events(desc)
    events = [parse_event(e, desc.n_links, desc.n_joints + 2 * desc.n_links, "empty") for e in args[1::2]]
    assert sorted(int(e.args[0]) for e in events) == list(range(desc.n_links))
    lift = sum(e.args[1] for e in events) * desc.rotor.thrust_max
    assert lift <= WEAK_LIFT_MAX * desc.total_mass * desc.gravity * (1 + 1e-6)
    assert all(e.time == 0.0 and 0.5 < e.args[1] <= 0.6 for e in events)


def test_bridge_killed_in_flight_is_announced_and_the_flight_stack_exits_nonzero(tmp_path):
    r = _fly("fs-bridge-kill", tmp_path)
    assert r["completed"] and r["passed"], r.get("error")
    assert r["fly_exit_code"] == 4
    texts = [e["text"] for e in r["events"] if e["event"] == "text"]
    assert any(t.startswith("Failsafe: sensor link lost") for t in texts)
    assert r["sim_time_s"] <= FAULT_T + 0.2


def test_a_gimbal_servo_stuck_during_a_transform_is_found_and_landed(tmp_path):
    """The gimbal whose hover angle the transformation changes most (the quad's link 3 roll) freezes at the fault;
    a transform follows. The servo failsafe names the gimbal (FS_GIMBAL_ERR; before, nothing saw it and the robot
    tilted 0.26 rad) and lands."""
    r = _fly("fs-gimbal-stuck", tmp_path)
    assert r["completed"] and r["passed"] and not r["crashed"], r.get("error")
    f = r["fault"]
    assert f["text"].startswith("Failsafe: servo of gimbal 3 roll stuck (") and f["text"].endswith("rad off), landing")
    assert f["reaction_s"] is not None and f["reaction_s"] < 5.0
    assert f["disarmed_on_ground"] and f["impact_mps"] < IMPACT_MAX_MPS and f["max_excursion_m"] < 3.0
    assert not any("gimbal" in t for _, t in f["failsafe_texts"][1:])     # said once

