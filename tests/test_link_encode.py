"""Telemetry encoders: ENU/FLU -> NED/FRD at the boundary, checked against hand-derived cases, pymavlink's own
quaternion maths and a vector-rotation oracle; unknown-value codes; flight-mode numbers and pymavlink's mode map."""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from pymavlink.quaternion import Quaternion

from flightstack.link import (
    FlightMode,
    VehicleTelemetry,
    encode as e,
    heartbeat_base_mode,
    mode_name,
    mode_number,
    modes,
)
from flightstack.link.dialect import PacketEncoder, mavlink as d, parse_datagram
from flightstack.link.streams import StreamSchedule


def wire(encoder_fn, *args):
    """Encode, pack and decode again with pymavlink's parser: what a ground station sees."""
    enc = PacketEncoder(1, 1)
    (msg,) = parse_datagram(enc.pack(encoder_fn(enc.mav, *args)))
    return msg


def axis_quat(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return (math.cos(angle / 2), *(math.sin(angle / 2) * axis))


def qmul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)


def rotate(q, v):
    """v rotated by unit quaternion q (q v q*), written out independently of params.frames."""
    w, x, y, z = q
    return np.array(qmul(qmul(q, (0.0, *v)), (w, -x, -y, -z))[1:])


# ------------------------------------------------------------------------------------------- attitude
@pytest.mark.parametrize("q_enu, rpy_ned", [
    (axis_quat([0, 0, 1], 0.3), (0.0, 0.0, math.pi / 2 - 0.3)),   # nose turned 0.3 rad from east towards north
    (axis_quat([1, 0, 0], 0.2), (0.2, 0.0, math.pi / 2)),         # left side up = right wing down = +roll
    (axis_quat([0, 1, 0], 0.2), (0.0, -0.2, math.pi / 2)),        # +rotation about y-left puts the nose down
])
def test_attitude_hand_derived_cases(q_enu, rpy_ned):
    msg = wire(e.encode_attitude, VehicleTelemetry(attitude_q=q_enu, body_rates_flu=(0.1, 0.2, 0.3)))
    assert (msg.roll, msg.pitch, msg.yaw) == pytest.approx(rpy_ned, abs=1e-6)
    assert (msg.rollspeed, msg.pitchspeed, msg.yawspeed) == pytest.approx((0.1, -0.2, -0.3))


unit_quats = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1)


@settings(max_examples=100, deadline=None)
@given(unit_quats)
def test_attitude_quaternion_maps_body_axes_like_the_frame_swap(q):
    q = tuple(np.asarray(q) / np.linalg.norm(q))
    t = VehicleTelemetry(attitude_q=q)
    mq = wire(e.encode_attitude_quaternion, t)
    q_ned = (mq.q1, mq.q2, mq.q3, mq.q4)
    for body_flu in np.eye(3):
        world_enu = rotate(q, body_flu)
        body_frd = body_flu * [1, -1, -1]
        expected_ned = np.array([world_enu[1], world_enu[0], -world_enu[2]])
        assert rotate(q_ned, body_frd) == pytest.approx(expected_ned, abs=1e-5)
    # ATTITUDE's Euler angles agree with pymavlink's own quaternion -> Euler conversion
    att = wire(e.encode_attitude, t)
    roll, pitch, yaw = Quaternion(list(q_ned)).euler
    if abs(pitch) < 1.4:  # away from the gimbal-lock singularity
        for got, want in zip((att.roll, att.pitch, att.yaw), (roll, pitch, yaw)):
            assert abs((got - want + math.pi) % (2 * math.pi) - math.pi) < 1e-4  # equal as angles


def test_invalid_quaternion_gives_nan_attitude_not_an_exception():
    att = wire(e.encode_attitude, VehicleTelemetry(attitude_q=(0, 0, 0, 0)))
    assert math.isnan(att.roll) and math.isnan(att.yaw)


# ------------------------------------------------------------------------------------------- position
def test_local_position_and_target_are_ned():
    t = VehicleTelemetry(cog_position_enu=(1.0, 2.0, 3.0), velocity_enu=(0.1, -0.2, 0.3),
                         cog_target_enu=(4.0, 5.0, 6.0), yaw_target=0.0)
    lp = wire(e.encode_local_position_ned, t)
    assert (lp.x, lp.y, lp.z, lp.vx, lp.vy, lp.vz) == pytest.approx((2, 1, -3, -0.2, 0.1, -0.3))
    pt = wire(e.encode_position_target_local_ned, t)
    assert (pt.x, pt.y, pt.z) == pytest.approx((5, 4, -6)) and pt.yaw == pytest.approx(math.pi / 2)
    assert pt.coordinate_frame == d.MAV_FRAME_LOCAL_NED
    assert not pt.type_mask & (d.POSITION_TARGET_TYPEMASK_X_IGNORE | d.POSITION_TARGET_TYPEMASK_YAW_IGNORE)
    assert pt.type_mask & d.POSITION_TARGET_TYPEMASK_VX_IGNORE


@pytest.mark.parametrize("yaw_enu, yaw_ned", [(0.0, math.pi / 2), (math.pi / 2, 0.0), (math.pi, -math.pi / 2),
                                              (-math.pi / 2, -math.pi), (0.3, math.pi / 2 - 0.3)])
def test_heading_conversion(yaw_enu, yaw_ned):
    assert e.heading_ned(yaw_enu) == pytest.approx(yaw_ned)
    assert e.heading_ned(e.heading_enu(yaw_ned)) == pytest.approx(yaw_ned)


# ------------------------------------------------------------------------------------------- status
def test_sys_status_bits_load_and_battery():
    t = VehicleTelemetry(load=0.37, prearm_ok=False, mocap_healthy=False, logging_healthy=None,
                         battery_voltage_v=24.5, battery_current_a=12.3, battery_remaining=0.8)
    s = wire(e.encode_sys_status, t, 7)
    prearm, vision = d.MAV_SYS_STATUS_PREARM_CHECK, d.MAV_SYS_STATUS_SENSOR_VISION_POSITION
    assert s.onboard_control_sensors_present & prearm and s.onboard_control_sensors_enabled & prearm
    assert not s.onboard_control_sensors_health & prearm
    assert s.onboard_control_sensors_enabled & vision and not s.onboard_control_sensors_health & vision
    assert not s.onboard_control_sensors_present & d.MAV_SYS_STATUS_LOGGING
    assert s.onboard_control_sensors_health & d.MAV_SYS_STATUS_SENSOR_3D_GYRO
    assert (s.load, s.voltage_battery, s.current_battery, s.battery_remaining, s.errors_comm) == \
        (370, 24500, 1230, 80, 7)
    ready = wire(e.encode_sys_status, VehicleTelemetry(prearm_ok=True))
    assert ready.onboard_control_sensors_health & prearm
    assert (ready.voltage_battery, ready.current_battery, ready.battery_remaining) == (65535, -1, -1)  # unknown
    fence = d.MAV_SYS_STATUS_GEOFENCE
    assert not ready.onboard_control_sensors_present & fence and ready.onboard_control_sensors_health & fence
    breached = wire(e.encode_sys_status, VehicleTelemetry(geofence_ok=False))
    assert breached.onboard_control_sensors_enabled & fence and not breached.onboard_control_sensors_health & fence
    armed = wire(e.encode_sys_status, VehicleTelemetry(armed=True, prearm_ok=False))
    assert armed.onboard_control_sensors_health & prearm  # "always healthy when armed"
    assert armed.onboard_control_sensors_enabled & d.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION


def test_battery_status_and_extended_state():
    b = wire(e.encode_battery_status, VehicleTelemetry(battery_voltage_v=24.5, battery_remaining=0.5))
    assert b.voltages[0] == 24500 and set(b.voltages[1:]) == {65535}
    assert (b.battery_remaining, b.current_battery, b.charge_state) == (50, -1, d.MAV_BATTERY_CHARGE_STATE_OK)
    bad = wire(e.encode_battery_status, VehicleTelemetry(battery_healthy=False))
    assert bad.voltages[0] == 65535 and bad.charge_state == d.MAV_BATTERY_CHARGE_STATE_UNHEALTHY
    x = wire(e.encode_extended_sys_state, VehicleTelemetry(landed_state=d.MAV_LANDED_STATE_IN_AIR))
    assert x.landed_state == d.MAV_LANDED_STATE_IN_AIR


def test_heartbeat_fields():
    hb = wire(e.encode_heartbeat, VehicleTelemetry(armed=True, custom_mode=FlightMode.HOVER, system_status=4),
              modes.VEHICLE_MAV_TYPE)
    assert (hb.type, hb.autopilot, hb.custom_mode, hb.system_status) == \
        (d.MAV_TYPE_GENERIC_MULTIROTOR, d.MAV_AUTOPILOT_GENERIC, FlightMode.HOVER, d.MAV_STATE_ACTIVE)
    assert hb.base_mode == d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | d.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1 and hb.get_header().mlen > 0


def test_actuator_output_layout():
    t = VehicleTelemetry(esc_duty=[0.6] * 8, joint_q_target=[0.1 * i for i in range(6)],
                         gimbal_phi=[1.0, 2.0, 3.0, 4.0], gimbal_theta=[-1.0, -2.0, -3.0, -4.0])
    a = wire(e.encode_actuator_output_status, t)
    assert a.active == (1 << 22) - 1
    assert a.actuator[:8] == pytest.approx([0.6] * 8)
    assert a.actuator[8:14] == pytest.approx([0.1 * i for i in range(6)])
    assert a.actuator[14:22] == pytest.approx([1, -1, 2, -2, 3, -3, 4, -4])
    assert a.actuator[22:] == [0.0] * 10


# ------------------------------------------------------------------------------------------- dialect messages
def test_control_status_frames_and_padding():
    t = VehicleTelemetry(rotor_thrust=[10.0, 11.0, 12.0, 13.0], gimbal_phi=[0.1] * 4, gimbal_theta=[0.2] * 4,
                         pos_error_enu=(1.0, 2.0, 3.0), att_error_flu=(0.1, 0.2, 0.3), cog_target_enu=(4.0, 5.0, 6.0),
                         yaw_target=math.pi / 2, wrench_des=(1.0, 2.0, 3.0, 0.4, 0.5, 0.6), f_min=5.5,
                         alloc_iterations=3, alloc_branch=1 | 8, alloc_residual=1e-3, method=1)
    c = wire(e.encode_control_status, t)
    assert c.n_rotors == 4 and c.thrust == pytest.approx([10, 11, 12, 13, 0, 0, 0, 0])
    assert c.pos_error == pytest.approx([2, 1, -3]) and c.att_error == pytest.approx([0.1, -0.2, -0.3])
    assert c.cog_target == pytest.approx([5, 4, -6]) and c.yaw_target == pytest.approx(0.0)
    assert c.wrench_des == pytest.approx([1, -2, -3, 0.4, -0.5, -0.6])
    assert (c.iterations, c.branch, c.method, c.f_min) == (3, 9, 1, pytest.approx(5.5))
    # the extensions' defaults: nothing withheld, no joint load, no offset, no rotor to offset
    assert (c.s2_withheld, c.s2_joint_load, c.sing_offset, c.sing_rotor) == (0.0, 0.0, 0.0, -1)


def test_control_status_extensions_carry_stage2_and_avoidance():
    t = VehicleTelemetry(rotor_thrust=[10.0] * 4, s2_withheld=0.25, s2_joint_load=1.5, sing_offset=-2.36, sing_rotor=1)
    c = wire(e.encode_control_status, t)
    assert (c.s2_withheld, c.s2_joint_load, c.sing_rotor) == (0.25, 1.5, 1)
    assert c.sing_offset == pytest.approx(-2.36, abs=1e-6)
    # an out-of-range index is clamped to the int8 field, not wrapped into another rotor
    assert wire(e.encode_control_status, VehicleTelemetry(sing_rotor=300)).sing_rotor == 127
    assert wire(e.encode_control_status, VehicleTelemetry(sing_rotor=-7)).sing_rotor == -1


def test_joint_wrench_grasp_manipulation_loop():
    j = wire(e.encode_joint_status, VehicleTelemetry(joint_q=[0, 1.57, 0, 1.57, 0, 1.57], pose_name="normal"))
    assert (j.n_joints, j.pose) == (6, "normal") and j.q[:6] == pytest.approx([0, 1.57, 0, 1.57, 0, 1.57])
    w = wire(e.encode_wrench_estimate, VehicleTelemetry(ext_force_enu=(1, 2, 3), ext_torque_flu=(4, 5, 6)))
    assert w.force == pytest.approx([2, 1, -3]) and w.torque == pytest.approx([4, -5, -6])
    g = wire(e.encode_grasp_status, VehicleTelemetry(grasp_phase=3, grasp_internal_force_norm=[1.5] * 4))
    assert g.phase == 3 and g.internal_force_norm == pytest.approx([1.5] * 4 + [0] * 4)
    mp = wire(e.encode_manipulation_status, VehicleTelemetry(manip_object_position_enu=(1, 2, 3)))
    assert mp.object_position == pytest.approx([2, 1, -3])
    lp = wire(e.encode_loop_status, VehicleTelemetry(loop_ticks=400, ticks_total=-5, tick_us_p99=812.5))
    assert (lp.ticks, lp.ticks_total, lp.tick_us_p99) == (400, 0, 812.5)  # negative counts clamp to 0


odd_numbers = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10 ** 20, 10 ** 20))


@settings(max_examples=60, deadline=None)
@given(odd_numbers, odd_numbers, odd_numbers)
def test_odd_telemetry_values_never_make_an_encoder_raise(a, b, c):
    t = VehicleTelemetry(load=a, landed_state=b, alloc_iterations=c, battery_voltage_v=float(a),
                         battery_current_a=float(b), custom_mode=c, system_status=a, loop_ticks=b, grasp_phase=c,
                         time_boot_s=float(b) if math.isfinite(float(b)) else 0.0)
    enc = PacketEncoder(1, 1)
    for msg_id, fn in e.TELEMETRY_ENCODERS.items():
        assert parse_datagram(enc.pack(fn(enc.mav, t)))[0].get_msgId() == msg_id
    enc.pack(e.encode_heartbeat(enc.mav, t, 43))


# ------------------------------------------------------------------------------------------- modes
def test_mode_constants_match_the_dialect():
    assert modes.MAV_TYPE_GENERIC_MULTIROTOR == d.MAV_TYPE_GENERIC_MULTIROTOR
    assert modes.MAV_AUTOPILOT_GENERIC == d.MAV_AUTOPILOT_GENERIC
    assert modes.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED == d.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert modes.MAV_MODE_FLAG_SAFETY_ARMED == d.MAV_MODE_FLAG_SAFETY_ARMED
    assert heartbeat_base_mode(False) == 1 and heartbeat_base_mode(True) == 129


def test_mode_names_and_numbers():
    # numbers never change; new modes are appended
    assert [(m.name, int(m)) for m in FlightMode] == [
        ("DISARMED", 0), ("IDLE", 1), ("TAKEOFF", 2), ("HOVER", 3), ("TRANSFORM", 4), ("LAND", 5), ("GRASP", 6),
        ("MANIPULATE", 7), ("AUTO", 8), ("RTL", 9)]
    assert mode_number("hover") == FlightMode.HOVER and mode_name(FlightMode.LAND) == "LAND"
    assert mode_name(99) == "Mode(99)"
    with pytest.raises(ValueError, match="known: DISARMED"):
        mode_number("LOITER")
    assert modes.is_known_mode(3.0) and not modes.is_known_mode(3.5) and not modes.is_known_mode(float("nan"))


def test_pymavlink_reads_our_mode_map(tmp_path):
    path = modes.write_pymavlink_mode_map(tmp_path)
    assert json.loads(path.read_text()) == {"43": {str(int(m)): m.name for m in FlightMode}}
    probe = ("import os; os.environ['MAVLINK20']='1'; from pymavlink import mavutil; "
             "print(mavutil.mode_mapping_byname(43)['HOVER'], mavutil.mode_mapping_bynumber(43)[5])")
    env = dict(os.environ, HOME=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, timeout=60)
    assert out.stdout.split() == ["3", "LAND"], out.stderr


def test_mode_map_merges_and_refuses_to_clobber_a_broken_file(tmp_path):
    target = tmp_path / ".pymavlink" / "custom_mode_map.json"
    target.parent.mkdir()
    target.write_text(json.dumps({"2": {"0": "FOO"}}))
    modes.write_pymavlink_mode_map(tmp_path)
    merged = json.loads(target.read_text())
    assert merged["2"] == {"0": "FOO"} and merged["43"]["3"] == "HOVER"
    target.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        modes.write_pymavlink_mode_map(tmp_path)
    assert target.read_text() == "{not json"


# ------------------------------------------------------------------------------------------- stream schedule
def test_stream_schedule_rates_disable_default_and_stagger():
    sched = StreamSchedule({1: 10.0, 2: 10.0, 3: 2.0, 4: 0.0})
    counts = {1: 0, 2: 0, 3: 0, 4: 0}
    first_tick = {}
    for k in range(1, 1001):  # 10 s at 100 Hz
        for mid in sched.due(k * 0.01):
            counts[mid] += 1
            first_tick.setdefault(mid, k)
    assert abs(counts[1] - 100) <= 1 and abs(counts[3] - 20) <= 1 and counts[4] == 0
    assert first_tick[1] != first_tick[2]  # equal rates do not all fire in the same tick
    sched.set_interval_us(1, -1)
    sched.set_interval_us(3, 0)
    sched.set_interval_us(4, 200000)
    counts = {1: 0, 2: 0, 3: 0, 4: 0}
    for k in range(1001, 2001):
        for mid in sched.due(k * 0.01):
            counts[mid] += 1
    assert counts[1] == 0 and abs(counts[3] - 20) <= 1 and abs(counts[4] - 50) <= 1
    assert sched.interval_us(1) == -1 and sched.interval_us(4) == 200000 and sched.interval_us(99) == 0
    with pytest.raises(ValueError):
        sched.set_interval_us(99, 1000)
    with pytest.raises(ValueError):
        sched.set_interval_us(2, -7)


def test_stream_schedule_skips_missed_slots_instead_of_bursting():
    sched = StreamSchedule({1: 10.0})
    sched.due(0.0)
    sched.due(0.2)
    assert sched.due(5.0) == [1] and sched.due(5.01) == []
