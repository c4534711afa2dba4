"""The grasp's simulator events (the hand letting go on the robot's grip, a pull on the object), the DRAGON_GRASP_STATUS
extensions through the vehicle's encoder and the ground station's state, and the grasp scenarios' geometry."""
import math

import numpy as np
import pytest

from flightstack.link import VehicleTelemetry, encode as e
from flightstack.link.dialect import PacketEncoder, parse_datagram
from params.robot_description import load_description
from sim_bridge.events import EventError, SimEvent, parse_event
from sim_bridge.simulator import SimConfig, Simulator
from tools.gcs.state import VehicleState

DESC = load_description()
QUIET = dict(thrust_noise=0.0, noise_scale=0.0)


def test_grasp_events_are_validated():
    assert parse_event("0:release_on_grip:3.1", 4, 14, "box") == SimEvent(0.0, "release_on_grip", (3.1,))
    assert parse_event("5:pull_object:0:0:-60:0.5", 4, 14, "cylinder").args == (0.0, 0.0, -60.0, 0.5)
    for text, scene, why in [("0:release_on_grip:0", "box", "force"), ("0:release_on_grip:3", "empty", "held object"),
                             ("0:release_on_grip", "box", "FORCE"), ("1:pull_object:0:0:-300:1", "box", "200 N"),
                             ("1:pull_object:0:0:-10:0", "box", "DURATION"), ("1:pull_object:1:2:3", "box", "4 req")]:
        with pytest.raises(EventError, match=why):
            parse_event(text, 4, 14, scene)


def test_hand_keeps_the_object_without_a_grip_and_a_pull_moves_a_free_object():
    sim = Simulator(DESC, "box", SimConfig(**QUIET), events=(SimEvent(0.0, "release_on_grip", (3.0,)),
                                                           SimEvent(0.3, "release_object"),
                                                           SimEvent(0.3, "pull_object", (0.0, 6.4, 0.0, 0.2))))
    for _ in range(25):
        sim.step(None)
    assert sim.backend.hand_holding() and sim.backend.grip_forces() == [0.0, 0.0]   # nothing presses it
    for _ in range(5):
        sim.step(None)
    p0 = sim.backend.object_poses()[0][1]
    dof = sim.backend.m.body("box").dofadr[0] + 1
    for _ in range(20):                                   # released at 0.3 s, pulled along +y for 0.2 s
        sim.step(None)
    p1 = sim.backend.object_poses()[0][1]
    v = sim.backend.d.qvel[dof]
    # 6.4 N on 0.32 kg for 0.2 s: 20 m/s^2, 0.4 m, 4 m/s; then the force is gone (it coasts)
    assert p1[1] - p0[1] == pytest.approx(0.4, abs=0.02) and v == pytest.approx(4.0, abs=0.1)
    for _ in range(5):
        sim.step(None)
    assert sim.backend.d.qvel[dof] == pytest.approx(v, abs=0.02)
    assert not sim.backend.d.xfrc_applied[sim.backend.object_body[0]].any()


def test_grasp_status_reaches_the_ground_station():
    tel = VehicleTelemetry(grasp_phase=3, grasp_contact=True, grasp_contact_force=10.0,
                           grasp_internal_force_norm=(6.0, 1.2, 1.3, 5.7), grasp_object_mass=0.33,
                           grasp_tau_planned=(0.0, 2.95, 0.0, 3.26, 0.0, 0.78),
                           grasp_tau_joint_only=(0.0, 4.22, 0.0, 5.83, 0.0, 1.4),
                           grasp_tau_measured=(0.0, 1.65, 0.0, 2.56, 0.0, 0.77),
                           grasp_object_position_enu=(1.0, 2.0, 3.0), joint_q=(0.0,) * 6)
    enc = PacketEncoder(1, 1)
    state = VehicleState()
    for encoder in e.TELEMETRY_ENCODERS.values():
        (msg,) = parse_datagram(enc.pack(encoder(enc.mav, tel)))
        state.feed(msg)
    gs = state.snapshot()["grasp"]
    assert gs["phase"] == "hold" and gs["contact"] and gs["object_mass"] == pytest.approx(0.33)
    assert gs["tau_planned"] == pytest.approx([0.0, 2.95, 0.0, 3.26, 0.0, 0.78], abs=1e-6)
    assert gs["tau_joint_only"][3] == pytest.approx(5.83) and gs["tau_measured"][1] == pytest.approx(1.65)
    assert gs["internal_force_norm"][:4] == pytest.approx([6.0, 1.2, 1.3, 5.7])
    (msg,) = parse_datagram(enc.pack(e.encode_grasp_status(enc.mav, tel)))
    assert list(msg.object_position) == pytest.approx([2.0, 1.0, -3.0])     # NED


def test_scenario_geometry_puts_the_surfaces_the_object_width_apart():
    from flightstack.model.robot_model import RobotModel
    from tools.sitl.scenario_grasp import OBJECTS, grasp_geometry_for
    for spec in OBJECTS.values():
        q, mid, angle = grasp_geometry_for(DESC, spec["width_m"])
        m = RobotModel(DESC).update(q, np.zeros(4), np.zeros(4))
        e0, e1 = DESC.end_effectors[0], DESC.end_effectors[-1]
        p0, p1 = m.point_cog(e0.link, e0.position), m.point_cog(e1.link, e1.position)
        assert np.linalg.norm(p0 - p1) - e0.radius - e1.radius == pytest.approx(spec["width_m"], abs=1e-6)
        assert np.allclose(mid, 0.5 * (p0 + p1)) and math.atan2(*(p0 - p1)[1::-1]) == pytest.approx(angle)
        assert q[1] == pytest.approx(q[5]) and DESC.pose("grasp_open").q[1] < q[1] < DESC.joints[0].yaw_limit[1]


def test_hand_release_time_from_the_bridges_summary_and_recovery():
    import json as _json

    from tools.sitl.scenario_grasp import _recovery, hand_release_time
    summary = {"frames": 10, "events": [{"time": 0.0, "name": "release_on_grip", "args": [2.2]},
                                        {"time": 27.16, "name": "release_object", "args": []}]}
    log = "dragon sim: listening\ndragon sim: flight stack disconnected\n" + _json.dumps(summary) + "\n"
    assert hand_release_time(log) == pytest.approx(27.16)
    assert hand_release_time("dragon sim: no summary\n") is None
    assert hand_release_time(_json.dumps({"events": []})) is None
    att = [(27.1, 0.01), (27.2, 0.08), (27.3, 0.06), (27.4, 0.049), (27.5, 0.051), (27.6, 0.02)]
    assert _recovery(att, 27.16) == pytest.approx(0.34) and _recovery(att, 27.55) == 0.0
