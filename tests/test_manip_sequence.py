"""The manipulate sequence (flightstack/runtime/manipulate_sequence.py): refusals with a reason in the wrong state
(nothing changes), the plate-surface distance against a brute-force oracle, and one in-process lockstep SITL
flight (ideal world, plate scene): approach -> contact -> move with eq 177 handed to the allocation, then the stop
command aborts to hover in place with the wrench dropped."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from flightstack.link.api import MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED
from flightstack.link.modes import FlightMode
from flightstack.manipulation.approach import PlateGeometry
from flightstack.parameters import ParameterRegistry
from flightstack.runtime.commander import Commander
from flightstack.runtime.manipulate_sequence import (
    APPROACH,
    CONTACT,
    IDLE,
    MOVE,
    ObjectView,
    distance_to_plate,
    object_view,
)
from hal.types import ObjectPose
from params.robot_description import load_description

QUAD = load_description()
PLATE = PlateGeometry(0.8, 0.6, 0.05)


def _pose(t, xyz=(0.0, -0.75, 0.025), yaw=0.0):
    return ObjectPose(t, np.array(xyz, dtype=float), np.array([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)]))


def _hovering_commander():
    c = Commander(QUAD, ParameterRegistry())
    inp = c.inputs
    inp.now = 10.0
    inp.q_meas = np.array(QUAD.pose("normal").q, dtype=float)
    inp.cog_position = np.array([0.25, 0.25, 1.0])
    c.q_cmd[:] = inp.q_meas
    c.mode, c.airborne, c.home = FlightMode.HOVER, True, np.zeros(3)
    return c


def test_wrong_state_is_refused_with_a_reason_and_changes_nothing():
    c = Commander(QUAD, ParameterRegistry())
    r = c.manipulate(True, (0.0, -1.9), 0.0, 0)
    assert r.result == MAV_RESULT_DENIED and "only while hovering" in r.text and c.manip.phase == IDLE
    r = c.manipulate(False)
    assert r.result == MAV_RESULT_DENIED and "not manipulating" in r.text
    c = _hovering_commander()
    target = c.targets.position.copy()
    r = c.manipulate(True, (0.0, -1.9), 0.0, 0)
    assert r.result == MAV_RESULT_DENIED and "no motion-capture pose" in r.text
    c.inputs.objects = {"plate": _pose(t=9.0)}             # 1 s old: stale (MANIP_OBJ_TMO 0.5 s)
    assert "stale" in c.manipulate(True, (0.0, -1.9), 0.0, 0).text
    c.inputs.objects = {"plate": _pose(t=10.0)}
    assert "already at its goal" in c.manipulate(True, (0.0, -0.75), 0.0, 0).text
    assert "contact 3" in c.manipulate(True, (0.0, -1.9), 0.0, 3).text
    assert c.manipulate(True, (0.0, -1.9), None, 0, ).result == MAV_RESULT_ACCEPTED
    assert c.manip.phase == APPROACH and c.manip.goal_yaw == pytest.approx(0.0)
    assert "already manipulating" in c.manipulate(True, (0.0, -1.9), 0.0, 0).text
    assert "manipulating" in c.hold(0, 0, 1, None).text and "manipulating" in c.transform("straight", 0).text
    assert np.array_equal(c.targets.position, target)      # refused commands moved nothing
    assert c.manipulate(False).result == MAV_RESULT_ACCEPTED and c.manip.phase == IDLE and not c.manip.external


def test_object_view_reads_the_mocap_yaw():
    v = object_view({"plate": _pose(2.0, (1.0, 2.0, 0.3), 0.4)})
    assert np.allclose(v.r, [1.0, 2.0]) and v.psi == pytest.approx(0.4) and v.z == 0.3 and v.t == 2.0
    assert object_view({}) is None and object_view({"box": _pose(0.0)}) is None


@settings(max_examples=60, deadline=None)
@given(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(-0.3, 0.3), st.floats(-math.pi, math.pi))
def test_distance_to_plate_matches_a_brute_force_oracle(x, y, z, yaw):
    obj = ObjectView(np.array([0.2, -0.1]), yaw, 0.05, 0.0)
    p = np.array([x, y, z])
    # oracle: the nearest of a dense grid over the box (rotated by yaw), minus the grid's half spacing
    u = np.linspace(-0.4, 0.4, 81)
    v = np.linspace(-0.3, 0.3, 61)
    w = np.linspace(-0.025, 0.025, 6)
    U, V, W = np.meshgrid(u, v, w, indexing="ij")
    c, s = math.cos(yaw), math.sin(yaw)
    pts = np.stack([0.2 + c * U - s * V, -0.1 + s * U + c * V, 0.05 + W], axis=-1).reshape(-1, 3)
    brute = float(np.min(np.linalg.norm(pts - p, axis=1)))
    assert distance_to_plate(p, obj, PLATE) == pytest.approx(brute, abs=0.008)


def _hovering_in_the_plate_scene(reg):
    """The in-process SITL of the plate scene (the plate flush with the floor, 0.75 m along -y of the robot), the
    quad armed, taken off and hovering 3 s; returns (sitl, commander, the texts it says, the plate's position)."""
    from sim_bridge.scenes import SceneOptions
    from sim_bridge.simulator import SimConfig
    from tools.sitl.inprocess import InProcessSitl
    cfg = SimConfig(rate_hz=float(reg.get("LOOP_RATE_HZ")), scene=SceneOptions(object_position=(0.0, -0.75, -0.05)))
    s = InProcessSitl(QUAD, reg, cfg, scene="plate")
    c = s.vehicle.commander
    texts = []
    say = c._say
    c._say = lambda sev, text: (texts.append(text), say(sev, text))
    s.run_for(3.0)
    assert c.arm(False).result == MAV_RESULT_ACCEPTED and c.takeoff(1.0).result == MAV_RESULT_ACCEPTED
    assert s.run_for(20.0, until=lambda: c.mode == FlightMode.HOVER)
    s.run_for(3.0)
    return s, c, texts, c.inputs.objects["plate"].position.copy()


@pytest.fixture(scope="module")
def plate_flight():
    """Take off in the plate scene (the plate flush with the floor, 0.75 m along -y of the robot), manipulate
    towards 1.15 m further along -y for 2.5 s of the move (the 2 s ramp of eq 177 done), then stop."""
    s, c, texts, plate0 = _hovering_in_the_plate_scene(ParameterRegistry())
    assert c.manipulate(True, (plate0[0], plate0[1] - 1.15), 0.0, 0).result == MAV_RESULT_ACCEPTED
    phases = []
    wrenches = []
    q_cmds = []

    def watch():
        m = c.manip
        q_cmds.append(c.q_cmd.copy())
        if not phases or phases[-1] != m.phase:
            phases.append(m.phase)
        if m.phase == MOVE:
            wrenches.append((list(s.vehicle.controller.external), m.model_force.copy()))
        return m.phase == MOVE and len(wrenches) > 250 or m.phase == IDLE
    s.run_for(60.0, until=watch)
    moved = c.inputs.objects["plate"].position - plate0
    stop = c.manipulate(False)
    s.run_for(0.05)
    out = dict(q_cmds=np.array(q_cmds), phases=phases, wrenches=wrenches, moved=moved, stop=stop, texts=texts,
               external_after=list(s.vehicle.controller.external), target=c.targets.position.copy(),
               cog=c.inputs.cog_position.copy(), phase_after=c.manip.phase, mode=c.mode)
    s.close()
    return out


def test_the_sequence_approaches_touches_and_moves_the_plate(plate_flight):
    f = plate_flight
    assert f["phases"][:3] == [APPROACH, CONTACT, MOVE]
    assert f["moved"][1] < -0.05                  # the plate went along n_1 = -y
    assert any("in contact, moving the plate" in t for t in f["texts"])


def test_the_joints_never_go_past_their_range_or_speed(plate_flight):
    from flightstack.manipulation.config import ManipulationConfig
    cfg = ManipulationConfig.from_registry(ParameterRegistry(), QUAD)
    q = plate_flight["q_cmds"]
    assert np.all(q >= cfg.joint_lower) and np.all(q <= cfg.joint_upper)
    # at most one planning step (1/MANIP_RATE_HZ) at the joint speed bound (0.31 rad/s) between two commands
    assert np.max(np.abs(np.diff(q, axis=0))) <= cfg.joint_v_max * cfg.dt + 1e-12


def test_eq_177_reaches_the_allocation_while_moving(plate_flight):
    ext, force = plate_flight["wrenches"][-1]
    assert len(ext) == 1 and ext[0].link == QUAD.n_links - 1
    assert np.allclose(ext[0].force, force)
    # after the ramp: the friction term of eq 177 at its full 3.5 N, opposite to the push (n_1 = -y), no f_eta
    assert np.linalg.norm(force) == pytest.approx(3.5, rel=1e-6) and force[1] > 0 and abs(force[2]) < 1e-9


def test_stop_hovers_in_place_and_drops_the_wrench(plate_flight):
    f = plate_flight
    assert f["stop"].result == MAV_RESULT_ACCEPTED and f["phase_after"] == IDLE and f["mode"] == FlightMode.HOVER
    assert f["external_after"] == []
    assert np.linalg.norm(f["target"] - f["cog"]) < 0.05
    assert any("aborted, stopped by command" in t for t in f["texts"])


def test_report_rows_compare_with_table_3():
    from tools.report.sections_plate import plate_rows
    done = dict(completed=True, crashed=False, manipulation_done=True, plate_final_pos_err_m=0.01,
                ee_height_dev_m=0.01, contact_lost_count=0, qp_us_p50=2000.0, qp_us_p99=9000.0)
    rows = plate_rows("side", {True: {**done, "plate_final_yaw_err_rad": 0.01},
                               False: {**done, "plate_final_yaw_err_rad": 0.2}})
    yaw_fb, pos_fb, _, yaw_prev, _, _ = rows
    assert yaw_fb.paper == "0.03 rad" and yaw_fb.verdict == "agrees" and pos_fb.verdict == "agrees"
    assert yaw_prev.paper == "0.26 rad" and "larger than with feedback" in yaw_prev.verdict
    worse = plate_rows("side", {True: {**done, "plate_final_yaw_err_rad": 0.05},
                                False: {**done, "plate_final_yaw_err_rad": 0.02}})
    assert worse[0].verdict.startswith("differs") and "not better than without feedback" in worse[0].verdict
    aborted = plate_rows("bottom", {True: {**done, "manipulation_done": False, "error": "aborted",
                                           "plate_final_yaw_err_rad": 0.0, "contact_lost_count": 1}})
    assert aborted[0].paper == "0.02 rad" and "did not complete" in aborted[0].verdict


def test_a_disarm_ends_the_sequence_and_drops_the_wrench():
    c = _hovering_commander()
    c.inputs.objects = {"plate": _pose(t=10.0)}
    assert c.manipulate(True, (0.0, -1.9), 0.0, 0).result == MAV_RESULT_ACCEPTED
    c.manip.external = ["a wrench"]                       # as if moving the plate
    c.mode = FlightMode.DISARMED                           # a failsafe's disarm
    c.update(c.inputs)
    assert c.manip.phase == IDLE and c.manip.external == []


def test_a_plate_fallen_off_its_support_is_contact_lost_even_if_the_ball_touches_it():
    """The plate drops MANIP_LOST_DIST below its height at contact (off its frame, onto the robot) for
    MANIP_LOST_S: abort, hover, counted as a contact loss, though the ball may still touch it."""
    from flightstack.manipulation.planner import ManipulationTask
    c = _hovering_commander()
    c.inputs.objects = {"plate": _pose(t=10.0, xyz=(0.0, -0.75, 1.225))}
    assert c.manipulate(True, (0.0, -1.35), 0.0, 1).result == MAV_RESULT_ACCEPTED
    m = c.manip
    m._task = ManipulationTask.from_approach(m._plan, m.obj.r, m.goal, m.goal_yaw)
    m.phase, m._obj_z0 = MOVE, 1.225
    texts = []
    c._say = lambda sev, text: texts.append(text)
    ee = m._wb.ee_position(m._measured_xi())
    # the plate where the ball is (touching its bottom face, not behind along n_1), but 0.2 m below its support
    fallen = ObjectView(np.array([ee[0], ee[1] - 0.3]), 0.0, ee[2] + 0.03 + 0.025, 10.0)
    assert distance_to_plate(ee, fallen, m._plate()) - m._wb.ee.radius < 1e-9
    m._ee_s0, m._obj_s0 = float(ee @ m._task.n1), float(fallen.r @ m._task.n1[:2])
    m._obj_z0 = fallen.z + 0.2
    assert not m._contact_lost(fallen) and m.phase == MOVE         # not yet MANIP_LOST_S
    c.inputs.now += 0.6
    assert m._contact_lost(fallen)
    assert m.phase == IDLE and m.contact_lost == 1 and m.external == []
    assert any("left its support (0.20 m off its height)" in t for t in texts)
    # on its support (the same pose at its contact height) the contact holds
    m.phase, m._obj_z0, m._lost_since = MOVE, fallen.z, None
    c.inputs.now += 1.0
    assert not m._contact_lost(fallen) and m.phase == MOVE


def test_a_plan_tilting_the_robot_beyond_manip_tilt_max_aborts_to_hover():
    """The whole-body QP bounds the root's rate, not its tilt: a three-link robot stretching after the plate was
    planned past 1 rad, into the loss-of-control failsafe. A plan tilting {CoG} beyond MANIP_TILT_MAX is not
    flown: the sequence aborts with the tilt in its text and the robot hovers level (here the quad, whose
    plate-side push needs 0.6 rad, with the bound at 0.3: in lockstep, ideal world, plate scene)."""
    reg = ParameterRegistry()
    reg.set("MANIP_TILT_MAX", 0.3)
    s, c, texts, plate0 = _hovering_in_the_plate_scene(reg)
    try:
        assert c.manipulate(True, (plate0[0], plate0[1] - 1.15), 0.0, 0).result == MAV_RESULT_ACCEPTED
        tilts = []

        def watch():
            R = s.vehicle.cog.R
            tilts.append(math.acos(max(-1.0, min(1.0, float(R[2, 2])))))
            return c.manip.phase == IDLE
        assert s.run_for(60.0, until=watch)
        aborted = [t for t in texts if t.startswith("Manipulate: aborted, the plan would tilt the robot")]
        assert len(aborted) == 1 and aborted[0].endswith("beyond MANIP_TILT_MAX 0.3; hovering"), texts
        assert float(aborted[0].split("robot ")[1].split(" rad")[0]) >= 0.3         # (two decimals)
        assert max(tilts) < 0.35 and c.mode == FlightMode.HOVER and c.manip.external == []
        s.run_for(3.0)
        R = s.vehicle.cog.R
        assert math.acos(float(R[2, 2])) < 0.05                  # level again
    finally:
        s.close()
