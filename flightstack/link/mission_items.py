"""Mission items as the MAVLink mission protocol carries them, their validation, and their positions in ENU.

An item is kept in its MISSION_ITEM_INT form (x, y int32, z float), so a mission downloads exactly as it was
uploaded. By the protocol (common.xml MISSION_ITEM_INT): in global frames x, y are latitude, longitude in degE7 and
z is the altitude (AMSL for MAV_FRAME_GLOBAL[_INT], above home for the RELATIVE_ALT frames); in local frames x, y
are metres * 1e4 and z metres (MAV_FRAME_LOCAL_NED: north, east, down from the local origin); items without a
position (MAV_FRAME_MISSION, DO_ commands) carry x, y as plain integers. A MISSION_ITEM (float) is converted to that
form on arrival (degrees * 1e7, metres * 1e4) and back for a MISSION_REQUEST.

Global positions are projected onto the local frame about the geodetic origin of flightstack.link.geo.

Supported items (every other command is refused with MAV_MISSION_UNSUPPORTED):
- NAV_TAKEOFF (22): climb to z (above home) over the takeoff point; x, y ignored.
- NAV_WAYPOINT (16): fly to the position; p1 hold time s, p2 acceptance radius m (0 = MIS_ACC_RAD), p4 yaw deg
  (NED heading; NaN = keep the current yaw).
- NAV_LOITER_TIME (19): fly to the position (lat = lon = 0 in a global frame: here) and hover p1 seconds; p4 yaw
  would be p4 of the spec's "heading required" flag and is not used.
- NAV_LAND (21): fly to the position (global lat = lon = 0: here), then land; p4 yaw deg (NaN keeps it).
- DO_CHANGE_SPEED (178): p1 speed type (0, 1 horizontal, 2 climb, 3 descent), p2 m/s (> 0; -1 no change, -2 back
  to the default).
- DRAGON_TRANSFORM (50100, dialect dragon.xml): p1 pose index into the sorted pose names, p2 minimum duration s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import geo
from .dialect import mavlink as m

MAX_ITEMS = 500
MAX_DISTANCE_M = 1000.0          # a global item further than this from the origin is no mocap arena's
MAX_SPEED = 2.0                  # m/s: the largest DO_CHANGE_SPEED accepted (TKOFF_SPEED and MIS_SPEED maxima)

GLOBAL_FRAMES = {m.MAV_FRAME_GLOBAL, m.MAV_FRAME_GLOBAL_INT}
RELATIVE_FRAMES = {m.MAV_FRAME_GLOBAL_RELATIVE_ALT, m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
LOCAL_FRAMES = {m.MAV_FRAME_LOCAL_NED}
POSITION_FRAMES = GLOBAL_FRAMES | RELATIVE_FRAMES | LOCAL_FRAMES
NAV_COMMANDS = {m.MAV_CMD_NAV_TAKEOFF, m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_LOITER_TIME, m.MAV_CMD_NAV_LAND}
DO_COMMANDS = {m.MAV_CMD_DO_CHANGE_SPEED, m.MAV_CMD_DRAGON_TRANSFORM}
SUPPORTED_COMMANDS = NAV_COMMANDS | DO_COMMANDS
COMMAND_NAMES = {m.MAV_CMD_NAV_TAKEOFF: "NAV_TAKEOFF", m.MAV_CMD_NAV_WAYPOINT: "NAV_WAYPOINT",
                 m.MAV_CMD_NAV_LOITER_TIME: "NAV_LOITER_TIME", m.MAV_CMD_NAV_LAND: "NAV_LAND",
                 m.MAV_CMD_DO_CHANGE_SPEED: "DO_CHANGE_SPEED", m.MAV_CMD_DRAGON_TRANSFORM: "DRAGON_TRANSFORM"}
_INT32 = 2 ** 31


@dataclass(frozen=True, eq=False)
class MissionItem:
    """One item in MISSION_ITEM_INT form (see the module docstring). Equal items carry the same wire fields (NaN
    parameters compare equal: NaN is the protocol's "unused / keep")."""

    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    autocontinue: int = 1

    def __post_init__(self) -> None:
        # the wire's types: params and z float32, the rest integers (so an item equals what comes back)
        for name in ("param1", "param2", "param3", "param4", "z"):
            object.__setattr__(self, name, _f32(getattr(self, name)))
        for name in ("seq", "frame", "command", "x", "y", "autocontinue"):
            object.__setattr__(self, name, int(getattr(self, name)))

    def _key(self) -> tuple:
        return tuple("nan" if isinstance(v, float) and math.isnan(v) else v for v in
                     (self.seq, self.frame, self.command, self.param1, self.param2, self.param3, self.param4, self.x,
                      self.y, self.z, self.autocontinue))

    def __eq__(self, other) -> bool:
        return isinstance(other, MissionItem) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    @property
    def name(self) -> str:
        return COMMAND_NAMES.get(self.command, f"command {self.command}")

    @property
    def has_position(self) -> bool:
        return self.command in NAV_COMMANDS

    def xy_scale(self) -> float:
        """Wire units per natural unit of x, y: 1e7 (degrees) in global frames, 1e4 (metres) in local frames."""
        if not self.has_position:
            return 1.0
        return 1e4 if self.frame in LOCAL_FRAMES else 1e7


class MissionError(ValueError):
    """An item (or mission) refused: `result` is the MAV_MISSION_RESULT for the MISSION_ACK."""

    def __init__(self, result: int, text: str) -> None:
        super().__init__(text)
        self.result = result


def _f32(v) -> float:
    """The value as the wire's float32 carries it (so a file's items equal what the vehicle sends back)."""
    with np.errstate(over="ignore"):
        return float(np.float32(float(v)))


def item_from_int_message(msg) -> MissionItem:
    """MISSION_ITEM_INT -> MissionItem."""
    return MissionItem(int(msg.seq), int(msg.frame), int(msg.command), _f32(msg.param1), _f32(msg.param2),
                       _f32(msg.param3), _f32(msg.param4), int(msg.x), int(msg.y), _f32(msg.z),
                       int(msg.autocontinue))


def item_from_float_message(msg) -> MissionItem:
    """MISSION_ITEM (floats: degrees or metres) -> MissionItem; MissionError if x or y does not fit int32."""
    probe = MissionItem(int(msg.seq), int(msg.frame), int(msg.command))
    scale = probe.xy_scale()
    xy = []
    for value, result in ((msg.x, m.MAV_MISSION_INVALID_PARAM5_X), (msg.y, m.MAV_MISSION_INVALID_PARAM6_Y)):
        v = float(value)
        if not math.isfinite(v) or abs(v * scale) >= _INT32:
            if probe.command in SUPPORTED_COMMANDS and probe.has_position:
                raise MissionError(result, f"Mission: item {probe.seq} ({probe.name}): x/y {v:g} out of range")
            v = 0.0   # an unused parameter of an item without a position
        xy.append(int(round(v * scale)))
    return MissionItem(probe.seq, probe.frame, probe.command, _f32(msg.param1), _f32(msg.param2), _f32(msg.param3),
                       _f32(msg.param4), xy[0], xy[1], _f32(msg.z), int(msg.autocontinue))


def int_message(mav, item: MissionItem, target_system: int, target_component: int, current: bool):
    """The MISSION_ITEM_INT that carries `item`."""
    return mav.mission_item_int_encode(target_system, target_component, item.seq, item.frame, item.command,
                                       int(current), item.autocontinue, item.param1, item.param2, item.param3,
                                       item.param4, item.x, item.y, item.z, m.MAV_MISSION_TYPE_MISSION)


def float_message(mav, item: MissionItem, target_system: int, target_component: int, current: bool):
    """The MISSION_ITEM (floats) that carries `item`."""
    scale = item.xy_scale()
    return mav.mission_item_encode(target_system, target_component, item.seq, item.frame, item.command,
                                   int(current), item.autocontinue, item.param1, item.param2, item.param3,
                                   item.param4, item.x / scale, item.y / scale, item.z, m.MAV_MISSION_TYPE_MISSION)


def _finite(item: MissionItem, index: int, value: float, what: str) -> None:
    if not math.isfinite(value):
        raise MissionError(m.MAV_MISSION_INVALID_PARAM1 + index - 1,
                           f"Mission: item {item.seq} ({item.name}): {what} must be a finite number")


def validate_item(item: MissionItem, pose_names: list[str]) -> None:
    """Raise MissionError (with the MISSION_ACK result) if the vehicle cannot fly `item`; see the module docstring."""
    name, seq = item.name, item.seq
    if item.command not in SUPPORTED_COMMANDS:
        raise MissionError(m.MAV_MISSION_UNSUPPORTED, f"Mission: item {seq}: command {item.command} is not "
                           f"supported (supported: {', '.join(sorted(COMMAND_NAMES.values()))})")
    if item.has_position:
        if item.frame not in POSITION_FRAMES:
            raise MissionError(m.MAV_MISSION_UNSUPPORTED_FRAME, f"Mission: item {seq} ({name}): frame {item.frame} "
                               "unsupported (use a GLOBAL, GLOBAL_RELATIVE_ALT or LOCAL_NED frame)")
        _finite(item, 7, item.z, "z (altitude)")
        if item.frame not in LOCAL_FRAMES and item.command != m.MAV_CMD_NAV_TAKEOFF:
            lat, lon = item.x * 1e-7, item.y * 1e-7
            if not -90.0 <= lat <= 90.0:
                raise MissionError(m.MAV_MISSION_INVALID_PARAM5_X, f"Mission: item {seq} ({name}): latitude "
                                   f"{lat:g} outside -90..90")
            if not -180.0 <= lon <= 180.0:
                raise MissionError(m.MAV_MISSION_INVALID_PARAM6_Y, f"Mission: item {seq} ({name}): longitude "
                                   f"{lon:g} outside -180..180")
            if not (item.x == 0 and item.y == 0 and item.command in (m.MAV_CMD_NAV_LAND, m.MAV_CMD_NAV_LOITER_TIME)):
                north, east = geo.project(lat, lon)
                if math.hypot(north, east) > MAX_DISTANCE_M:
                    raise MissionError(m.MAV_MISSION_INVALID_PARAM5_X, f"Mission: item {seq} ({name}) is "
                                       f"{math.hypot(north, east):.0f} m from the local origin (at most "
                                       f"{MAX_DISTANCE_M:.0f} m)")
        if item.command in (m.MAV_CMD_NAV_TAKEOFF, m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_LOITER_TIME) \
                and item.frame in RELATIVE_FRAMES and not item.z > 0:
            raise MissionError(m.MAV_MISSION_INVALID_PARAM7, f"Mission: item {seq} ({name}): altitude {item.z:g} m "
                               "above home must be > 0")
    if item.command == m.MAV_CMD_NAV_TAKEOFF and item.frame in LOCAL_FRAMES:
        raise MissionError(m.MAV_MISSION_UNSUPPORTED_FRAME, f"Mission: item {seq} (NAV_TAKEOFF): use a "
                           "GLOBAL_RELATIVE_ALT frame (the altitude is above home)")
    if item.command in (m.MAV_CMD_NAV_WAYPOINT, m.MAV_CMD_NAV_LOITER_TIME):
        _finite(item, 1, item.param1, "param1 (time s)")
        if item.param1 < 0:
            raise MissionError(m.MAV_MISSION_INVALID_PARAM1, f"Mission: item {seq} ({name}): time {item.param1:g} s "
                               "must be >= 0")
    if item.command == m.MAV_CMD_NAV_WAYPOINT:
        _finite(item, 2, item.param2, "param2 (acceptance radius m)")
        if item.param2 < 0:
            raise MissionError(m.MAV_MISSION_INVALID_PARAM2, f"Mission: item {seq} ({name}): acceptance radius "
                               f"{item.param2:g} m must be >= 0")
    if item.command == m.MAV_CMD_DO_CHANGE_SPEED:
        if item.param1 not in (0.0, 1.0, 2.0, 3.0):
            raise MissionError(m.MAV_MISSION_INVALID_PARAM1, f"Mission: item {seq} (DO_CHANGE_SPEED): speed type "
                               f"{item.param1:g} must be 0, 1, 2 or 3")
        v = item.param2
        if not (v in (-1.0, -2.0) or (math.isfinite(v) and 0 < v <= MAX_SPEED)):
            raise MissionError(m.MAV_MISSION_INVALID_PARAM2, f"Mission: item {seq} (DO_CHANGE_SPEED): speed {v:g} "
                               f"m/s must be in (0, {MAX_SPEED:g}] (or -1: no change, -2: default)")
    if item.command == m.MAV_CMD_DRAGON_TRANSFORM:
        poses = sorted(pose_names)
        index = item.param1
        if not (math.isfinite(index) and float(index).is_integer() and 0 <= index < len(poses)):
            raise MissionError(m.MAV_MISSION_INVALID_PARAM1, f"Mission: item {seq} (DRAGON_TRANSFORM): pose index "
                               f"{index:g} not in 0..{len(poses) - 1} ({', '.join(poses)})")
        if not (math.isnan(item.param2) or (math.isfinite(item.param2) and item.param2 >= 0)):
            raise MissionError(m.MAV_MISSION_INVALID_PARAM2, f"Mission: item {seq} (DRAGON_TRANSFORM): duration "
                               f"{item.param2:g} s must be >= 0")


def validate_mission(items: list[MissionItem], pose_names: list[str]) -> None:
    """Every item valid, numbered 0..n-1 in order; MissionError for the first that is not."""
    if len(items) > MAX_ITEMS:
        raise MissionError(m.MAV_MISSION_NO_SPACE, f"Mission: {len(items)} items, at most {MAX_ITEMS}")
    for k, item in enumerate(items):
        if item.seq != k:
            raise MissionError(m.MAV_MISSION_INVALID_SEQUENCE, f"Mission: item {k} carries seq {item.seq}")
        validate_item(item, pose_names)


def position_enu(item: MissionItem, home_enu) -> tuple[float, float, float] | None:
    """ENU position (m) of a positioned item for a vehicle whose home is `home_enu`; None for "here" (global
    lat = lon = 0 of a LAND or LOITER_TIME item). NAV_TAKEOFF gives (nan, nan, z): its x, y are the takeoff point's."""
    hx, hy, hz = (float(v) for v in home_enu)
    if item.frame in LOCAL_FRAMES:
        north, east, down = item.x * 1e-4, item.y * 1e-4, item.z
        return east, north, -down
    z = (item.z - geo.ORIGIN_ALT_M) if item.frame in GLOBAL_FRAMES else hz + item.z
    if item.command == m.MAV_CMD_NAV_TAKEOFF:
        return math.nan, math.nan, z
    if item.x == 0 and item.y == 0 and item.command in (m.MAV_CMD_NAV_LAND, m.MAV_CMD_NAV_LOITER_TIME):
        return None
    north, east = geo.project(item.x * 1e-7, item.y * 1e-7)
    return east, north, z
