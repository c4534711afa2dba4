"""GCS link commands over UDP, checked from a pymavlink ground station: ACK for everything, refusals change nothing,
link-answered requests (REQUEST_MESSAGE, intervals, home), DRAGON commands, setpoints converted NED -> ENU."""
import math

import pytest

from flightstack.link import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    FlightMode,
)
from flightstack.link.dialect import mavlink as d

from .test_link_support import Gcs, Vehicle, vg  # noqa: F401  (vg: the vehicle + GCS fixture)


def heartbeat_after(vehicle, gcs):
    """The next HEARTBEAT (at least one vehicle second later, so it reflects the current state)."""
    msgs = gcs.pump(vehicle, vehicle_time=1.05)
    return [m for m in msgs if m.get_type() == "HEARTBEAT"][-1]


def texts(msgs):
    return [m.text for m in msgs if m.get_type() == "STATUSTEXT"]


def test_takeoff_while_disarmed_is_denied_with_statustext_and_changes_nothing(vg):
    vehicle, gcs = vg
    params_before, version_before = vehicle.registry.values(), vehicle.registry.version
    ack, msgs = gcs.command(vehicle, d.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, 0, 0, 2.0)
    assert ack.result == MAV_RESULT_DENIED
    assert (ack.target_system, ack.target_component) == (255, 190)
    gcs.pump(vehicle, lambda ms: "Takeoff: not armed" in texts(gcs.received))
    st = next(m for m in gcs.received if m.get_type() == "STATUSTEXT")
    assert st.severity == d.MAV_SEVERITY_WARNING
    # nothing changed: commander state, what the heartbeat says, parameters
    assert vehicle.handler.mode == FlightMode.DISARMED and not vehicle.handler.armed
    hb = heartbeat_after(vehicle, gcs)
    assert hb.custom_mode == FlightMode.DISARMED and not hb.base_mode & d.MAV_MODE_FLAG_SAFETY_ARMED
    assert vehicle.registry.values() == params_before and vehicle.registry.version == version_before


def test_arm_then_heartbeat_reports_armed_and_mode(vg):
    vehicle, gcs = vg
    ack, _ = gcs.command(vehicle, d.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == MAV_RESULT_ACCEPTED
    hb = heartbeat_after(vehicle, gcs)
    assert hb.base_mode & d.MAV_MODE_FLAG_SAFETY_ARMED and hb.base_mode & d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.custom_mode == FlightMode.IDLE
    assert (hb.type, hb.autopilot) == (d.MAV_TYPE_GENERIC_MULTIROTOR, d.MAV_AUTOPILOT_GENERIC)
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    ack, _ = gcs.command(vehicle, d.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.5)
    assert ack.result == MAV_RESULT_ACCEPTED
    assert vehicle.handler.calls[-1] == ("takeoff", 2.5)


@pytest.mark.parametrize("magic", [2989, 21196])
def test_both_force_magics_force_arm_and_disarm(vg, magic):
    vehicle, gcs = vg
    vehicle.handler.prearm_reasons = ["mocap unhealthy"]
    ack, msgs = gcs.command(vehicle, d.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0)
    assert ack.result == MAV_RESULT_DENIED and not vehicle.handler.armed
    ack, _ = gcs.command(vehicle, d.MAV_CMD_COMPONENT_ARM_DISARM, 1, magic)
    assert ack.result == MAV_RESULT_ACCEPTED and vehicle.handler.calls[-1] == ("arm", True)
    vehicle.handler.mode = FlightMode.HOVER  # "in flight": a plain disarm is refused, a forced one is not
    ack, _ = gcs.command(vehicle, d.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0)
    assert ack.result == MAV_RESULT_DENIED and vehicle.handler.armed
    ack, _ = gcs.command(vehicle, d.MAV_CMD_COMPONENT_ARM_DISARM, 0, magic)
    assert ack.result == MAV_RESULT_ACCEPTED and vehicle.handler.calls[-1] == ("disarm", True)
    assert not vehicle.handler.armed


def test_other_p2_values_do_not_force(vg):
    vehicle, gcs = vg
    vehicle.handler.prearm_reasons = ["mocap unhealthy"]
    ack, _ = gcs.command(vehicle, d.MAV_CMD_COMPONENT_ARM_DISARM, 1, 1234)
    assert ack.result == MAV_RESULT_DENIED and vehicle.handler.calls[-1] == ("arm", False)


@pytest.mark.parametrize("command, params, text", [
    (d.MAV_CMD_COMPONENT_ARM_DISARM, (0.5,), "Arm: param1"),
    (d.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, -1.0), "Takeoff: altitude"),
    (d.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, math.inf), "Takeoff: altitude"),
    (d.MAV_CMD_DO_SET_MODE, (1, 99), "Mode: unknown mode 99"),
    (d.MAV_CMD_DO_SET_MODE, (0, 3), "Mode: only custom modes"),
    (d.MAV_CMD_DRAGON_TRANSFORM, (7,), "Transform: pose index 7"),
    (d.MAV_CMD_DRAGON_TRANSFORM, (1.5,), "Transform: pose index 1.5"),
    (d.MAV_CMD_DRAGON_GRASP, (-3,), "Grasp: contact force"),
    (d.MAV_CMD_DRAGON_MANIPULATE, (2,), "Manipulate: param1"),
    (d.MAV_CMD_DRAGON_SERVO_TORQUE, (0.5,), "Servo torque: param1"),
    (d.MAV_CMD_DRAGON_SERVO_TORQUE, (1, 3), "Servo torque: param2"),
])
def test_invalid_parameters_are_denied_by_the_link_without_calling_the_commander(vg, command, params, text):
    vehicle, gcs = vg
    ack, msgs = gcs.command(vehicle, command, *params)
    assert ack.result == MAV_RESULT_DENIED
    gcs.pump(vehicle, lambda ms: any(t.startswith(text) for t in texts(gcs.received)))
    assert vehicle.handler.calls == []


def test_unknown_command_is_unsupported(vg):
    vehicle, gcs = vg
    for command in (12345, d.MAV_CMD_DO_FLIGHTTERMINATION, d.MAV_CMD_DRAGON_SIM_EVENT):
        ack, _ = gcs.command(vehicle, command, 1)
        assert ack.result == MAV_RESULT_UNSUPPORTED
    assert vehicle.handler.calls == []


def test_temporarily_rejected_passes_through_with_text(vg):
    vehicle, gcs = vg
    ack, msgs = gcs.command(vehicle, d.MAV_CMD_DO_SET_MODE, d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, FlightMode.HOVER)
    assert ack.result == MAV_RESULT_TEMPORARILY_REJECTED
    gcs.pump(vehicle, lambda ms: "Mode: arm first" in texts(gcs.received))
    assert vehicle.handler.mode == FlightMode.DISARMED


def test_set_mode_command_and_legacy_message(vg):
    vehicle, gcs = vg
    gcs.command(vehicle, d.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    ack, _ = gcs.command(vehicle, d.MAV_CMD_DO_SET_MODE, 1, FlightMode.HOVER)
    assert ack.result == MAV_RESULT_ACCEPTED and vehicle.handler.mode == FlightMode.HOVER
    gcs.mav.set_mode_send(1, 1, FlightMode.TRANSFORM)
    ack = gcs.wait(vehicle, "COMMAND_ACK", lambda m: m.command == d.MAVLINK_MSG_ID_SET_MODE)
    assert ack.result == MAV_RESULT_ACCEPTED and vehicle.handler.mode == FlightMode.TRANSFORM
    assert heartbeat_after(vehicle, gcs).custom_mode == FlightMode.TRANSFORM


def test_handler_exception_gives_failed_ack_and_the_link_keeps_running(vg):
    vehicle, gcs = vg
    vehicle.handler.raise_on = {"land"}
    ack, msgs = gcs.command(vehicle, d.MAV_CMD_NAV_LAND)
    assert ack.result == MAV_RESULT_FAILED
    gcs.pump(vehicle, lambda ms: any("land exploded" in t for t in texts(gcs.received)))
    ack, _ = gcs.command(vehicle, d.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack.result == MAV_RESULT_ACCEPTED


def test_retransmitted_command_is_acked_again_but_executed_once(vg):
    vehicle, gcs = vg
    gcs.command(vehicle, d.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    ack1, _ = gcs.command(vehicle, d.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0)
    ack2, _ = gcs.command(vehicle, d.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0, confirmation=1)
    assert ack1.result == ack2.result == MAV_RESULT_ACCEPTED
    assert [c for c in vehicle.handler.calls if c[0] == "takeoff"] == [("takeoff", 3.0)]


def test_command_for_another_system_is_ignored(vg):
    vehicle, gcs = vg
    gcs.mav.command_long_send(2, 1, d.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    gcs.mav.command_long_send(1, 7, d.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    msgs = gcs.pump(vehicle, vehicle_time=0.3)
    assert not [m for m in msgs if m.get_type() == "COMMAND_ACK"]
    assert vehicle.handler.calls == [] and not vehicle.handler.armed
    ack, _ = gcs.command(vehicle, d.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(0, 0))  # broadcast is for us too
    assert ack.result == MAV_RESULT_ACCEPTED


def test_request_message_autopilot_version_and_home(vg):
    vehicle, gcs = vg
    ack, msgs = gcs.command(vehicle, d.MAV_CMD_REQUEST_MESSAGE, d.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == MAV_RESULT_ACCEPTED
    av = gcs.wait(vehicle, "AUTOPILOT_VERSION", since=gcs.command_mark)
    for cap in (d.MAV_PROTOCOL_CAPABILITY_MAVLINK2, d.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                d.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED, d.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST):
        assert av.capabilities & cap
    vehicle.extra["home_position_enu"] = (1.0, 2.0, 0.5)
    ack, _ = gcs.command(vehicle, d.MAV_CMD_REQUEST_MESSAGE, d.MAVLINK_MSG_ID_HOME_POSITION)
    assert ack.result == MAV_RESULT_ACCEPTED
    home = gcs.wait(vehicle, "HOME_POSITION", since=gcs.command_mark)
    assert (home.x, home.y, home.z) == pytest.approx((2.0, 1.0, -0.5))  # ENU -> NED
    ack, _ = gcs.command(vehicle, d.MAV_CMD_GET_HOME_POSITION)
    assert ack.result == MAV_RESULT_ACCEPTED
    vehicle.extra["home_position_enu"] = None
    ack, _ = gcs.command(vehicle, d.MAV_CMD_GET_HOME_POSITION)
    assert ack.result == MAV_RESULT_FAILED
    ack, _ = gcs.command(vehicle, d.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    assert ack.result == MAV_RESULT_ACCEPTED
    ack, _ = gcs.command(vehicle, d.MAV_CMD_REQUEST_MESSAGE, 4321)
    assert ack.result == MAV_RESULT_DENIED and ack.result_param2 == 1


def test_set_message_interval_changes_the_stream_rate_in_vehicle_time(vg):
    vehicle, gcs = vg

    def count(mtype, seconds):
        return sum(m.get_type() == mtype for m in gcs.pump(vehicle, vehicle_time=seconds, dt=0.005))

    assert 8 <= count("ATTITUDE", 2.0) / 2.0 <= 12  # default 10 Hz
    ack, _ = gcs.command(vehicle, d.MAV_CMD_SET_MESSAGE_INTERVAL, d.MAVLINK_MSG_ID_ATTITUDE, 20000)
    assert ack.result == MAV_RESULT_ACCEPTED
    assert 45 <= count("ATTITUDE", 2.0) / 2.0 <= 55
    gcs.mav.command_long_send(1, 1, d.MAV_CMD_GET_MESSAGE_INTERVAL, 0, d.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0, 0)
    assert gcs.wait(vehicle, "MESSAGE_INTERVAL").interval_us == 20000
    ack, _ = gcs.command(vehicle, d.MAV_CMD_SET_MESSAGE_INTERVAL, d.MAVLINK_MSG_ID_ATTITUDE, -1)
    assert ack.result == MAV_RESULT_ACCEPTED
    gcs.pump(vehicle, vehicle_time=0.1)
    assert count("ATTITUDE", 1.0) == 0
    ack, _ = gcs.command(vehicle, d.MAV_CMD_SET_MESSAGE_INTERVAL, d.MAVLINK_MSG_ID_ATTITUDE, 0)  # default again
    assert 8 <= count("ATTITUDE", 2.0) / 2.0 <= 12
    for bad in ((d.MAVLINK_MSG_ID_HEARTBEAT, 100000), (4321, 100000), (d.MAVLINK_MSG_ID_ATTITUDE, -5)):
        ack, _ = gcs.command(vehicle, d.MAV_CMD_SET_MESSAGE_INTERVAL, *bad)
        assert ack.result == MAV_RESULT_DENIED


def test_dragon_transform_by_index_and_by_name(vg):
    vehicle, gcs = vg
    poses = sorted(vehicle.handler.poses)
    ack, _ = gcs.command(vehicle, d.MAV_CMD_DRAGON_TRANSFORM, poses.index("transformed"), 4.0)
    assert ack.result == MAV_RESULT_ACCEPTED and vehicle.handler.calls[-1] == ("transform", "transformed", 4.0)
    gcs.mav.dragon_transform_request_send(1, 1, b"straight", 0.0)
    ack = gcs.wait(vehicle, "COMMAND_ACK", lambda m: m.command == d.MAV_CMD_DRAGON_TRANSFORM)
    assert ack.result == MAV_RESULT_ACCEPTED and vehicle.handler.calls[-1] == ("transform", "straight", 0.0)
    calls = len(vehicle.handler.calls)
    mark = gcs.mark()
    gcs.mav.dragon_transform_request_send(1, 1, b"pretzel", 0.0)
    ack = gcs.wait(vehicle, "COMMAND_ACK", lambda m: m.command == d.MAV_CMD_DRAGON_TRANSFORM)
    assert ack.result == MAV_RESULT_DENIED and len(vehicle.handler.calls) == calls
    gcs.wait(vehicle, "STATUSTEXT", lambda m: "unknown pose 'pretzel'" in m.text, since=mark)


def test_grasp_release_manipulate(vg):
    vehicle, gcs = vg
    assert gcs.command(vehicle, d.MAV_CMD_DRAGON_GRASP, 12.5)[0].result == MAV_RESULT_ACCEPTED
    assert gcs.command(vehicle, d.MAV_CMD_DRAGON_RELEASE)[0].result == MAV_RESULT_ACCEPTED
    # goal north 1.15, east 0.07, NED heading pi/2 (ENU yaw 0), bottom contact: arrives in ENU
    assert gcs.command(vehicle, d.MAV_CMD_DRAGON_MANIPULATE, 1, 1.15, 0.07, math.pi / 2, 1)[0].result \
        == MAV_RESULT_ACCEPTED
    assert gcs.command(vehicle, d.MAV_CMD_DRAGON_MANIPULATE, 0)[0].result == MAV_RESULT_ACCEPTED
    assert vehicle.handler.calls[:2] == [("grasp", 12.5), ("release",)]
    start = vehicle.handler.calls[2]
    assert start[:2] == ("manipulate", True) and start[2] == pytest.approx((0.07, 1.15)) and start[4] == 1
    assert start[3] == pytest.approx(0.0, abs=1e-6)
    assert vehicle.handler.calls[3:] == [("manipulate", False)]
    # a goal that is not finite or a contact style that does not exist is refused before the handler sees it
    n = len(vehicle.handler.calls)
    for params in ((1, math.nan, 0.0), (1, 0.0, math.inf), (1, 1.0, 0.0, 0.0, 2)):
        assert gcs.command(vehicle, d.MAV_CMD_DRAGON_MANIPULATE, *params)[0].result == MAV_RESULT_DENIED
    assert len(vehicle.handler.calls) == n


def test_servo_torque_reaches_the_commander_with_which_servos(vg):
    vehicle, gcs = vg
    for params in ((0,), (0, 1), (1, 2), (1, math.nan)):
        assert gcs.command(vehicle, d.MAV_CMD_DRAGON_SERVO_TORQUE, *params)[0].result == MAV_RESULT_ACCEPTED
    assert vehicle.handler.calls == [("servo_torque", False, True, True), ("servo_torque", False, True, False),
                                     ("servo_torque", True, False, True), ("servo_torque", True, True, True)]


def test_position_target_and_reposition_arrive_in_enu(vg):
    vehicle, gcs = vg
    ignore_vel_acc = 0b110111111000 & ~d.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    gcs.mav.set_position_target_local_ned_send(0, 1, 1, d.MAV_FRAME_LOCAL_NED, ignore_vel_acc,
                                               1.0, 2.0, -3.0, 0, 0, 0, 0, 0, 0, 0.0, 0)
    gcs.pump(vehicle, lambda ms: any(c[0] == "hold" for c in vehicle.handler.calls))
    name, x, y, z, yaw = vehicle.handler.calls[-1]
    assert (x, y, z) == pytest.approx((2.0, 1.0, 3.0)) and yaw == pytest.approx(math.pi / 2)  # north = ENU +90 deg
    gcs.mav.command_int_send(1, 1, d.MAV_FRAME_LOCAL_NED, d.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, math.nan,
                             int(0.5e4), int(-1.5e4), -2.0)
    ack = gcs.wait(vehicle, "COMMAND_ACK", lambda m: m.command == d.MAV_CMD_DO_REPOSITION)
    assert ack.result == MAV_RESULT_ACCEPTED
    name, x, y, z, yaw = vehicle.handler.calls[-1]
    assert (name, yaw) == ("hold", None) and (x, y, z) == pytest.approx((-1.5, 0.5, 2.0))
    ack, _ = gcs.command(vehicle, d.MAV_CMD_DO_REPOSITION, -1, 0, 0, math.nan, 1, 2, 3)
    assert ack.result == d.MAV_RESULT_COMMAND_INT_ONLY
    calls = len(vehicle.handler.calls)
    mark = gcs.mark()
    gcs.mav.set_position_target_local_ned_send(0, 1, 1, d.MAV_FRAME_BODY_FRD, ignore_vel_acc,
                                               1.0, 2.0, -3.0, 0, 0, 0, 0, 0, 0, 0.0, 0)
    gcs.wait(vehicle, "STATUSTEXT", lambda m: "Setpoint: frame" in m.text, since=mark)
    assert len(vehicle.handler.calls) == calls


def test_run_prearm_checks_reports_each_reason(vg):
    vehicle, gcs = vg
    vehicle.handler.prearm_reasons = ["mocap unhealthy", "battery low"]
    gcs.pump(vehicle, vehicle_time=0.2)  # the link reports new reasons on its own...
    ack, msgs = gcs.command(vehicle, d.MAV_CMD_RUN_PREARM_CHECKS)
    assert ack.result == MAV_RESULT_ACCEPTED
    msgs += gcs.pump(vehicle, vehicle_time=0.5)
    said = texts(gcs.received)
    assert said.count("PreArm: mocap unhealthy") >= 2 and said.count("PreArm: battery low") >= 2  # ...and on 401
