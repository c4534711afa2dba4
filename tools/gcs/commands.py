"""Vehicle commands as an operator gives them: arm, disarm, takeoff, land, transform, hold, mode, grasp, release.

Each sends one command, waits for its COMMAND_ACK (re-sending as the protocol expects, see client.py) and returns a
`CommandOutcome`; with `wait=True` an accepted command also waits (bounded) until the vehicle shows it done in its
telemetry: takeoff until HOVER, land until disarmed, transform until back in HOVER with the pose reached, hold until
the CoG is within `tolerance` of the target. Positions and yaw are ENU (x east, y north, z up; yaw from east,
counter-clockwise) like everywhere in the flight stack; they become NED here, once.
"""
from __future__ import annotations

import math
import time

from flightstack.link.dialect import mavlink as dialect
from flightstack.link.encode import heading_ned
from flightstack.link.modes import FlightMode, mode_name, mode_number

from .client import CommandOutcome, GcsClient, GcsError

FORCE_ARM = 2989          # ArduPilot's force-arm magic (MAVProxy `arm throttle force`)
FORCE_DISARM = 21196      # the spec's force arm/disarm magic
NAN = float("nan")
WAIT_TIMEOUT_S = 60.0
HOLD_TOLERANCE_M = 0.1


def _finite(label: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise GcsError(f"{label} {value!r} is not a number") from None
    if not math.isfinite(v):
        raise GcsError(f"{label} {value!r} is not a finite number")
    return v


def arm(client: GcsClient, force: bool = False, **kw) -> CommandOutcome:
    return client.command_long(dialect.MAV_CMD_COMPONENT_ARM_DISARM, 1, FORCE_ARM if force else 0,
                               reason_prefixes=("Arm", "PreArm"), **kw)


def disarm(client: GcsClient, force: bool = False, **kw) -> CommandOutcome:
    return client.command_long(dialect.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE_DISARM if force else 0,
                               reason_prefixes=("Disarm",), **kw)


def takeoff(client: GcsClient, altitude: float, **kw) -> CommandOutcome:
    alt = _finite("takeoff altitude", altitude)
    if alt <= 0:
        raise GcsError(f"takeoff altitude {altitude!r} m must be positive (metres above home)")
    return client.command_long(dialect.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, 0, 0, alt,
                               reason_prefixes=("Takeoff",), **kw)


def land(client: GcsClient, **kw) -> CommandOutcome:
    return client.command_long(dialect.MAV_CMD_NAV_LAND, 0, 0, 0, NAN, 0, 0, 0, reason_prefixes=("Land",), **kw)


def set_mode(client: GcsClient, mode: str, **kw) -> CommandOutcome:
    try:
        number = mode_number(mode)
    except ValueError as e:
        raise GcsError(str(e)) from None
    return client.command_long(dialect.MAV_CMD_DO_SET_MODE, dialect.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number,
                               reason_prefixes=("Mode", "Arm", "PreArm", "Takeoff", "Land", "Disarm"), **kw)


def transform(client: GcsClient, pose: str, duration: float = 0.0, **kw) -> CommandOutcome:
    name = str(pose).strip()
    if not name or not name.isascii() or len(name) > 16:
        raise GcsError(f"pose name {pose!r} must be 1..16 ASCII characters")
    d = _finite("transform duration", duration)
    if d < 0:
        raise GcsError(f"transform duration {duration!r} s must be >= 0")
    return client.transform_request(name, d, **kw)


def hold(client: GcsClient, x: float, y: float, z: float, yaw: float | None = None, **kw) -> CommandOutcome:
    """Hold the CoG at ENU (x, y, z) m, yaw (ENU heading, rad) or keep the current yaw target when None.

    Sent as MAV_CMD_DO_REPOSITION in a COMMAND_INT with MAV_FRAME_LOCAL_NED (x, y as metres * 1e4), the form the
    vehicle ACKs; re-sending it is harmless (the same target again)."""
    xe, ye, ze = (_finite(label, v) for label, v in (("x", x), ("y", y), ("z", z)))
    yaw_ned = NAN if yaw is None else heading_ned(_finite("yaw", yaw))
    n, e, d = ye, xe, -ze
    if max(abs(n), abs(e)) * 1e4 >= 2 ** 31:
        raise GcsError(f"hold target ({x}, {y}) m is too far for MAVLink's local int32 coordinates")
    return client.command_int(dialect.MAV_CMD_DO_REPOSITION, dialect.MAV_FRAME_LOCAL_NED, -1, 0, 0, yaw_ned,
                              int(round(n * 1e4)), int(round(e * 1e4)), d, reason_prefixes=("Hold", "Setpoint",
                                                                                            "Reposition"), **kw)


def grasp(client: GcsClient, contact_force: float = 0.0, **kw) -> CommandOutcome:
    f = _finite("contact force", contact_force)
    if f < 0:
        raise GcsError(f"contact force {contact_force!r} N must be >= 0 (0 = parameter default)")
    return client.command_long(dialect.MAV_CMD_DRAGON_GRASP, f, reason_prefixes=("Grasp",), **kw)


def manipulate(client: GcsClient, goal_xy=None, yaw: float | None = None, contact: str = "side",
               stop: bool = False, **kw) -> CommandOutcome:
    """MAV_CMD_DRAGON_MANIPULATE: move the plate to goal_xy (ENU x, y m) at yaw (ENU rad; None = its present
    yaw) touching its `contact` side ("side" or "bottom"); stop=True aborts (hover in place)."""
    if stop:
        return client.command_long(dialect.MAV_CMD_DRAGON_MANIPULATE, 0, reason_prefixes=("Manipulate",), **kw)
    if goal_xy is None or len(goal_xy) != 2:
        raise GcsError("manipulate: a goal X,Y is needed")
    x, y = (_finite("goal", v) for v in goal_xy)
    if contact not in ("side", "bottom"):
        raise GcsError(f"manipulate: contact {contact!r} must be side or bottom")
    from flightstack.link.encode import heading_ned
    yaw_ned = math.nan if yaw is None else heading_ned(_finite("yaw", yaw))
    return client.command_long(dialect.MAV_CMD_DRAGON_MANIPULATE, 1, y, x, yaw_ned,
                               0 if contact == "side" else 1, reason_prefixes=("Manipulate",), **kw)


SERVO_GROUPS = {"all": 0, "joints": 1, "gimbals": 2}


def servo_torque(client: GcsClient, enable: bool, servos: str = "all", **kw) -> CommandOutcome:
    """MAV_CMD_DRAGON_SERVO_TORQUE (disarmed only): the `servos` ("all", "joints", "gimbals") limp or held."""
    if servos not in SERVO_GROUPS:
        raise GcsError(f"servo torque: servos {servos!r}; allowed: {', '.join(SERVO_GROUPS)}")
    return client.command_long(dialect.MAV_CMD_DRAGON_SERVO_TORQUE, 1 if enable else 0, SERVO_GROUPS[servos],
                               reason_prefixes=("Servo torque",), **kw)


def release(client: GcsClient, **kw) -> CommandOutcome:
    return client.command_long(dialect.MAV_CMD_DRAGON_RELEASE, reason_prefixes=("Release",), **kw)


# ------------------------------------------------------------------------------------------- waiting for effects
def _heartbeat_mode(msg) -> tuple[str, bool]:
    return mode_name(msg.custom_mode), bool(msg.base_mode & dialect.MAV_MODE_FLAG_SAFETY_ARMED)


def wait_until(client: GcsClient, predicate, timeout: float, what: str) -> float:
    """Pump the link until `predicate(msg)` holds for a message; returns the seconds waited; GcsError on timeout
    (with the vehicle's last mode)."""
    start = time.monotonic()
    last = []

    def check(msg):
        if msg.get_type() == "HEARTBEAT" and client._is_vehicle_heartbeat(msg):
            last[:] = [_heartbeat_mode(msg)]
        return predicate(msg)

    if client.wait_for(check, timeout) is None:
        state = f" (vehicle: {last[0][0]}, {'armed' if last[0][1] else 'disarmed'})" if last else ""
        raise GcsError(f"timed out after {timeout:g} s waiting for {what}{state}")
    return time.monotonic() - start


def wait_mode(client: GcsClient, modes: set[str], timeout: float, armed: bool | None = None,
              after: str | None = None) -> float:
    """Wait until the HEARTBEAT shows one of `modes` (and the arming state, if given); with `after`, only once the
    vehicle has been seen in mode `after` first (e.g. TRANSFORM before HOVER)."""
    seen = [after is None]

    def pred(msg):
        if msg.get_type() != "HEARTBEAT" or not client._is_vehicle_heartbeat(msg):
            return False
        name, is_armed = _heartbeat_mode(msg)
        if not seen[0]:
            seen[0] = name == after
            return False
        return name in modes and (armed is None or is_armed == armed)
    what = " or ".join(sorted(modes)) + ("" if armed is None else (" armed" if armed else " disarmed"))
    return wait_until(client, pred, timeout, what)


def wait_position(client: GcsClient, target_enu, tolerance: float, timeout: float) -> float:
    """Wait until LOCAL_POSITION_NED is within `tolerance` m of the ENU target."""
    n, e, d = target_enu[1], target_enu[0], -target_enu[2]

    def pred(msg):
        return msg.get_type() == "LOCAL_POSITION_NED" and \
            math.dist((msg.x, msg.y, msg.z), (n, e, d)) <= tolerance
    return wait_until(client, pred, timeout, f"the CoG within {tolerance:g} m of the target")


def wait_effect(client: GcsClient, action: str, args, timeout: float = WAIT_TIMEOUT_S) -> float:
    """After an accepted `action`, wait until its effect shows in the telemetry; returns the seconds waited."""
    if action == "arm":
        return wait_mode(client, {m.name for m in FlightMode if m != FlightMode.DISARMED}, timeout, armed=True)
    if action == "disarm":
        return wait_mode(client, {FlightMode.DISARMED.name}, timeout, armed=False)
    if action == "takeoff":
        return wait_mode(client, {FlightMode.HOVER.name}, timeout)
    if action == "land":
        return wait_mode(client, {FlightMode.DISARMED.name}, timeout, armed=False)
    if action == "transform":
        pose = args.pose

        def pred(msg):
            if msg.get_type() != "DRAGON_JOINT_STATUS":
                return False
            name = msg.pose if isinstance(msg.pose, str) else bytes(msg.pose).split(b"\0")[0].decode()
            return name == pose and client.vehicle_heartbeat is not None and \
                mode_name(client.vehicle_heartbeat.custom_mode) == FlightMode.HOVER.name
        return wait_until(client, pred, timeout, f"pose '{pose}' reached and HOVER")
    if action == "hold":
        return wait_position(client, (args.x, args.y, args.z), args.tolerance, timeout)
    if action == "mode":
        return wait_mode(client, {args.mode.upper()}, timeout)
    raise GcsError(f"--wait is not available for {action}")
