"""`dragon sitl` with a simulated world unlike the flight stack's description (issue 11 items 2 and 3), lockstep
and deterministic: the world options reach the bridge and the report, bad worlds are refused before any process
starts, and the stack flies a robot 20 % heavier than its description, with a 3 cm CoG offset and with both, and
six- and three-link descriptions of its own (hover and transform). One flight per case."""
import pytest
import yaml

from params.robot_description import description_to_dict, load_description
from tests.sim_variants import cog_offset
from tools.errors import CommandError
from tools.sitl.runner import SitlOptions, run_scenario, validate_world, world_argv, world_report

HEX, TRI = "params/robots/dragon_hex.yaml", "params/robots/dragon_tri.yaml"


@pytest.fixture(scope="module")
def cog3(tmp_path_factory):
    """The quad with its CoG 3 cm off (x of the root link in the normal pose), the total mass unchanged."""
    path = tmp_path_factory.mktemp("robots") / "quad_cog3.yaml"
    path.write_text(yaml.safe_dump(description_to_dict(cog_offset(load_description(), [0.03, 0.0, 0.0]))))
    return str(path)


def test_world_options_become_bridge_options_and_report_entries():
    opt = SitlOptions(scenario="hover", seed=4, scene="plate", profile="ideal", wind="3:90", sim_robot="x.yaml",
                      robot="r.yaml", faults={"mass-error": 0.2, "rotor-loss": ["1:0.5", "2:0.8"],
                                              "event": ["5:mocap_dropout:0.5"]})
    argv = world_argv(opt)
    assert argv == ["--scene", "plate", "--profile", "ideal", "--wind", "3:90", "--robot", "x.yaml",
                    "--mass-error", "0.2", "--rotor-loss", "1:0.5", "--rotor-loss", "2:0.8",
                    "--event", "5:mocap_dropout:0.5"]
    assert world_report(opt) == {"profile": "ideal", "seed": 4, "scene": "plate", "wind": "3:90",
                                 "sim_robot": "x.yaml", "mass-error": 0.2, "rotor-loss": ["1:0.5", "2:0.8"],
                                 "event": ["5:mocap_dropout:0.5"]}
    plain = SitlOptions(scenario="hover", robot="r.yaml")
    # the bridge flies --robot, in the default (realistic) profile, always named
    assert world_argv(plain) == ["--scene", "empty", "--profile", "realistic", "--robot", "r.yaml"]
    assert world_report(plain) == {"profile": "realistic", "seed": 0, "scene": "empty"}


@pytest.mark.parametrize("opt, message", [
    (dict(sim_robot=TRI), "3 links / 4 joint axes, but the flight stack's robot (dragon_quad) has 4 links / 6 joint axes"),
    (dict(sim_robot="/no/such.yaml"), "--sim-robot: /no/such.yaml: cannot read"),
    (dict(faults={"event": ["3:nosuch"]}), "unknown event 'nosuch'"),
    (dict(faults={"rotor-loss": ["7:0.5"]}), "rotor must be an integer in [0, 3]"),
    (dict(faults={"mass-error": 30.0}), "mass_scale=31.0 is invalid"),
    (dict(scene="moon"), "unknown scene 'moon'"),
    # the options the bridge used to refuse only once it had started (its log tail in the report)
    (dict(wind="fast"), "--wind 'fast': expected SPEED[:DIR_DEG]"),
    (dict(wind="45"), "wind speed 45.0 m/s is invalid; allowed: [0, 30]"),
    (dict(profile="nosuch"), "unknown profile 'nosuch'"),
    (dict(faults={"turbulence": "light"}), "turbulence needs a steady wind"),
    (dict(faults={"altitude": 12000.0}), "altitude 12000.0 m is invalid"),
    (dict(faults={"mocap-dropout": 1.5}), "--mocap-dropout 1.5: must be a probability in [0, 1]"),
    (dict(faults={"mocap-latency": -0.01}), "--mocap-latency -0.01: must be in [0, 1] s"),
    (dict(faults={"mass-error": "heavy"}), "argument --mass-error: invalid float value: 'heavy'"),
])
def test_a_bad_world_is_refused_with_one_message_before_any_process(opt, message, monkeypatch):
    import tools.sitl.runner as runner
    monkeypatch.setattr(runner.Children, "start", lambda *a: pytest.fail("a process was started"))
    with pytest.raises(CommandError) as e:
        run_scenario(SitlOptions(scenario="hover", **opt))
    assert message in str(e.value)


def test_a_good_world_validates():
    validate_world(SitlOptions(scenario="hover", sim_robot="params/robots/dragon_quad.yaml",
                               faults={"mass-error": 0.2, "servo-stuck": [3], "event": ["4:rotor_loss:1:0.7"]}),
                   load_description())


def _flown(report, phases):
    assert report["completed"] and not report["crashed"] and report["error"] is None, report.get("log_tail")
    for name in phases:
        assert report["phases"][name]["ticks"] > 0, name


@pytest.mark.sitl
def test_hover_with_the_robot_20_percent_heavier_announces_the_stalled_climb():
    # the ideal profile: the simulated robot differs from its description by exactly the injected error
    r = run_scenario(SitlOptions(scenario="hover", duration=5.0, seed=2, profile="ideal", faults={"mass-error": 0.2}))
    _flown(r, ["hover"])
    assert r["passed"], r["criteria"]
    assert r["world"] == {"profile": "ideal", "seed": 2, "scene": "empty", "mass-error": 0.2}
    texts = [e["text"] for e in r["events"] if e["event"] == "text"]
    assert any(t.startswith("Takeoff: climb stalled") for t in texts), texts
    assert "Takeoff complete, hovering at 1.00 m" in texts


@pytest.mark.sitl
def test_the_firmwares_esc_map_reaches_the_ideal_world():
    # ESC_V_BLEND 0: the flight stack's driver uses the nearest table alone, and the ideal world must invert that
    # map (dragon sim --esc-nearest), else it is no longer the controller's model exactly
    r = run_scenario(SitlOptions(scenario="hover", duration=2.0, seed=0, profile="ideal", sets=["ESC_V_BLEND=0"]))
    _flown(r, ["hover"])
    assert r["passed"], r["criteria"]
    assert r["bridge_world"]["esc_map"] == "nearest"


@pytest.mark.sitl
def test_hover_with_a_3_cm_cog_offset(cog3):
    r = run_scenario(SitlOptions(scenario="hover", duration=5.0, seed=3, profile="ideal", sim_robot=cog3))
    _flown(r, ["hover"])
    assert r["passed"], r["criteria"]
    assert r["world"]["sim_robot"] == cog3
    assert max(r["rms_att_err_rad"]) < 0.02           # the CoG offset's torque is observed, not left as a tilt
    # at lift-off the light side rises first: the observer learns the tipping torque from the pivot on
    # (TKOFF_PIVOT_TILT), not from AIRBORNE_HEIGHT; max true tilt 0.285 rad (0.399 without)
    assert r["max_true_tilt_rad"] < 0.33


@pytest.mark.sitl
def test_transform_with_the_robot_20_percent_heavier_and_a_3_cm_cog_offset(cog3):
    r = run_scenario(SitlOptions(scenario="transform", duration=3.0, seed=1, profile="ideal", sim_robot=cog3,
                                 faults={"mass-error": 0.2}))
    _flown(r, ["hover_start", "transform", "hover_transformed", "transform_back"])
    hover = r["phases"]["hover_start"]
    assert max(hover["rms_pos_err_m"]) < 0.03 and max(hover["rms_att_err_rad"]) < 0.03
    # the transform phases within the paper's real-robot RMS (the scenario's criteria): the CoG offset is carried
    # by the links as they turn (control/cog_offset.py) and the joint motion's reaction fed forward (model/
    # momentum.py); before, the offset's torque swung 2.2 Nm within the 10 s while the observer relearned it
    assert r["passed"], r["criteria"]
    assert r["transform_joint_err_rad"] < 0.05 and r["transform_back_joint_err_rad"] < 0.05


@pytest.mark.sitl
def test_transform_with_a_3_cm_cog_offset_meets_the_papers_attitude_rms_with_the_realistic_profile(cog3):
    # seed 2, the realistic world: attitude RMS (0.0020, 0.0051, 0.0022) rad against the paper's real robot
    # (0.04, 0.03, 0.04); it was (0.037-0.064) roll on seeds 0-4 with the offset's torque a {CoG} constant
    r = run_scenario(SitlOptions(scenario="transform", seed=2, sim_robot=cog3))
    _flown(r, ["hover_start", "transform", "hover_transformed", "transform_back", "hover_normal"])
    assert r["passed"], r["criteria"]
    assert max(r["rms_att_err_rad"]) < 0.02


@pytest.mark.sitl
def test_six_link_transform_in_the_realistic_world_meets_the_papers_rms():
    # the realistic hex, seed 0: its per-link mass spread puts the CoG off the description. At lift-off it pivoted
    # to 0.39 rad before the observer started (airborne), and the thrust-loss monitor took the transient for a
    # lost module (failsafe landing at 4.6 s); the torque observer now starts at the pivot (TKOFF_PIVOT_TILT).
    # In the transform the observer forgot the offset's torque while the joints moved on this compliant chain
    # (scaled attitude gains): roll RMS 0.136 rad; learning as on a stiff chain: 0.009 (docs/six_link.md)
    r = run_scenario(SitlOptions(scenario="transform", duration=3.0, seed=0, robot=HEX))
    _flown(r, ["hover_start", "transform", "hover_transformed", "transform_back", "hover_normal"])
    assert r["passed"], r["criteria"]
    assert not [e for e in r["events"] if e.get("event") == "text" and e["text"].startswith("Failsafe")]
    assert max(r["rms_att_err_rad"]) < 0.02 and r["max_true_tilt_rad"] < 0.3


@pytest.mark.sitl
@pytest.mark.parametrize("robot", [HEX, TRI])
def test_six_and_three_link_descriptions_hover_and_transform(robot):
    r = run_scenario(SitlOptions(scenario="transform", duration=3.0, seed=5, profile="ideal", robot=robot))
    _flown(r, ["hover_start", "transform", "hover_transformed", "transform_back", "hover_normal"])
    hover = r["phases"]["hover_start"]
    assert max(hover["rms_pos_err_m"]) < 0.01 and max(hover["rms_att_err_rad"]) < 0.01
    # the transform phases within the quad's limits of the paper in position, within 2.5x in attitude on the
    # ideal profile (the realistic one meets the paper's limits on this seed: roll RMS 0.019 rad). The six-link
    # chain's attitude loop is slowed below its joint modes (gain_scaling); with Table 2's K_d kept there, the
    # rate feedback from the root gyro pumped a ~2.5 Hz roll oscillation mid-transform (q1 yaw near 0, 3-5 s into
    # the cruise, not at the profile's acceleration steps): roll RMS 0.108 rad, max tilt 0.43 rad, the 0.4 rad
    # error clamp hit, gyro 1-3 Hz power 0.46 rad^2/s^2. K_d scaled with the loop's frequency: 0.072 / 0.33 rad,
    # max error 0.32 rad, 1-3 Hz power 0.29 (the quad's 4e-5 not reached: still open, see the report of issue 11
    # item 3; Alg. 1's stage-2 thrust gap, issue 12, is the other lead)
    assert max(r["rms_pos_err_m"]) < 0.05 and max(r["rms_att_err_rad"]) < 0.10, r["criteria"]
    assert r["max_att_err_rad"] < 0.38
    back = r["phases"]["hover_normal"]
    assert max(back["rms_pos_err_m"]) < 0.02 and max(back["rms_att_err_rad"]) < 0.035
    assert r["max_true_tilt_rad"] < 0.4
