"""Flight modes as they appear on MAVLink: the HEARTBEAT `custom_mode` numbers and names of the DRAGON vehicle.

The commander imports `FlightMode` for its state machine; the link reports it and validates MAV_CMD_DO_SET_MODE
against it. The vehicle announces itself as MAV_TYPE_GENERIC_MULTIROTOR with MAV_AUTOPILOT_GENERIC: an articulated
robot with four vectored dual-rotor units is no ArduCopter quadrotor, and a QUADROTOR type would make
pymavlink/MAVProxy show Copter names (STABILIZE, LOITER, ...) for our numbers. Ground stations learn our names from
the vehicle itself by the MAVLink standard-modes messages (AVAILABLE_MODES on request, CURRENT_MODE streamed; for
MAVProxy: tools/gcs/mavproxy_modes.py); pymavlink-based tools can also read `~/.pymavlink/custom_mode_map.json`,
which `write_pymavlink_mode_map` writes.

This module imports nothing but the standard library (the numbers below are checked against the dialect in tests).
"""
from __future__ import annotations

import json
from enum import IntEnum
from pathlib import Path

# MAVLink constants (common.xml), spelled out to keep this module free of the 1.8 MB dialect import
MAV_TYPE_GENERIC_MULTIROTOR = 43
MAV_AUTOPILOT_GENERIC = 0
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128

VEHICLE_MAV_TYPE = MAV_TYPE_GENERIC_MULTIROTOR


class FlightMode(IntEnum):
    """HEARTBEAT.custom_mode of the DRAGON vehicle. Never renumber: logs and ground stations keep these numbers."""

    DISARMED = 0    # on the ground, motors off
    IDLE = 1        # armed on the ground, rotors at idle, waiting for takeoff
    TAKEOFF = 2     # climbing to the takeoff altitude
    HOVER = 3       # holding a CoG position and yaw (accepts position targets)
    TRANSFORM = 4   # hovering while the joints move to a named pose
    LAND = 5        # descending until touchdown, then disarm
    GRASP = 6       # grasping an object with vectored thrust
    MANIPULATE = 7  # moving the scene object with the end effectors
    AUTO = 8        # flying the uploaded mission (MAVLink mission protocol)
    RTL = 9         # returning to the takeoff point, then LAND


# MAV_STANDARD_MODE (common.xml) of our modes, for AVAILABLE_MODES / CURRENT_MODE (MAVLink standard modes): a
# ground station that knows nothing of DRAGON learns the names from AVAILABLE_MODES and what each one is from these
MAV_STANDARD_MODE_NON_STANDARD, MAV_STANDARD_MODE_POSITION_HOLD = 0, 1
MAV_STANDARD_MODE_SAFE_RECOVERY, MAV_STANDARD_MODE_MISSION = 5, 6
MAV_STANDARD_MODE_LAND, MAV_STANDARD_MODE_TAKEOFF = 7, 8
MAV_MODE_PROPERTY_NOT_USER_SELECTABLE = 2
STANDARD_MODE = {FlightMode.HOVER: MAV_STANDARD_MODE_POSITION_HOLD, FlightMode.AUTO: MAV_STANDARD_MODE_MISSION,
                 FlightMode.RTL: MAV_STANDARD_MODE_SAFE_RECOVERY, FlightMode.LAND: MAV_STANDARD_MODE_LAND,
                 FlightMode.TAKEOFF: MAV_STANDARD_MODE_TAKEOFF}
# modes a ground station cannot switch to by DO_SET_MODE alone (TRANSFORM needs a pose; GRASP and MANIPULATE are
# entered by their commands)
NOT_SELECTABLE = {FlightMode.TRANSFORM, FlightMode.GRASP, FlightMode.MANIPULATE}


def standard_mode(custom_mode: int) -> int:
    """MAV_STANDARD_MODE of a custom_mode number (NON_STANDARD for modes with no standard equivalent)."""
    try:
        return STANDARD_MODE.get(FlightMode(int(custom_mode)), MAV_STANDARD_MODE_NON_STANDARD)
    except ValueError:
        return MAV_STANDARD_MODE_NON_STANDARD


def custom_mode_of_standard(standard: int) -> int | None:
    """Our custom_mode for a MAV_STANDARD_MODE (None if we have no such mode)."""
    for mode, std in STANDARD_MODE.items():
        if std == standard:
            return int(mode)
    return None


def mode_properties(mode: FlightMode) -> int:
    return MAV_MODE_PROPERTY_NOT_USER_SELECTABLE if mode in NOT_SELECTABLE else 0


def mode_name(custom_mode: int) -> str:
    """Name of a custom_mode number; 'Mode(N)' for a number we do not define (as pymavlink prints it)."""
    try:
        return FlightMode(int(custom_mode)).name
    except (ValueError, TypeError):
        return f"Mode({custom_mode})"


def mode_number(name: str) -> int:
    """custom_mode number of a mode name (case-insensitive); ValueError naming the known modes otherwise."""
    try:
        return int(FlightMode[str(name).strip().upper()])
    except KeyError:
        known = ", ".join(m.name for m in FlightMode)
        raise ValueError(f"unknown flight mode {name!r} (known: {known})") from None


def is_known_mode(custom_mode: float) -> bool:
    """True if `custom_mode` (as it arrives in a float command parameter) is one of our integer mode numbers."""
    try:
        value = float(custom_mode)
    except (TypeError, ValueError):
        return False
    return value.is_integer() and int(value) in FlightMode._value2member_map_


def heartbeat_base_mode(armed: bool) -> int:
    """HEARTBEAT.base_mode: CUSTOM_MODE_ENABLED always (so GCSs decode custom_mode), SAFETY_ARMED when armed."""
    return MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)


def pymavlink_mode_map(mav_type: int = VEHICLE_MAV_TYPE) -> dict[str, dict[str, str]]:
    """The `custom_mode_map.json` content that teaches pymavlink/MAVProxy our mode names for `mav_type`."""
    return {str(int(mav_type)): {str(int(m)): m.name for m in FlightMode}}


def write_pymavlink_mode_map(home: str | Path, mav_type: int = VEHICLE_MAV_TYPE) -> Path:
    """Write `<home>/.pymavlink/custom_mode_map.json` (merging with an existing map) and return its path.

    pymavlink reads the file once, when `pymavlink.mavutil` is first imported, so call this before a ground
    station process starts (e.g. with HOME pointing at a temporary directory in tests).
    """
    path = Path(home) / ".pymavlink" / "custom_mode_map.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    merged: dict = {}
    if path.exists():
        try:
            merged = json.loads(path.read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: existing mode map is not valid JSON ({e}); not overwriting it") from None
        if not isinstance(merged, dict):
            raise ValueError(f"{path}: existing mode map is not a JSON object; not overwriting it")
    merged.update(pymavlink_mode_map(mav_type))
    path.write_text(json.dumps(merged, indent=2, sort_keys=True) + "\n")
    return path
