"""Sensor data types delivered by the HAL, in SI units and internal frames (world ENU, bodies FLU).

Times are seconds on the clock of the sensor source (in SITL: the bridge's simulation clock). Quaternions
are (w, x, y, z), body -> world. Arrays are float64 numpy arrays owned by the sample (never buffers shared with a
driver; no two fields of any samples overlap: a sample's fields may be views of one buffer of its own, and the SITL
link's samples of one frame non-overlapping views of that frame's decoded rows, hal/sitl_frame.py).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class SensorError(ValueError):
    """A sensor message that cannot be used (malformed, non-finite, out of range, out of order).

    Drivers raise it and change nothing of their state; the transport counts it and carries on."""


@dataclass(frozen=True, slots=True)
class ImuSample:
    t: float                 # s, time the sample was taken
    gyro: np.ndarray         # rad/s, body FLU
    accel: np.ndarray        # m/s^2, specific force (reads +g up when at rest), body FLU


@dataclass(frozen=True, slots=True)
class MocapSample:
    t_taken: float           # s, time the pose was captured (not when it arrived)
    position: np.ndarray     # m, tracked body origin in world ENU
    quaternion: np.ndarray   # (w, x, y, z) unit, body FLU -> world ENU


@dataclass(frozen=True, slots=True)
class ServoStates:
    t: float
    angle: np.ndarray        # rad, servo order: joints [q1_pitch, q1_yaw, ...], then (roll, pitch) per gimbal
    velocity: np.ndarray     # rad/s
    torque: np.ndarray       # N m, = load * torque_scale
    error: np.ndarray        # uint8 flags per servo (0 ok, 1 stuck, 2 overload)


@dataclass(frozen=True, slots=True)
class BatteryState:
    t: float
    voltage: float           # V, pack
    current: float           # A (NaN when the source does not measure it)
    remaining: float         # fraction 0..1


@dataclass(frozen=True, slots=True)
class ObjectPose:
    t: float
    position: np.ndarray     # m, world ENU
    quaternion: np.ndarray   # (w, x, y, z), object FLU -> world ENU


@dataclass(frozen=True, slots=True)
class GroundTruth:
    """Simulator truth (for reports and tests, never for control)."""
    t: float
    root_position: np.ndarray    # m, ENU
    root_quaternion: np.ndarray  # root link FLU -> ENU
    cog_position: np.ndarray     # m, ENU
    cog_velocity: np.ndarray     # m/s, ENU
    root_rates: np.ndarray       # rad/s, root link FLU


@dataclass(slots=True)
class SensorFrame:
    """Everything the source delivered for one frame (SITL: one DRAGON_SIM_FRAME).

    `imu` and `mocap` hold only the samples new in this frame, oldest first. `servos` and `battery` are the
    latest known states (they carry their own time, so staleness is visible); `objects` maps object name to
    its latest pose. `ground_truth` is this frame's truth or None. `rejected` counts messages of this frame
    that failed decoding (garbage, out of range, out of order) and were dropped.
    """
    t: float
    frame_seq: int
    period: float
    lockstep: bool
    imu: list[ImuSample] = field(default_factory=list)
    mocap: list[MocapSample] = field(default_factory=list)
    servos: ServoStates | None = None
    battery: BatteryState | None = None
    objects: dict[str, ObjectPose] = field(default_factory=dict)
    ground_truth: GroundTruth | None = None
    rejected: int = 0
