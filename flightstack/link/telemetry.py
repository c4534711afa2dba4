"""VehicleTelemetry: one snapshot of everything the GCS link encodes, filled by the control loop once per tick.

All values are SI and in the internal frames: world ENU (z up), bodies FLU, quaternions (w, x, y, z) body -> world,
yaw as the ENU heading (radians from east, counter-clockwise). The link converts to NED/FRD exactly once, when
encoding. Every field has a safe default, so a loop may fill only what it knows; vectors accept any sequence or
numpy array. Per-rotor lists are in link order, joint lists in joint order [q1_pitch, q1_yaw, q2_pitch, ...].
NaN means "unknown" where a MAVLink field has an 'unknown' encoding (battery values, remaining charge).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

from .modes import FlightMode

Vec = Sequence[float]

# MAV_LANDED_STATE and MAV_STATE (common.xml)
LANDED_UNDEFINED, LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING = 0, 1, 2, 3, 4
MAV_STATE_BOOT, MAV_STATE_STANDBY, MAV_STATE_ACTIVE, MAV_STATE_CRITICAL, MAV_STATE_EMERGENCY = 1, 3, 4, 5, 6
# DRAGON_SERVO_TORQUE_OFF (dragon.xml): which servos are limp
SERVO_TORQUE_OFF_JOINTS, SERVO_TORQUE_OFF_GIMBALS = 1, 2

_NAN = float("nan")


def _zeros(n: int):
    return field(default_factory=lambda: (0.0,) * n)


@dataclass
class VehicleTelemetry:
    """Snapshot the link encodes (see the module docstring for frames and units)."""

    # --- identity and state (HEARTBEAT, SYS_STATUS, EXTENDED_SYS_STATE)
    time_boot_s: float = 0.0                   # vehicle clock since start (sim time in SITL)
    mode_name: str = FlightMode.DISARMED.name
    custom_mode: int = int(FlightMode.DISARMED)
    armed: bool = False
    landed_state: int = LANDED_ON_GROUND       # MAV_LANDED_STATE
    system_status: int = MAV_STATE_STANDBY     # MAV_STATE
    prearm_ok: bool = False
    prearm_reasons: list[str] = field(default_factory=list)  # e.g. ["mocap unhealthy"], reported as "PreArm: ..."
    load: float = 0.0                          # main-loop busy fraction 0..1 (SYS_STATUS.load is in d%)
    # sensor and subsystem health; None = not present on this vehicle
    imu_healthy: bool | None = True
    mocap_healthy: bool | None = True          # external pose (vision position + external ground truth bits)
    estimator_healthy: bool | None = True      # AHRS bit
    servos_healthy: bool | None = True         # joint and gimbal servo bus (reported as the propulsion bit)
    escs_healthy: bool | None = True           # motor outputs bit
    battery_healthy: bool | None = True
    logging_healthy: bool | None = None
    geofence_ok: bool | None = None            # None = no fence configured; False = breached

    # --- state estimate (ATTITUDE*, LOCAL_POSITION_NED)
    root_position_enu: Vec = _zeros(3)         # root link {L_1} origin
    cog_position_enu: Vec = _zeros(3)          # whole-body CoG: what LOCAL_POSITION_NED reports
    velocity_enu: Vec = _zeros(3)              # CoG velocity
    attitude_q: Vec = (1.0, 0.0, 0.0, 0.0)     # controlled body frame (CoG frame) FLU -> ENU, w x y z
    body_rates_flu: Vec = _zeros(3)

    # --- targets and errors (POSITION_TARGET_LOCAL_NED, DRAGON_CONTROL_STATUS)
    cog_target_enu: Vec = _zeros(3)
    yaw_target: float = 0.0                    # ENU heading
    pos_error_enu: Vec = _zeros(3)
    att_error_flu: Vec = _zeros(3)
    wrench_des: Vec = _zeros(6)                # force N, torque Nm in the CoG frame FLU

    # --- allocation (DRAGON_CONTROL_STATUS)
    method: int = 0                            # 0 proposed two-stage, 1 conventional
    alloc_branch: int = 0                      # DRAGON_ALLOC_BRANCH bitmask
    alloc_iterations: int = 0
    alloc_iterations_refined: int = 0
    alloc_residual: float = 0.0
    f_min: float = 0.0
    tau_min: float = 0.0
    f_min_fixed_roll: float = 0.0
    tau_min_fixed_roll: float = 0.0
    s2_withheld: float = 0.0                   # ||w_des - w_2|| of the bounded stage 2 (INFO_S2_WITHHELD)
    s2_joint_load: float = 0.0                 # Nm, the stage-2 increment's joint torques (INFO_S2_JOINT_LOAD)
    sing_offset: float = 0.0                   # rad, eq 86's roll offset (INFO_SING_OFFSET)
    sing_rotor: int = -1                       # the rotor avoidance offsets, -1: none (INFO_SING_ROTOR)
    rotor_thrust: Vec = ()                     # lambda per rotor module, N
    gimbal_phi: Vec = ()                       # gimbal roll command per rotor, rad
    gimbal_theta: Vec = ()                     # gimbal pitch command per rotor, rad
    esc_duty: Vec = ()                         # per fan, 0..1 (ACTUATOR_OUTPUT_STATUS)

    # --- joints (DRAGON_JOINT_STATUS)
    pose_name: str = ""
    joint_q: Vec = ()
    joint_q_target: Vec = ()
    joint_torque: Vec = ()
    joint_torque_static: Vec = ()
    servo_torque_off: int = 0                  # DRAGON_SERVO_TORQUE_OFF bits: servos made limp while disarmed

    # --- loop statistics over the last window (DRAGON_LOOP_STATUS)
    loop_rate_hz: float = 0.0
    loop_ticks: int = 0
    loop_long_loops: int = 0
    loop_overruns: int = 0
    tick_us_p50: float = 0.0
    tick_us_p99: float = 0.0
    tick_us_max: float = 0.0
    ticks_total: int = 0
    overruns_total: int = 0

    # --- battery (SYS_STATUS, BATTERY_STATUS)
    battery_voltage_v: float = _NAN
    battery_current_a: float = _NAN
    battery_remaining: float = _NAN            # fraction 0..1
    battery_consumed_mah: float = _NAN

    # --- external wrench observer (DRAGON_WRENCH_ESTIMATE)
    ext_force_enu: Vec = _zeros(3)
    ext_torque_flu: Vec = _zeros(3)            # CoG frame
    object_mass_est: float = 0.0

    # --- grasp and manipulation planners (DRAGON_GRASP_STATUS, DRAGON_MANIPULATION_STATUS)
    grasp_phase: int = 0
    grasp_contact_force: float = 0.0
    grasp_internal_force_norm: Vec = ()
    grasp_object_mass: float = 0.0
    grasp_contact: bool = False
    grasp_tau_planned: Vec = ()                # joint torques with the internal wrench (eq 90), joint vector order
    grasp_tau_joint_only: Vec = ()             # ... without it (F_in = 0)
    grasp_tau_measured: Vec = ()               # as the servos report them
    grasp_object_position_enu: Vec = (_NAN, _NAN, _NAN)   # the scene object as the mocap measures it
    manip_phase: int = 0
    manip_object_position_enu: Vec = _zeros(3)
    manip_object_yaw: float = 0.0              # ENU heading
    manip_ee_target_enu: Vec = _zeros(3)
    manip_model_force_enu: Vec = _zeros(3)     # eq 177 on the robot, what the allocation compensates
    manip_e_r: float = 0.0                     # eq 171
    manip_e_psi: float = 0.0                   # eq 172
    manip_goal_enu: Vec = _zeros(2)
    manip_goal_yaw: float = 0.0                # ENU heading
    manip_qp_us_p50: float = 0.0
    manip_qp_us_p99: float = 0.0
    manip_qp_failures: int = 0
    manip_contact_lost: int = 0
    manip_object_feedback: int = 1
    manip_ee_position_enu: Vec = _zeros(3)     # measured (mocap root pose, measured joints)

    # --- home (HOME_POSITION); None = not set yet (requests are answered FAILED)
    home_position_enu: Vec | None = (0.0, 0.0, 0.0)

    # --- mission (MISSION_CURRENT, MISSION_ITEM_REACHED); MISSION_STATE numbers of common.xml
    mission_seq: int = 0                       # current item
    mission_total: int = 0                     # items on the vehicle (0 = none)
    mission_state: int = 1                     # MISSION_STATE_NO_MISSION
    mission_mode: int = 0                      # 0 unknown, 1 AUTO flies the mission, 2 suspended
    mission_reached_seq: int = 0               # the last item reached ...
    mission_reached_count: int = 0             # ... and how many reached so far (the link announces each change)
    mission_reached_recent: tuple = ()         # the seqs of the last reached items, oldest first
