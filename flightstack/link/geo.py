"""The geodetic anchor of the local (mocap) frame, for ground stations that plan in latitude/longitude.

A mocap arena has no GPS: the local ENU frame is pinned to a fixed geodetic origin, and mission items in global
frames (QGroundControl's `.plan`, MAVProxy's waypoint files) are projected onto it. The origin is PX4 SITL's default
home (47.397742 N, 8.545594 E, 488 m AMSL; PX4-Autopilot `PX4_HOME_LAT/LON/ALT`), so a planner showing PX4 SITL's
map shows ours. The projection is the azimuthal equidistant one PX4 uses for its local frame (PX4
`lib/geo/geo.cpp` map_projection_project / reproject) on a sphere of radius 6371000 m (PX4 CONSTANTS_RADIUS_OF_EARTH);
over an arena's metres it is exact to far below a millimetre.
"""
from __future__ import annotations

import math

ORIGIN_LAT_DEG = 47.397742
ORIGIN_LON_DEG = 8.545594
ORIGIN_ALT_M = 488.0
EARTH_RADIUS_M = 6371000.0


def project(lat_deg: float, lon_deg: float, lat0_deg: float = ORIGIN_LAT_DEG,
            lon0_deg: float = ORIGIN_LON_DEG) -> tuple[float, float]:
    """(north, east) metres of (lat, lon) from the origin (azimuthal equidistant projection)."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    lat0, lon0 = math.radians(lat0_deg), math.radians(lon0_deg)
    sin_lat, cos_lat = math.sin(lat), math.cos(lat)
    cos_dlon = math.cos(lon - lon0)
    arg = min(1.0, max(-1.0, math.sin(lat0) * sin_lat + math.cos(lat0) * cos_lat * cos_dlon))
    c = math.acos(arg)
    k = c / math.sin(c) if abs(c) > 1e-12 else 1.0
    north = k * (math.cos(lat0) * sin_lat - math.sin(lat0) * cos_lat * cos_dlon) * EARTH_RADIUS_M
    east = k * cos_lat * math.sin(lon - lon0) * EARTH_RADIUS_M
    return north, east


def reproject(north: float, east: float, lat0_deg: float = ORIGIN_LAT_DEG,
              lon0_deg: float = ORIGIN_LON_DEG) -> tuple[float, float]:
    """(lat, lon) degrees of the point `north`, `east` metres from the origin (inverse of `project`)."""
    x, y = north / EARTH_RADIUS_M, east / EARTH_RADIUS_M
    c = math.hypot(x, y)
    lat0, lon0 = math.radians(lat0_deg), math.radians(lon0_deg)
    if c < 1e-15:
        return lat0_deg, lon0_deg
    sin_c, cos_c = math.sin(c), math.cos(c)
    lat = math.asin(cos_c * math.sin(lat0) + x * sin_c * math.cos(lat0) / c)
    lon = lon0 + math.atan2(y * sin_c, c * math.cos(lat0) * cos_c - x * math.sin(lat0) * sin_c)
    return math.degrees(lat), math.degrees(lon)
