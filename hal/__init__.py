"""Hardware abstraction layer: drivers in hardware units behind small interfaces (imports `params` only).

Internal units and frames everywhere above the HAL: SI, world ENU, bodies FLU, quaternions (w, x, y, z) body ->
world. The wire (MAVLink standard messages) is NED/FRD; drivers convert exactly once with `params.frames`.

Data (hal.types)
    ImuSample(t, gyro[3] rad/s FLU, accel[3] m/s^2 FLU specific force)
    MocapSample(t_taken, position[3] ENU, quaternion[4] FLU->ENU)
    ServoStates(t, angle[n] rad, velocity[n] rad/s, torque[n] N m, error[n] uint8)   servo order below
    BatteryState(t, voltage V, current A, remaining 0..1)
    ObjectPose(t, position, quaternion), GroundTruth(t, root_position, root_quaternion, cog_position,
        cog_velocity, root_rates)
    SensorFrame(t, frame_seq, period, lockstep, imu: list, mocap: list, servos, battery, objects: name -> pose,
        ground_truth | None, rejected)
    SensorError(ValueError): a message a driver refuses; the driver's state is unchanged.

Drivers
    EscDriver(desc).duty_from_thrust(thrust_per_module[n_rotors] N, voltage V | None, armed, on_ground)
        -> duty per fan [n_rotors * fans]; .duty_into(out, ...) the same by one kernel; .max_module_thrust(voltage)
    ServoDriver(desc).counts_from_angles(q, phi, theta) -> int counts [n_servo] (clamped to the limits,
        .clamped = mask); .angles_from_counts(counts) -> (q, phi, theta); .decode_state(msg) -> ServoStates;
        .torque_enable_mask(joints=True, gimbals=True) -> int; .split_angles(angles) -> (q, phi, theta)
        Servo order: joints [q1_pitch, q1_yaw, q2_pitch, ...], then (roll, pitch) of each link's gimbal.
    MocapDriver(max_age, min_rate, jump_distance, jump_angle, ...).decode(ODOMETRY | ATT_POS_MOCAP)
        -> MocapSample; .health(now) -> MocapHealth(rate_hz, age_s, jump, healthy)
    ImuDriver(imu_id=0).decode(HIGHRES_IMU) -> ImuSample
    (each message decoder has a `*_fields` form taking the message's fields: decode_fields, decode_odometry,
    decode_state_fields, hal.sitl.ground_truth_from_fields; the SITL link's tuple path, hal/sitl_wire.py, calls them;
    its frame kernel, hal/sitl_frame.py, does their checks and conversions, ImuDriver.accept / MocapDriver.accept
    the stamp order and the mocap health)
    BatteryDriver(desc).decode(BATTERY_STATUS, t) -> BatteryState

Transport (hal.sitl, imports the MAVLink dialect)
    SitlTransport(host='127.0.0.1', port=4560, desc=None): connect(timeout), next_frame(timeout) -> SensorFrame,
        send_command(frame_seq, time_usec, esc_duty, servo_counts, armed, torque_enable_mask), close(), stats.
        Raises SitlTimeout / SitlDisconnected; never raises on garbage input. The frame's fixed message set is
        framed and decoded by one kernel call (hal/sitl_frame.py; what it does not take, by hal/sitl_wire.py),
        DRAGON_ACTUATOR_COMMAND packed by hal/sitl_command.py.
"""
from params.kernel_cache import configure_numba_cache as _configure_numba_cache

_configure_numba_cache()   # before .servo imports numba: compiled kernels keyed by their sources

from .battery import BatteryDriver  # noqa: E402
from .esc import EscDriver  # noqa: E402
from .imu import ImuDriver  # noqa: E402
from .mocap import MocapDriver, MocapHealth  # noqa: E402
from .servo import ServoDriver  # noqa: E402
from .types import BatteryState, GroundTruth, ImuSample, MocapSample, ObjectPose, SensorError, SensorFrame, ServoStates  # noqa: E402

__all__ = ["BatteryDriver", "EscDriver", "ImuDriver", "MocapDriver", "MocapHealth", "ServoDriver", "BatteryState",
           "GroundTruth", "ImuSample", "MocapSample", "ObjectPose", "SensorError", "SensorFrame", "ServoStates"]
