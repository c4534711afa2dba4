"""What the link asks of the rest of the onboard program: command results and the commander's handler protocol.

The commander implements `CommandHandler`; the link calls it from `GcsLink.service()`, i.e. on the control-loop
thread between ticks, so a handler may touch controller state directly. Positions passed to handlers are already
ENU (world) and yaw is the ENU heading (radians from east, counter-clockwise); the link converted them from NED.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

# MAV_RESULT (common.xml)
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
MAV_RESULT_IN_PROGRESS = 5
MAV_RESULT_COMMAND_LONG_ONLY = 7
MAV_RESULT_COMMAND_INT_ONLY = 8

RESULT_NAMES = {
    MAV_RESULT_ACCEPTED: "ACCEPTED", MAV_RESULT_TEMPORARILY_REJECTED: "TEMPORARILY_REJECTED",
    MAV_RESULT_DENIED: "DENIED", MAV_RESULT_UNSUPPORTED: "UNSUPPORTED", MAV_RESULT_FAILED: "FAILED",
    MAV_RESULT_IN_PROGRESS: "IN_PROGRESS", MAV_RESULT_COMMAND_LONG_ONLY: "COMMAND_LONG_ONLY",
    MAV_RESULT_COMMAND_INT_ONLY: "COMMAND_INT_ONLY",
}


@dataclass(frozen=True)
class CommandResult:
    """Outcome of a command: a MAV_RESULT and, for refusals, the reason shown to the operator.

    With DENIED, TEMPORARILY_REJECTED or FAILED and a text, the link sends the COMMAND_ACK and a STATUSTEXT
    (severity WARNING) carrying the text, e.g. "Arm: mocap unhealthy".
    """

    result: int
    text: str | None = None

    @classmethod
    def accepted(cls, text: str | None = None) -> "CommandResult":
        return cls(MAV_RESULT_ACCEPTED, text)

    @classmethod
    def denied(cls, text: str) -> "CommandResult":
        return cls(MAV_RESULT_DENIED, text)

    @classmethod
    def rejected(cls, text: str) -> "CommandResult":
        """Temporarily rejected: valid, but not now (busy, wrong phase); the GCS may retry later."""
        return cls(MAV_RESULT_TEMPORARILY_REJECTED, text)

    @classmethod
    def failed(cls, text: str) -> "CommandResult":
        return cls(MAV_RESULT_FAILED, text)

    @property
    def ok(self) -> bool:
        return self.result in (MAV_RESULT_ACCEPTED, MAV_RESULT_IN_PROGRESS)


@runtime_checkable
class CommandHandler(Protocol):
    """Implemented by the commander. Every method returns a CommandResult and must not block.

    A refusal must change nothing. The link has already validated the parameters it can judge alone (arm flag,
    finite altitude, known mode number, pose index in range, frames), so handlers judge the vehicle state.
    """

    def arm(self, force: bool) -> CommandResult:
        """Arm; `force` skips pre-arm checks (MAV_CMD_COMPONENT_ARM_DISARM p2 = 2989 or 21196)."""

    def disarm(self, force: bool) -> CommandResult:
        """Disarm; `force` disarms even in flight (p2 = 21196 or 2989)."""

    def takeoff(self, altitude_m: float) -> CommandResult:
        """Take off to `altitude_m` (MAV_CMD_NAV_TAKEOFF p7, metres above home, > 0)."""

    def land(self) -> CommandResult:
        """Land at the current horizontal position."""

    def set_mode(self, base_mode: int, custom_mode: int) -> CommandResult:
        """Switch to FlightMode `custom_mode` (known number, CUSTOM_MODE_ENABLED set in `base_mode`)."""

    def transform(self, pose: str, duration_s: float) -> CommandResult:
        """Move the joints to the named pose (one of pose_names()) in at least `duration_s` (0 = fastest)."""

    def hold(self, x: float, y: float, z: float, yaw: float | None) -> CommandResult:
        """Hold the CoG at ENU (x, y, z) m with ENU yaw (None = keep the current yaw target)."""

    def servo_torque(self, enable: bool, joints: bool, gimbals: bool) -> CommandResult:
        """Disarmed only: the torque of the joint and/or gimbal servos off (limp, placed by hand) or on again."""

    def grasp(self, contact_force: float) -> CommandResult:
        """Grasp with `contact_force` N (0 = parameter default)."""

    def release(self) -> CommandResult:
        """Release the grasped object."""

    def manipulate(self, start: bool, goal_xy=None, goal_yaw: float | None = None,
                   contact: int = 0) -> CommandResult:
        """Start object manipulation towards the goal (ENU x, y m; ENU yaw rad, None = the object's present yaw;
        contact 0 side, 1 bottom), or stop it (start False: the goal is ignored)."""

    def pose_names(self) -> list[str]:
        """Names of the robot description's poses (the link sorts them for MAV_CMD_DRAGON_TRANSFORM's index)."""


class MissionHandler(Protocol):
    """Optional methods of the handler for missions and RTL (the commander has them; runtime/mission.py). A
    handler without them still stores valid missions (mission protocol) and answers their commands UNSUPPORTED.

    `mission_replace(items)`: a complete, validated upload (MissionItem tuple, flightstack/link/mission_items.py);
    a refusal keeps the old mission. `mission_clear()`, `mission_set_current(seq)`, `mission_start(first)`
    (MAV_CMD_MISSION_START), `mission_pause(pause)` (MAV_CMD_DO_PAUSE_CONTINUE: True pauses),
    `return_to_launch()` (MAV_CMD_NAV_RETURN_TO_LAUNCH). Each returns a CommandResult."""

    def mission_replace(self, items) -> CommandResult: ...

    def mission_clear(self) -> CommandResult: ...

    def mission_set_current(self, seq: int) -> CommandResult: ...

    def mission_start(self, first: int) -> CommandResult: ...

    def mission_pause(self, pause: bool) -> CommandResult: ...

    def return_to_launch(self) -> CommandResult: ...
