"""The commander's data types and shared constants: what it reads per tick (TickInputs), what it returns
(Setpoints), its trapezoidal profile (Profile) and the mode groups and margins its parts share (runtime/commander.py,
runtime/commander_commands.py, runtime/mission.py, runtime/grasp_sequence.py). A leaf: it imports no other part of
the runtime."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flightstack.control.controller import Targets
from flightstack.link.modes import FlightMode

AIRBORNE_HEIGHT = 0.05        # m above home before the integrators run
SERVO_STALE_S = 0.1           # servo states older than this are stale
RAMP_TIME_S = 0.5             # acceleration phase of the joint / attitude profiles
LAND_BELOW_S = 0.1            # touchdown: target this far below the CoG ...
LAND_STILL_VZ = 0.1           # ... while |v_z| stays below this (m/s) ...
LAND_STILL_S = 0.5            # ... for this long
CLIMB_RAMP_S = 2.0            # acceleration (and braking) time of the takeoff and landing ramps (see _step_takeoff)
LEASH = 0.05                  # m: the climbing target waits when it is this far ahead of the CoG ...
LEASH_MAX = 0.3               # m: ... a leash that grows up to this while the profile waits (a heavy robot) ...
LEASH_GROW = 0.1              # m/s: ... at this rate
TKOFF_STALL_S = 3.0           # s: a climb that has waited this long is announced as stalled
LEASH_LAND = 0.2              # m: the descending target stays within this below the CoG (touchdown needs > 0.1)
LAND_NO_INT_HEIGHT = 0.2      # no integration below this height above home while landing

FLYING = (FlightMode.TAKEOFF, FlightMode.HOVER, FlightMode.TRANSFORM, FlightMode.LAND, FlightMode.AUTO,
          FlightMode.RTL, FlightMode.GRASP)
NAV_MODES = (FlightMode.AUTO, FlightMode.RTL)     # the mission executor moves the targets (runtime/mission.py)


@dataclass
class TickInputs:
    """What the commander reads each tick (filled by the vehicle; internal frames, SI)."""
    now: float = 0.0
    dt: float = 0.01                         # s, this tick's period
    cog_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    cog_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    cog_R: np.ndarray = field(default_factory=lambda: np.eye(3))          # R_{W,CoG}
    estimator_initialized: bool = False
    imu_healthy: bool = False
    mocap_healthy: bool = False
    last_mocap_t: float = -math.inf          # capture time of the newest fused mocap sample
    q_meas: np.ndarray | None = None
    servo_t: float | None = None
    servo_fault: bool = False
    weak_pose: bool = False        # the pose below the controllability bounds (Vehicle._judge_pose_for_arming)
    battery_v: float | None = None
    cog_omega: np.ndarray = field(default_factory=lambda: np.zeros(3))   # {CoG} body rate
    imu_t: float | None = None               # time of the newest IMU sample
    servo_torque: np.ndarray | None = None   # measured joint torques
    gimbal_roll: np.ndarray | None = None    # measured gimbal roll, pitch per link (servo states)
    gimbal_pitch: np.ndarray | None = None
    gimbal_roll_cmd: np.ndarray | None = None   # the gimbal angles commanded on the tick before (None: none yet)
    gimbal_pitch_cmd: np.ndarray | None = None
    gimbal_roll_rate: np.ndarray | None = None  # measured gimbal rates (servo states; None: not reported)
    gimbal_pitch_rate: np.ndarray | None = None
    gcs_heartbeat_t: float | None = None     # loop time of the last GCS HEARTBEAT (None: none heard yet)
    thrust_total: float = 0.0                # N, the previous tick's commanded thrust summed over the modules
    objects: dict = field(default_factory=dict)   # scene object name -> hal.types.ObjectPose (motion capture)


@dataclass
class Setpoints:
    """The commander's output for one tick."""
    targets: Targets
    q_cmd: np.ndarray
    armed: bool = False
    on_ground: bool = True               # ESC idle duty when armed on the ground
    integrate: bool = False
    reset_integrators: bool = False
    torque_joints: bool = True           # servo torque enable (off only while disarmed: servo_torque)
    torque_gimbals: bool = True


class Profile:
    """Normalised trapezoidal profile s(t): 0 -> 1 over `duration` with acceleration phases of `ramp` s; the
    normalised rate peaks at 1 / (duration - ramp)."""

    def __init__(self, t0: float, duration: float, ramp: float = RAMP_TIME_S):
        self.t0 = t0
        self.T = max(duration, 1e-6)
        self.tr = min(ramp, 0.5 * self.T)
        self.rate_max = 1.0 / (self.T - self.tr)
        self.acc = self.rate_max / self.tr if self.tr > 0 else 0.0

    @staticmethod
    def duration_for(distance: float, speed: float, ramp: float = RAMP_TIME_S) -> float:
        """Shortest duration whose peak rate keeps `distance` within `speed`."""
        return distance / speed + ramp if distance > 0 else 0.0

    def s(self, t: float) -> float:
        x = t - self.t0
        if x <= 0.0:
            return 0.0
        if x >= self.T:
            return 1.0
        if x < self.tr:
            return 0.5 * self.acc * x * x
        if x < self.T - self.tr:
            return 0.5 * self.acc * self.tr * self.tr + self.rate_max * (x - self.tr)
        y = self.T - x
        return 1.0 - 0.5 * self.acc * y * y

    def rate(self, t: float) -> float:
        """ds/dt at t."""
        x = t - self.t0
        if x <= 0.0 or x >= self.T:
            return 0.0
        if x < self.tr:
            return self.acc * x
        if x < self.T - self.tr:
            return self.rate_max
        return self.acc * (self.T - x)

    def accel(self, t: float) -> float:
        """d2s/dt2 at t."""
        x = t - self.t0
        if x <= 0.0 or x >= self.T:
            return 0.0
        if x < self.tr:
            return self.acc
        if x < self.T - self.tr:
            return 0.0
        return -self.acc

    def done(self, t: float) -> bool:
        return t - self.t0 >= self.T
