"""COMMAND_LONG / COMMAND_INT (and the legacy SET_MODE, DRAGON_TRANSFORM_REQUEST, position targets) -> the commander.

Every command gets exactly one COMMAND_ACK addressed to its sender. The link judges what it can alone (parameter
ranges, frames, known modes, pose indices) and answers the rest through the CommandHandler; the link itself answers
REQUEST_MESSAGE, SET/GET_MESSAGE_INTERVAL, GET_HOME_POSITION, AUTOPILOT_CAPABILITIES and RUN_PREARM_CHECKS.
Refusals with a reason also go out as a STATUSTEXT (WARNING). A GCS re-sending a command (confirmation > 0) after
a lost ACK gets the earlier answer again, without the command being executed twice.
"""
from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Callable

from .api import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_COMMAND_INT_ONLY,
    MAV_RESULT_DENIED,
    MAV_RESULT_FAILED,
    MAV_RESULT_UNSUPPORTED,
    RESULT_NAMES,
    CommandHandler,
    CommandResult,
)
from .dialect import mavlink as m
from .encode import encode_available_modes, heading_enu
from .modes import MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode_of_standard, is_known_mode
from .param_protocol import Outbox
from .statustext import SEVERITY_INFO, SEVERITY_WARNING

log = logging.getLogger(__name__)

FORCE_MAGICS = (2989, 21196)          # ArduPilot force-arm and the spec's force arm/disarm magic: accept both
DUPLICATE_WINDOW_S = 3.0
SETPOINT_TEXT_INTERVAL_S = 5.0        # repeat a refused-setpoint STATUSTEXT at most this often

_POSITION_IGNORE = (m.POSITION_TARGET_TYPEMASK_X_IGNORE | m.POSITION_TARGET_TYPEMASK_Y_IGNORE
                    | m.POSITION_TARGET_TYPEMASK_Z_IGNORE)


@dataclass(frozen=True)
class Command:
    """A COMMAND_LONG or COMMAND_INT in one shape. For COMMAND_INT, params[4:7] hold x, y (raw int32) and z."""

    command: int
    params: tuple[float, ...]
    sysid: int
    compid: int
    confirmation: int = 0
    frame: int | None = None          # None for COMMAND_LONG

    @classmethod
    def from_long(cls, msg) -> "Command":
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        return cls(int(msg.command), tuple(float(v) for v in p), msg.get_srcSystem(), msg.get_srcComponent(),
                   int(msg.confirmation))

    @classmethod
    def from_int(cls, msg) -> "Command":
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
        return cls(int(msg.command), tuple(float(v) for v in p), msg.get_srcSystem(), msg.get_srcComponent(),
                   0, int(msg.frame))

    def p(self, i: int) -> float:
        """Parameter i (1-based, as in the MAV_CMD tables)."""
        return self.params[i - 1]


@dataclass
class Outcome:
    result: CommandResult
    followups: list = field(default_factory=list)   # messages sent after the ACK (REQUEST_MESSAGE answers)
    result_param2: int = 0                            # which parameter was invalid, for DENIED


def _denied(text: str | None, param: int = 0) -> Outcome:
    """DENIED (invalid parameters); `param` is the 1-based index of the bad one (COMMAND_ACK.result_param2)."""
    return Outcome(CommandResult(MAV_RESULT_DENIED, text), result_param2=param)


def _is_integer(value: float) -> bool:
    return math.isfinite(value) and float(value).is_integer()


class CommandDispatcher:
    """Turns commands into handler calls and ACKs. `build_message(msg_id)` returns the message to send for
    MAV_CMD_REQUEST_MESSAGE, or raises LookupError with the reason it cannot."""

    def __init__(self, mav, handler: CommandHandler, outbox: Outbox, schedule,
                 build_message: Callable[[int], object], prearm_reasons: Callable[[], list[str]]) -> None:
        self.mav = mav
        self.handler = handler
        self.outbox = outbox
        self.schedule = schedule
        self.build_message = build_message
        self.prearm_reasons = prearm_reasons
        self._recent: dict[tuple, tuple[float, Outcome]] = {}
        self._setpoint_text: tuple[str, float] | None = None
        self._table = {
            m.MAV_CMD_COMPONENT_ARM_DISARM: self._arm_disarm,
            m.MAV_CMD_NAV_TAKEOFF: self._takeoff,
            m.MAV_CMD_NAV_LAND: lambda c: Outcome(self.handler.land()),
            m.MAV_CMD_DO_SET_MODE: self._set_mode,
            m.MAV_CMD_DO_REPOSITION: self._reposition,
            m.MAV_CMD_REQUEST_MESSAGE: self._request_message,
            m.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: lambda c: self._send_message(m.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
            m.MAV_CMD_GET_HOME_POSITION: lambda c: self._send_message(m.MAVLINK_MSG_ID_HOME_POSITION),
            m.MAV_CMD_SET_MESSAGE_INTERVAL: self._set_message_interval,
            m.MAV_CMD_GET_MESSAGE_INTERVAL: self._get_message_interval,
            m.MAV_CMD_RUN_PREARM_CHECKS: self._run_prearm_checks,
            m.MAV_CMD_DRAGON_TRANSFORM: self._transform,
            m.MAV_CMD_DRAGON_GRASP: self._grasp,
            m.MAV_CMD_DRAGON_RELEASE: lambda c: Outcome(self.handler.release()),
            m.MAV_CMD_DRAGON_MANIPULATE: self._manipulate,
            m.MAV_CMD_DRAGON_SERVO_TORQUE: self._servo_torque,
            # land anywhere: DO_LAND_START (what MAVProxy's `land` sends) has no landing sequence to jump to here
            m.MAV_CMD_DO_LAND_START: lambda c: Outcome(self.handler.land()),
            m.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda c: self._optional("return_to_launch"),
            m.MAV_CMD_MISSION_START: self._mission_start,
            m.MAV_CMD_DO_PAUSE_CONTINUE: self._pause_continue,
            m.MAV_CMD_DO_SET_MISSION_CURRENT: self._set_mission_current,
            m.MAV_CMD_DO_SET_STANDARD_MODE: self._set_standard_mode,
        }
        # commands that change vehicle state: a retransmission must not run them twice
        self._stateful = {m.MAV_CMD_COMPONENT_ARM_DISARM, m.MAV_CMD_NAV_TAKEOFF, m.MAV_CMD_NAV_LAND,
                          m.MAV_CMD_DO_SET_MODE, m.MAV_CMD_DO_REPOSITION, m.MAV_CMD_DRAGON_TRANSFORM,
                          m.MAV_CMD_DRAGON_GRASP, m.MAV_CMD_DRAGON_RELEASE, m.MAV_CMD_DRAGON_MANIPULATE,
                          m.MAV_CMD_DRAGON_SERVO_TORQUE,
                          m.MAV_CMD_DO_LAND_START, m.MAV_CMD_NAV_RETURN_TO_LAUNCH, m.MAV_CMD_MISSION_START,
                          m.MAV_CMD_DO_PAUSE_CONTINUE, m.MAV_CMD_DO_SET_MISSION_CURRENT,
                          m.MAV_CMD_DO_SET_STANDARD_MODE}

    # ------------------------------------------------------------------ entry points
    def handle_command(self, route, cmd: Command, now_s: float) -> None:
        """Execute `cmd` (or replay the answer to its earlier copy) and send the ACK and any follow-ups."""
        key = (cmd.sysid, cmd.compid, cmd.command, cmd.params, cmd.frame)
        for k in [k for k, (t, _) in self._recent.items() if not (0 <= now_s - t <= DUPLICATE_WINDOW_S)]:
            del self._recent[k]
        cached = self._recent.get(key)
        if cmd.confirmation > 0 and cached is not None:
            self._ack(route, cmd.command, cmd.sysid, cmd.compid, cached[1], announce=False)
            return
        outcome = self._run(cmd)
        if cmd.command in self._stateful:
            self._recent[key] = (now_s, outcome)
        self._ack(route, cmd.command, cmd.sysid, cmd.compid, outcome)
        for msg in outcome.followups:
            self.outbox.reply(route, msg)

    def handle_set_mode_message(self, route, msg) -> None:
        """Legacy SET_MODE (11): same checks as DO_SET_MODE; ACKed with command id 11 as ArduPilot does."""
        cmd = Command(m.MAVLINK_MSG_ID_SET_MODE, (float(msg.base_mode), float(msg.custom_mode), 0, 0, 0, 0, 0),
                      msg.get_srcSystem(), msg.get_srcComponent())
        self._ack(route, cmd.command, cmd.sysid, cmd.compid, self._guarded(self._set_mode, cmd))

    def handle_transform_request(self, route, msg) -> None:
        """DRAGON_TRANSFORM_REQUEST: pose by name; ACKed as MAV_CMD_DRAGON_TRANSFORM."""
        pose = msg.pose if isinstance(msg.pose, str) else bytes(msg.pose).split(b"\0")[0].decode("ascii", "replace")
        cmd = Command(m.MAV_CMD_DRAGON_TRANSFORM, (0, float(msg.duration), 0, 0, 0, 0, 0),
                      msg.get_srcSystem(), msg.get_srcComponent())
        outcome = self._guarded(lambda c: self._transform_to(pose, c.p(2)), cmd)
        self._ack(route, cmd.command, cmd.sysid, cmd.compid, outcome)

    def handle_position_target(self, route, msg, now_s: float) -> None:
        """SET_POSITION_TARGET_LOCAL_NED (no ACK exists): position setpoints become handler.hold() in ENU."""
        if msg.coordinate_frame != m.MAV_FRAME_LOCAL_NED:
            outcome = _denied(f"Setpoint: frame {msg.coordinate_frame} unsupported (use MAV_FRAME_LOCAL_NED)")
        elif msg.type_mask & _POSITION_IGNORE:
            outcome = _denied("Setpoint: only position targets (x, y, z) are supported")
        else:
            yaw = None if msg.type_mask & m.POSITION_TARGET_TYPEMASK_YAW_IGNORE else float(msg.yaw)
            outcome = self._guarded(lambda c: self._hold_ned(msg.x, msg.y, msg.z, yaw), None)
        text = outcome.result.text
        if not outcome.result.ok and text:
            last = self._setpoint_text
            if last is None or last[0] != text or not (0 <= now_s - last[1] < SETPOINT_TEXT_INTERVAL_S):
                self._setpoint_text = (text, now_s)
                self.outbox.statustext(SEVERITY_WARNING, text)

    # ------------------------------------------------------------------ plumbing
    def _run(self, cmd: Command) -> Outcome:
        fn = self._table.get(cmd.command)
        if fn is None:
            return Outcome(CommandResult(MAV_RESULT_UNSUPPORTED))
        return self._guarded(fn, cmd)

    def _guarded(self, fn, cmd) -> Outcome:
        """Run a command function; a handler that raises or returns junk gives FAILED, never an exception."""
        try:
            outcome = fn(cmd)
        except Exception as e:  # a commander bug must not kill the loop; it is logged and reported
            log.exception("command handler failed")
            return Outcome(CommandResult(MAV_RESULT_FAILED, f"Command failed: {type(e).__name__}: {e}"))
        if isinstance(outcome, CommandResult):
            outcome = Outcome(outcome)
        if not isinstance(outcome, Outcome) or not isinstance(outcome.result, CommandResult) \
                or outcome.result.result not in RESULT_NAMES:
            log.error("command handler returned %r, not a CommandResult", outcome)
            return Outcome(CommandResult(MAV_RESULT_FAILED, "Command failed: bad handler result"))
        return outcome

    def _ack(self, route, command: int, sysid: int, compid: int, outcome: Outcome, announce: bool = True) -> None:
        res = outcome.result
        self.outbox.reply(route, self.mav.command_ack_encode(command, res.result, 0, outcome.result_param2, sysid, compid))
        if announce and res.text:
            self.outbox.statustext(SEVERITY_INFO if res.ok else SEVERITY_WARNING, res.text)

    # ------------------------------------------------------------------ vehicle commands (handler)
    def _arm_disarm(self, cmd: Command) -> Outcome:
        flag = cmd.p(1)
        if flag not in (0.0, 1.0):
            return _denied(f"Arm: param1 {flag:g} must be 1 (arm) or 0 (disarm)", 1)
        force = _is_integer(cmd.p(2)) and int(cmd.p(2)) in FORCE_MAGICS
        return Outcome(self.handler.arm(force) if flag == 1.0 else self.handler.disarm(force))

    def _takeoff(self, cmd: Command) -> Outcome:
        altitude = cmd.p(7)
        if not (math.isfinite(altitude) and altitude > 0):
            return _denied(f"Takeoff: altitude {altitude:g} m must be a positive number (param7)", 7)
        return Outcome(self.handler.takeoff(float(altitude)))

    def _set_mode(self, cmd: Command) -> Outcome:
        base, custom = cmd.p(1), cmd.p(2)
        if not _is_integer(base) or not int(base) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return _denied("Mode: only custom modes are supported (set MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)", 1)
        if not is_known_mode(custom):
            return _denied(f"Mode: unknown mode {custom:g}", 2)
        return Outcome(self.handler.set_mode(int(base), int(custom)))

    def _set_standard_mode(self, cmd: Command) -> Outcome:
        std = cmd.p(1)
        custom = custom_mode_of_standard(int(std)) if _is_integer(std) else None
        if custom is None:
            return _denied(f"Mode: standard mode {std:g} not available", 1)
        return Outcome(self.handler.set_mode(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom))

    def _reposition(self, cmd: Command) -> Outcome:
        if cmd.frame is None:
            return Outcome(CommandResult(MAV_RESULT_COMMAND_INT_ONLY, "Reposition: send as COMMAND_INT"))
        if cmd.frame != m.MAV_FRAME_LOCAL_NED:
            return _denied(f"Reposition: frame {cmd.frame} unsupported (use MAV_FRAME_LOCAL_NED)")
        yaw = cmd.p(4)
        # local frames carry x, y as metres * 1e4 in the int32 fields
        return self._hold_ned(cmd.p(5) * 1e-4, cmd.p(6) * 1e-4, cmd.p(7), None if math.isnan(yaw) else yaw)

    def _hold_ned(self, x: float, y: float, z: float, yaw_ned: float | None) -> Outcome:
        values = (float(x), float(y), float(z)) + (() if yaw_ned is None else (float(yaw_ned),))
        if not all(math.isfinite(v) for v in values):
            return _denied("Setpoint: position and yaw must be finite numbers")
        yaw = None if yaw_ned is None else heading_enu(yaw_ned)
        return Outcome(self.handler.hold(float(y), float(x), -float(z), yaw))  # NED -> ENU

    def _transform(self, cmd: Command) -> Outcome:
        poses = sorted(self.handler.pose_names())
        index = cmd.p(1)
        if not (_is_integer(index) and 0 <= index < len(poses)):
            return _denied(f"Transform: pose index {index:g} not in 0..{len(poses) - 1} ({', '.join(poses)})", 1)
        return self._transform_to(poses[int(index)], cmd.p(2))

    def _transform_to(self, pose: str, duration: float) -> Outcome:
        poses = self.handler.pose_names()
        if pose not in poses:
            return _denied(f"Transform: unknown pose {pose!r} (known: {', '.join(sorted(poses))})", 1)
        duration = 0.0 if math.isnan(duration) else duration
        if not (math.isfinite(duration) and duration >= 0):
            return _denied(f"Transform: duration {duration:g} s must be >= 0", 2)
        return Outcome(self.handler.transform(pose, float(duration)))

    def _grasp(self, cmd: Command) -> Outcome:
        force = 0.0 if math.isnan(cmd.p(1)) else cmd.p(1)
        if not (math.isfinite(force) and force >= 0):
            return _denied(f"Grasp: contact force {force:g} N must be >= 0", 1)
        return Outcome(self.handler.grasp(float(force)))

    def _servo_torque(self, cmd: Command) -> Outcome:
        enable, which = cmd.p(1), (0.0 if math.isnan(cmd.p(2)) else cmd.p(2))
        if enable not in (0.0, 1.0):
            return _denied(f"Servo torque: param1 {enable:g} must be 1 (on) or 0 (off)", 1)
        if which not in (0.0, 1.0, 2.0):
            return _denied(f"Servo torque: param2 {which:g} must be 0 (all), 1 (joints) or 2 (gimbals)", 2)
        return self._optional("servo_torque", enable == 1.0, which in (0.0, 1.0), which in (0.0, 2.0))

    def _manipulate(self, cmd: Command) -> Outcome:
        if cmd.p(1) not in (0.0, 1.0):
            return _denied(f"Manipulate: param1 {cmd.p(1):g} must be 1 (start) or 0 (stop)", 1)
        if cmd.p(1) == 0.0:
            return Outcome(self.handler.manipulate(False))
        north, east, yaw, contact = cmd.p(2), cmd.p(3), cmd.p(4), cmd.p(5)
        if not (math.isfinite(north) and math.isfinite(east)):
            return _denied("Manipulate: the goal position (param2 north, param3 east) must be finite", 2)
        contact = 0.0 if math.isnan(contact) else contact
        if contact not in (0.0, 1.0):
            return _denied(f"Manipulate: contact {contact:g} must be 0 (side) or 1 (bottom)", 5)
        if math.isinf(yaw):
            return _denied("Manipulate: the goal yaw must be finite (NaN: the object's present yaw)", 4)
        goal_yaw = None if math.isnan(yaw) else heading_enu(yaw)
        return Outcome(self.handler.manipulate(True, (float(east), float(north)), goal_yaw, int(contact)))  # NED -> ENU

    def _optional(self, name: str, *args) -> Outcome:
        """A handler method not every handler has (missions, RTL): UNSUPPORTED where it is missing."""
        fn = getattr(self.handler, name, None)
        if fn is None:
            return Outcome(CommandResult(MAV_RESULT_UNSUPPORTED))
        return Outcome(fn(*args))

    def _mission_start(self, cmd: Command) -> Outcome:
        first, last = cmd.p(1), cmd.p(2)
        if not (_is_integer(first) and first >= 0):
            return _denied(f"Mission: first item {first:g} must be an index >= 0", 1)
        if not (_is_integer(last) and last >= 0):   # last is not used: the mission runs to its end
            return _denied(f"Mission: last item {last:g} must be an index >= 0", 2)
        return self._optional("mission_start", int(first))

    def _pause_continue(self, cmd: Command) -> Outcome:
        if cmd.p(1) not in (0.0, 1.0):
            return _denied(f"Mission: param1 {cmd.p(1):g} must be 0 (pause) or 1 (continue)", 1)
        return self._optional("mission_pause", cmd.p(1) == 0.0)

    def _set_mission_current(self, cmd: Command) -> Outcome:
        seq = cmd.p(1)
        if not (_is_integer(seq) and seq >= -1):
            return _denied(f"Mission: item {seq:g} must be an index >= 0", 1)
        return self._optional("mission_set_current", max(0, int(seq)))

    # ------------------------------------------------------------------ link-answered commands
    def _send_message(self, msg_id: int) -> Outcome:
        """ACK ACCEPTED + the message; FAILED if it is not available now (e.g. no home yet); DENIED (param1) if
        this vehicle never provides that message."""
        try:
            msg = self.build_message(msg_id)
        except LookupError:
            return _denied(None, 1)
        if msg is None:
            return Outcome(CommandResult(MAV_RESULT_FAILED))
        return Outcome(CommandResult(MAV_RESULT_ACCEPTED), [msg])

    def _request_message(self, cmd: Command) -> Outcome:
        msg_id = cmd.p(1)
        if not _is_integer(msg_id) or msg_id < 0:
            return _denied(None, 1)
        if int(msg_id) == m.MAVLINK_MSG_ID_AVAILABLE_MODES:   # p2: 0 = every mode, else the mode's index (from 1)
            modes = encode_available_modes(self.mav)
            index = cmd.p(2)
            if not (_is_integer(index) and 0 <= index <= len(modes)):
                return _denied(f"Modes: index {index:g} not in 0..{len(modes)}", 2)
            return Outcome(CommandResult(MAV_RESULT_ACCEPTED), modes if index == 0 else [modes[int(index) - 1]])
        if int(msg_id) == m.MAVLINK_MSG_ID_MESSAGE_INTERVAL:  # asks for the interval of message p2
            return self._get_message_interval(Command(cmd.command, (cmd.p(2),) + cmd.params[1:], cmd.sysid,
                                                      cmd.compid))
        return self._send_message(int(msg_id))

    def _set_message_interval(self, cmd: Command) -> Outcome:
        msg_id, interval = cmd.p(1), cmd.p(2)
        if _is_integer(msg_id) and int(msg_id) == m.MAVLINK_MSG_ID_HEARTBEAT:
            return _denied("Interval: HEARTBEAT stays at 1 Hz", 1)
        if not _is_integer(msg_id) or not self.schedule.known(int(msg_id)):
            return _denied(None, 1)
        try:
            self.schedule.set_interval_us(int(msg_id), interval)
        except ValueError as e:
            return _denied(f"Interval: {e}", 2)
        return Outcome(CommandResult(MAV_RESULT_ACCEPTED))

    def _get_message_interval(self, cmd: Command) -> Outcome:
        msg_id = cmd.p(1)
        if not _is_integer(msg_id) or not 0 <= msg_id <= 0xFFFF:   # MESSAGE_INTERVAL.message_id is uint16
            return _denied(None, 1)
        mid = int(msg_id)
        interval = 1_000_000 if mid == m.MAVLINK_MSG_ID_HEARTBEAT else self.schedule.interval_us(mid)
        return Outcome(CommandResult(MAV_RESULT_ACCEPTED), [self.mav.message_interval_encode(mid, interval)])

    def _run_prearm_checks(self, cmd: Command) -> Outcome:
        reasons = self.prearm_reasons()
        for reason in reasons:
            self.outbox.statustext(SEVERITY_WARNING, f"PreArm: {reason}")
        if not reasons:
            self.outbox.statustext(SEVERITY_INFO, "PreArm: checks passed")
        return Outcome(CommandResult(MAV_RESULT_ACCEPTED))

