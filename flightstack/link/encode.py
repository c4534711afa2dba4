"""Telemetry -> MAVLink messages. The one place where internal ENU/FLU values become NED/FRD (via params.frames).

Each `encode_*` takes the encoder's MAVLink object (for its `*_encode` constructors) and a VehicleTelemetry and
returns one message; none of them sends anything. Integer fields are clamped to their wire range so odd telemetry
(negative counts, huge values) cannot make packing raise; unknown battery values use MAVLink's 'unknown' codes.
"""
from __future__ import annotations

import math

import numpy as np

from params import frames

from . import geo
from .dialect import mavlink as m
from .mission_protocol import encode_mission_current
from .modes import MAV_AUTOPILOT_GENERIC, FlightMode, heartbeat_base_mode, mode_properties, standard_mode
from .telemetry import VehicleTelemetry

UINT16_UNKNOWN = 65535
INT16_MAX = 32767
# ACTUATOR_OUTPUT_STATUS has 32 slots: ESC duties (per fan), then joint targets, then gimbal (roll, pitch) per link
ACTUATOR_SLOTS = 32


# ------------------------------------------------------------------------------------------- small conversions
def clamp_int(value, lo: int, hi: int) -> int:
    """`value` rounded to an int within [lo, hi]; NaN and non-numbers give lo."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return lo
    if not math.isfinite(v):
        return hi if v > 0 else lo
    return int(min(max(round(v), lo), hi))


def padded(values, n: int, fill: float = 0.0) -> list[float]:
    """First `n` entries of `values` as floats, padded with `fill`."""
    out = [float(v) for v in list(values)[:n]]
    return out + [fill] * (n - len(out))


def ned(v_enu) -> list[float]:
    """World vector ENU -> NED (frames.vec_enu_to_ned on floats)."""
    x, y, z = padded(v_enu, 3)
    return [y, x, -z]


def frd(v_flu) -> list[float]:
    """Body vector FLU -> FRD (frames.vec_flu_to_frd on floats)."""
    x, y, z = padded(v_flu, 3)
    return [x, -y, -z]


def heading_ned(yaw_enu: float) -> float:
    """ENU heading (from east, counter-clockwise) -> NED heading (from north, clockwise), wrapped to [-pi, pi)."""
    return float((math.pi / 2 - float(yaw_enu) + math.pi) % (2 * math.pi) - math.pi)


def heading_enu(yaw_ned: float) -> float:
    """Inverse of heading_ned (the map is its own inverse up to wrapping)."""
    return heading_ned(yaw_ned)


def attitude_ned_frd(q_enu_flu) -> tuple[tuple, tuple] | None:
    """(quaternion w,x,y,z FRD->NED, roll/pitch/yaw) of a FLU->ENU quaternion; None if it is not a rotation.

    What frames.rot_to_quat / rpy_from_rot of frames.rot_enu_flu_to_ned_frd(frames.quat_to_rot(q / |q|)) give,
    on Python floats (the numpy form cost ~40 us per ATTITUDE / ATTITUDE_QUATERNION; tests compare): the norms
    as np.linalg.norm takes them (sqrt of numpy's dot), the frame change as the signed permutation it is, the
    same quaternion and angle operations (the angles through numpy's own arcsin / arctan2)."""
    q = np.asarray(padded(q_enu_flu, 4), dtype=float)
    norm = math.sqrt(float(q.dot(q)))
    if not math.isfinite(norm) or norm < 1e-9:
        return None
    q = q / norm
    w, x, y, z = (q / math.sqrt(float(q.dot(q)))).tolist()       # quat_to_rot normalises once more
    r00, r01, r02 = 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)
    r10, r11, r12 = 2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)
    r20, r21, r22 = 2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)
    rows = ((r00, r01, r02), (r10, r11, r12), (r20, r21, r22))
    if 0.0 in rows[0] or 0.0 in rows[1] or 0.0 in rows[2]:
        # the matrix product's signed zeros (+-0 sums) are not the permutation's, and atan2 tells them apart
        R = tuple(map(tuple, frames.rot_enu_flu_to_ned_frd(np.array(rows)).tolist()))
    else:   # ENU <- NED swap on the left, FLU <- FRD sign flip on the right: R' = P R F, exactly
        R = ((r10, -r11, -r12), (r00, -r01, -r02), (-r20, r21, r22))
    pitch = float(np.arcsin(min(max(-R[2][0], -1.0), 1.0)))      # np.clip: max then min, as here
    rpy = (float(np.arctan2(R[2][1], R[2][2])), pitch, float(np.arctan2(R[1][0], R[0][0])))
    return _rot_to_quat(R), rpy


def _rot_to_quat(R) -> tuple[float, float, float, float]:
    """params.rotation.rot_to_quat_floats for a nested tuple (the same operations)."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = R
    tr = a00 + a11 + a22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x, y, z = 0.25 * s, (a21 - a12) / s, (a02 - a20) / s, (a10 - a01) / s
    elif a00 > a11 and a00 > a22:
        s = 2.0 * math.sqrt(1.0 + a00 - a11 - a22)
        w, x, y, z = (a21 - a12) / s, 0.25 * s, (a01 + a10) / s, (a02 + a20) / s
    elif a11 > a22:
        s = 2.0 * math.sqrt(1.0 + a11 - a00 - a22)
        w, x, y, z = (a02 - a20) / s, (a01 + a10) / s, 0.25 * s, (a12 + a21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + a22 - a00 - a11)
        w, x, y, z = (a10 - a01) / s, (a02 + a20) / s, (a12 + a21) / s, 0.25 * s
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if w < 0.0:
        n = -n
    return (w / n, x / n, y / n, z / n)


def time_boot_ms(t: VehicleTelemetry) -> int:
    return clamp_int(t.time_boot_s * 1e3, 0, 2 ** 32 - 1)


def time_usec(t: VehicleTelemetry) -> int:
    return clamp_int(t.time_boot_s * 1e6, 0, 2 ** 63 - 1)


def name_bytes(text: str, size: int) -> bytes:
    """ASCII bytes of `text` cut to a char[size] field."""
    return str(text).encode("ascii", "replace")[:size]


# ------------------------------------------------------------------------------------------- standard messages
def encode_heartbeat(mav, t: VehicleTelemetry, mav_type: int):
    return mav.heartbeat_encode(mav_type, MAV_AUTOPILOT_GENERIC, heartbeat_base_mode(bool(t.armed)),
                                clamp_int(t.custom_mode, 0, 2 ** 32 - 1), clamp_int(t.system_status, 0, 8))


def encode_current_mode(mav, t: VehicleTelemetry):
    """CURRENT_MODE (standard modes): the standard mode of our custom mode, the custom mode, intended mode unknown."""
    custom = clamp_int(t.custom_mode, 0, 2 ** 32 - 1)
    return mav.current_mode_encode(standard_mode(custom), custom, 0)


def encode_available_modes(mav) -> list:
    """AVAILABLE_MODES for every mode, in custom_mode order (mode_index from 1)."""
    modes = list(FlightMode)
    return [mav.available_modes_encode(len(modes), k + 1, standard_mode(int(mode)), int(mode), mode_properties(mode),
                                       mode.name.encode()) for k, mode in enumerate(modes)]


def sensor_bits(t: VehicleTelemetry) -> tuple[int, int, int]:
    """SYS_STATUS (present, enabled, health) bitmasks from the health flags (None = subsystem not present)."""
    present = enabled = health = 0
    subsystems = (
        (m.MAV_SYS_STATUS_SENSOR_3D_GYRO | m.MAV_SYS_STATUS_SENSOR_3D_ACCEL, t.imu_healthy),
        (m.MAV_SYS_STATUS_SENSOR_VISION_POSITION | m.MAV_SYS_STATUS_SENSOR_EXTERNAL_GROUND_TRUTH, t.mocap_healthy),
        (m.MAV_SYS_STATUS_AHRS, t.estimator_healthy),
        (m.MAV_SYS_STATUS_SENSOR_PROPULSION, t.servos_healthy),
        (m.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS, t.escs_healthy),
        (m.MAV_SYS_STATUS_SENSOR_BATTERY, t.battery_healthy),
        (m.MAV_SYS_STATUS_LOGGING, t.logging_healthy),
    )
    for bits, ok in subsystems:
        if ok is not None:
            present |= bits
            enabled |= bits
            health |= bits if ok else 0
    control = (m.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | m.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
               | m.MAV_SYS_STATUS_SENSOR_YAW_POSITION | m.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
               | m.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL)
    present |= control
    health |= control
    enabled |= control if t.armed else 0
    # geofence: health means "not breached", set also without a fence (as ArduPilot does), else ground stations
    # such as MAVProxy announce a breach
    fence = m.MAV_SYS_STATUS_GEOFENCE
    if t.geofence_ok is not None:
        present |= fence
        enabled |= fence
    health |= fence if t.geofence_ok is not False else 0
    # QGC shows "ready to fly" from PREARM_CHECK in health; the spec says it is always healthy when armed
    prearm = m.MAV_SYS_STATUS_PREARM_CHECK
    present |= prearm
    enabled |= prearm
    health |= prearm if (t.prearm_ok or t.armed) else 0
    return present, enabled, health


def encode_sys_status(mav, t: VehicleTelemetry, errors_comm: int = 0):
    present, enabled, health = sensor_bits(t)
    volt = t.battery_voltage_v
    mv = UINT16_UNKNOWN if not math.isfinite(volt) else clamp_int(volt * 1e3, 0, UINT16_UNKNOWN - 1)
    ca = -1 if not math.isfinite(t.battery_current_a) else clamp_int(t.battery_current_a * 100, -1, INT16_MAX)
    rem = -1 if not math.isfinite(t.battery_remaining) else clamp_int(t.battery_remaining * 100, 0, 100)
    return mav.sys_status_encode(present, enabled, health, clamp_int(t.load * 1000, 0, 1000), mv, ca, rem,
                                 0, clamp_int(errors_comm, 0, 65535), 0, 0, 0, 0)


def encode_battery_status(mav, t: VehicleTelemetry):
    volt = t.battery_voltage_v
    # pack voltage in cell 0, the rest 'unknown' (what the spec asks when cells are not measured)
    cells = [UINT16_UNKNOWN] * 10
    if math.isfinite(volt):
        cells[0] = clamp_int(volt * 1e3, 0, UINT16_UNKNOWN - 1)
    ca = -1 if not math.isfinite(t.battery_current_a) else clamp_int(t.battery_current_a * 100, -1, INT16_MAX)
    mah = -1 if not math.isfinite(t.battery_consumed_mah) else clamp_int(t.battery_consumed_mah, 0, 2 ** 31 - 1)
    rem = -1 if not math.isfinite(t.battery_remaining) else clamp_int(t.battery_remaining * 100, 0, 100)
    if t.battery_healthy is None:
        state = m.MAV_BATTERY_CHARGE_STATE_UNDEFINED
    else:
        state = m.MAV_BATTERY_CHARGE_STATE_OK if t.battery_healthy else m.MAV_BATTERY_CHARGE_STATE_UNHEALTHY
    return mav.battery_status_encode(0, m.MAV_BATTERY_FUNCTION_ALL, m.MAV_BATTERY_TYPE_LIPO, INT16_MAX, cells,
                                     ca, mah, -1, rem, 0, state)


def encode_attitude(mav, t: VehicleTelemetry):
    att = attitude_ned_frd(t.attitude_q)
    rpy = att[1] if att is not None else [math.nan] * 3
    p, q, r = frd(t.body_rates_flu)
    return mav.attitude_encode(time_boot_ms(t), float(rpy[0]), float(rpy[1]), float(rpy[2]), p, q, r)


def encode_attitude_quaternion(mav, t: VehicleTelemetry):
    att = attitude_ned_frd(t.attitude_q)
    qn = att[0] if att is not None else [math.nan] * 4
    p, q, r = frd(t.body_rates_flu)
    return mav.attitude_quaternion_encode(time_boot_ms(t), *(float(x) for x in qn), p, q, r)


def encode_local_position_ned(mav, t: VehicleTelemetry):
    x, y, z = ned(t.cog_position_enu)
    vx, vy, vz = ned(t.velocity_enu)
    return mav.local_position_ned_encode(time_boot_ms(t), x, y, z, vx, vy, vz)


POSITION_TARGET_MASK = (m.POSITION_TARGET_TYPEMASK_VX_IGNORE | m.POSITION_TARGET_TYPEMASK_VY_IGNORE
                        | m.POSITION_TARGET_TYPEMASK_VZ_IGNORE | m.POSITION_TARGET_TYPEMASK_AX_IGNORE
                        | m.POSITION_TARGET_TYPEMASK_AY_IGNORE | m.POSITION_TARGET_TYPEMASK_AZ_IGNORE
                        | m.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE)


def encode_position_target_local_ned(mav, t: VehicleTelemetry):
    x, y, z = ned(t.cog_target_enu)
    return mav.position_target_local_ned_encode(time_boot_ms(t), m.MAV_FRAME_LOCAL_NED, POSITION_TARGET_MASK,
                                                x, y, z, 0, 0, 0, 0, 0, 0, heading_ned(t.yaw_target), 0)


def encode_extended_sys_state(mav, t: VehicleTelemetry):
    return mav.extended_sys_state_encode(m.MAV_VTOL_STATE_UNDEFINED, clamp_int(t.landed_state, 0, 4))


def actuator_outputs(t: VehicleTelemetry) -> list[float]:
    """The ACTUATOR_OUTPUT_STATUS layout: ESC duty per fan, joint targets (rad), gimbal roll/pitch per link (rad)."""
    gimbals = []
    for phi, theta in zip(t.gimbal_phi, t.gimbal_theta):
        gimbals += [float(phi), float(theta)]
    values = [float(v) for v in t.esc_duty] + [float(v) for v in t.joint_q_target] + gimbals
    return values[:ACTUATOR_SLOTS]


def encode_actuator_output_status(mav, t: VehicleTelemetry):
    values = actuator_outputs(t)
    active = (1 << len(values)) - 1
    return mav.actuator_output_status_encode(time_usec(t), active, padded(values, ACTUATOR_SLOTS))


def encode_home_position(mav, t: VehicleTelemetry):
    """HOME_POSITION: local NED, and latitude/longitude/altitude of that point about the local frame's geodetic
    origin (flightstack.link.geo), so map-based planners place home where missions in global frames expect it."""
    x, y, z = ned(t.home_position_enu if t.home_position_enu is not None else (0.0, 0.0, 0.0))
    lat, lon = geo.reproject(x, y)
    alt_mm = int(round((geo.ORIGIN_ALT_M - z) * 1000.0))
    return mav.home_position_encode(int(round(lat * 1e7)), int(round(lon * 1e7)), alt_mm, x, y, z,
                                    [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, time_usec(t))


# ------------------------------------------------------------------------------------------- dialect messages
def encode_control_status(mav, t: VehicleTelemetry):
    n = min(len(t.rotor_thrust), 8)
    wrench = padded(t.wrench_des, 6)
    return mav.dragon_control_status_encode(
        time_usec(t), clamp_int(t.method, 0, 255), clamp_int(t.alloc_branch, 0, 255), n,
        clamp_int(t.alloc_iterations, 0, 255), clamp_int(t.alloc_iterations_refined, 0, 255),
        float(t.alloc_residual), float(t.f_min), float(t.tau_min), float(t.f_min_fixed_roll),
        float(t.tau_min_fixed_roll), padded(t.rotor_thrust, 8), padded(t.gimbal_phi, 8), padded(t.gimbal_theta, 8),
        ned(t.pos_error_enu), frd(t.att_error_flu), ned(t.cog_target_enu), heading_ned(t.yaw_target),
        frd(wrench[:3]) + frd(wrench[3:]), float(t.s2_withheld), float(t.s2_joint_load), float(t.sing_offset),
        clamp_int(t.sing_rotor, -1, 127))


def encode_joint_status(mav, t: VehicleTelemetry):
    return mav.dragon_joint_status_encode(
        time_usec(t), min(len(t.joint_q), 12), name_bytes(t.pose_name, 16), padded(t.joint_q, 12),
        padded(t.joint_q_target, 12), padded(t.joint_torque, 12), padded(t.joint_torque_static, 12),
        clamp_int(t.servo_torque_off, 0, 3))


def encode_loop_status(mav, t: VehicleTelemetry):
    u32, u64 = 2 ** 32 - 1, 2 ** 64 - 1
    return mav.dragon_loop_status_encode(
        time_usec(t), float(t.loop_rate_hz), clamp_int(t.loop_ticks, 0, u32), clamp_int(t.loop_long_loops, 0, u32),
        clamp_int(t.loop_overruns, 0, u32), float(t.tick_us_p50), float(t.tick_us_p99), float(t.tick_us_max),
        clamp_int(t.ticks_total, 0, u64), clamp_int(t.overruns_total, 0, u64))


def encode_wrench_estimate(mav, t: VehicleTelemetry):
    return mav.dragon_wrench_estimate_encode(time_usec(t), ned(t.ext_force_enu), frd(t.ext_torque_flu),
                                             float(t.object_mass_est))


def encode_grasp_status(mav, t: VehicleTelemetry):
    return mav.dragon_grasp_status_encode(time_usec(t), clamp_int(t.grasp_phase, 0, 255),
                                          float(t.grasp_contact_force), padded(t.grasp_internal_force_norm, 8),
                                          float(t.grasp_object_mass), 1 if t.grasp_contact else 0,
                                          padded(t.grasp_tau_planned, 8), padded(t.grasp_tau_joint_only, 8),
                                          padded(t.grasp_tau_measured, 8), ned(t.grasp_object_position_enu))


def encode_manipulation_status(mav, t: VehicleTelemetry):
    g = t.manip_goal_enu
    return mav.dragon_manipulation_status_encode(time_usec(t), clamp_int(t.manip_phase, 0, 255),
                                                 ned(t.manip_object_position_enu), heading_ned(t.manip_object_yaw),
                                                 ned(t.manip_ee_target_enu), ned(t.manip_model_force_enu),
                                                 float(t.manip_e_r), float(t.manip_e_psi),
                                                 [float(g[1]), float(g[0])], heading_ned(t.manip_goal_yaw),
                                                 float(t.manip_qp_us_p50), float(t.manip_qp_us_p99),
                                                 clamp_int(t.manip_qp_failures, 0, 65535),
                                                 clamp_int(t.manip_contact_lost, 0, 255),
                                                 clamp_int(t.manip_object_feedback, 0, 1), ned(t.manip_ee_position_enu))


# message id -> encoder(mav, telemetry): everything that can be streamed or sent on MAV_CMD_REQUEST_MESSAGE
TELEMETRY_ENCODERS = {
    m.MAVLINK_MSG_ID_SYS_STATUS: encode_sys_status,
    m.MAVLINK_MSG_ID_ATTITUDE: encode_attitude,
    m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: encode_attitude_quaternion,
    m.MAVLINK_MSG_ID_LOCAL_POSITION_NED: encode_local_position_ned,
    m.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: encode_position_target_local_ned,
    m.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: encode_extended_sys_state,
    m.MAVLINK_MSG_ID_BATTERY_STATUS: encode_battery_status,
    m.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: encode_actuator_output_status,
    m.MAVLINK_MSG_ID_HOME_POSITION: encode_home_position,
    m.MAVLINK_MSG_ID_DRAGON_CONTROL_STATUS: encode_control_status,
    m.MAVLINK_MSG_ID_DRAGON_JOINT_STATUS: encode_joint_status,
    m.MAVLINK_MSG_ID_DRAGON_LOOP_STATUS: encode_loop_status,
    m.MAVLINK_MSG_ID_DRAGON_WRENCH_ESTIMATE: encode_wrench_estimate,
    m.MAVLINK_MSG_ID_DRAGON_GRASP_STATUS: encode_grasp_status,
    m.MAVLINK_MSG_ID_DRAGON_MANIPULATION_STATUS: encode_manipulation_status,
    m.MAVLINK_MSG_ID_MISSION_CURRENT: encode_mission_current,
    m.MAVLINK_MSG_ID_CURRENT_MODE: encode_current_mode,
}

# default stream rates in Hz (0 = only on request); SET_MESSAGE_INTERVAL changes them at run time
DEFAULT_STREAM_HZ = {
    m.MAVLINK_MSG_ID_SYS_STATUS: 2.0,
    m.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    m.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    m.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 4.0,
    m.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    m.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    m.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 4.0,
    m.MAVLINK_MSG_ID_HOME_POSITION: 0.2,
    m.MAVLINK_MSG_ID_DRAGON_CONTROL_STATUS: 5.0,
    m.MAVLINK_MSG_ID_DRAGON_JOINT_STATUS: 5.0,
    m.MAVLINK_MSG_ID_DRAGON_LOOP_STATUS: 1.0,
    m.MAVLINK_MSG_ID_DRAGON_WRENCH_ESTIMATE: 2.0,
    m.MAVLINK_MSG_ID_DRAGON_GRASP_STATUS: 1.0,
    m.MAVLINK_MSG_ID_DRAGON_MANIPULATION_STATUS: 1.0,
    m.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    m.MAVLINK_MSG_ID_CURRENT_MODE: 0.5,          # the standard's nominal rate; also sent at every mode change
}


def encode_autopilot_version(mav, sw_version: tuple[int, int, int], uid: int = 0):
    """AUTOPILOT_VERSION: MAVLink 2, COMMAND_INT, local position targets; parameters are all REAL32, for which the
    C-cast and byte-wise encodings coincide (we advertise C_CAST as MAVProxy/pymavlink assume for GENERIC)."""
    caps = (m.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | m.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | m.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | m.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
    major, minor, patch = (clamp_int(v, 0, 255) for v in sw_version)
    flight_sw = (major << 24) | (minor << 16) | (patch << 8) | m.FIRMWARE_VERSION_TYPE_DEV
    return mav.autopilot_version_encode(caps, flight_sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
                                        clamp_int(uid, 0, 2 ** 64 - 1))
