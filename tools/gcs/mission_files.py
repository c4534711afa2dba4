"""Mission files both ways: QGroundControl's `.plan` (JSON) and the `QGC WPL 110` text format (MAVProxy, Mission
Planner, QGC export), to and from flightstack.link.mission_items.MissionItem (the MISSION_ITEM_INT form).

- `.plan`: mission.items of type "SimpleItem" (command, frame, params[7] with null for NaN, autoContinue); complex
  items (surveys, corridor scans) are refused: the planner must convert them to waypoints first. Written with
  plannedHomePosition (the vehicle's home, or the local frame's geodetic origin).
- `QGC WPL 110`: one item per line, `seq current frame command p1 p2 p3 p4 x y z autocontinue`, tab separated;
  x, y are degrees in global frames and metres in local frames. Lines starting with `#` are comments. Items are
  numbered from 0 as on the vehicle (no separate home line).

Bad input raises MissionFileError naming the file, the line or item, and what is wrong.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from flightstack.link import geo
from flightstack.link.mission_items import MissionError, MissionItem, item_from_float_message

WPL_HEADER = "QGC WPL 110"


class MissionFileError(ValueError):
    pass


def _item(path, where: str, seq, frame, command, p, autocontinue) -> MissionItem:
    try:
        fields = [int(seq), int(frame), int(command)]
        values = [float("nan") if v is None else float(v) for v in p]
    except (TypeError, ValueError):
        raise MissionFileError(f"{path}: {where}: seq, frame, command must be integers and params numbers") from None
    if len(values) != 7:
        raise MissionFileError(f"{path}: {where}: {len(values)} params, expected 7")
    msg = SimpleNamespace(seq=fields[0], frame=fields[1], command=fields[2], param1=values[0], param2=values[1],
                          param3=values[2], param4=values[3], x=values[4], y=values[5], z=values[6],
                          autocontinue=1 if autocontinue else 0)
    try:
        return item_from_float_message(msg)
    except MissionError as e:
        raise MissionFileError(f"{path}: {where}: {e}") from None


def _renumber(path, items: list[MissionItem]) -> list[MissionItem]:
    from dataclasses import replace
    return [replace(it, seq=k) for k, it in enumerate(items)]


MAX_FILE_BYTES = 16 << 20    # a .plan of 10 000 waypoints is ~5 MB; past this it is not a mission file


def _read_text(path) -> str:
    """The file's text (a UTF-8 BOM dropped: Windows editors write one); MissionFileError if it is larger than
    MAX_FILE_BYTES; OSError / UnicodeDecodeError as Path.read_text raises them."""
    with open(path, "rb") as f:
        data = f.read(MAX_FILE_BYTES + 1)
    if len(data) > MAX_FILE_BYTES:
        raise MissionFileError(f"{path}: larger than {MAX_FILE_BYTES >> 20} MiB; not a mission file")
    return data.decode("utf-8-sig")


def read_plan(path) -> list[MissionItem]:
    try:
        data = json.loads(_read_text(path))
    except OSError as e:
        raise MissionFileError(f"{path}: {e.strerror or e}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise MissionFileError(f"{path}: not a JSON .plan file ({e})") from None
    if not isinstance(data, dict) or data.get("fileType") != "Plan" or not isinstance(data.get("mission"), dict):
        raise MissionFileError(f"{path}: not a QGroundControl plan (fileType 'Plan' with a 'mission' object)")
    raw = data["mission"].get("items")
    if not isinstance(raw, list):
        raise MissionFileError(f"{path}: mission.items must be a list")
    items = []
    for k, it in enumerate(raw):
        where = f"mission item {k + 1}"
        if not isinstance(it, dict):
            raise MissionFileError(f"{path}: {where}: not an object")
        if it.get("type") != "SimpleItem":
            raise MissionFileError(f"{path}: {where}: type {it.get('type')!r} not supported (only SimpleItem; "
                                   "convert surveys and patterns to waypoints)")
        for key in ("command", "frame", "params"):
            if key not in it:
                raise MissionFileError(f"{path}: {where}: missing {key!r}")
        if not isinstance(it["params"], list):
            raise MissionFileError(f"{path}: {where}: params must be a list of 7 numbers")
        items.append(_item(path, where, len(items), it["frame"], it["command"], it["params"],
                           it.get("autoContinue", True)))
    return items


def read_wpl(path) -> list[MissionItem]:
    try:
        lines = _read_text(path).splitlines()
    except OSError as e:
        raise MissionFileError(f"{path}: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise MissionFileError(f"{path}: not a text file") from None
    if not lines or lines[0].strip() != WPL_HEADER:
        raise MissionFileError(f"{path}: line 1: expected '{WPL_HEADER}'")
    items = []
    for n, line in enumerate(lines[1:], start=2):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        f = text.split()
        if len(f) != 12:
            raise MissionFileError(f"{path}: line {n}: {len(f)} fields, expected 12 (seq current frame command "
                                   "p1 p2 p3 p4 x y z autocontinue)")
        try:
            seq = int(f[0])
        except ValueError:
            raise MissionFileError(f"{path}: line {n}: seq {f[0]!r} is not an integer") from None
        if seq != len(items):
            raise MissionFileError(f"{path}: line {n}: seq {seq}, expected {len(items)}")
        try:
            autocontinue = int(f[11])
        except ValueError:
            raise MissionFileError(f"{path}: line {n}: autocontinue {f[11]!r} is not 0 or 1") from None
        items.append(_item(path, f"line {n}", seq, f[2], f[3], f[4:11], autocontinue))
    return items


def read_mission(path) -> list[MissionItem]:
    """Items of a `.plan` or `QGC WPL 110` file (recognised by content)."""
    try:
        head = _read_text(path)[:64].lstrip()
    except OSError as e:
        raise MissionFileError(f"{path}: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise MissionFileError(f"{path}: not a text file") from None
    items = read_plan(path) if head.startswith("{") else read_wpl(path)
    return _renumber(path, items)


def _natural(item: MissionItem) -> tuple[float, float]:
    scale = item.xy_scale()
    return item.x / scale, item.y / scale


def _json_number(v: float, exact: bool = False):
    """JSON for a float32 parameter (shortest text that reads back the same), null for NaN; `exact`: x, y."""
    if not math.isfinite(v):
        return None
    if float(v).is_integer() and abs(v) < 1e15:
        return int(v)
    return v if exact else float(str(np.float32(v)))


def write_plan(path, items: list[MissionItem], home_lat_lon_alt=None) -> None:
    home = list(home_lat_lon_alt) if home_lat_lon_alt else [geo.ORIGIN_LAT_DEG, geo.ORIGIN_LON_DEG, geo.ORIGIN_ALT_M]
    out = []
    for k, it in enumerate(items):
        x, y = _natural(it)
        out.append({"type": "SimpleItem", "autoContinue": bool(it.autocontinue), "command": it.command,
                    "doJumpId": k + 1, "frame": it.frame,
                    "params": [_json_number(v) for v in (it.param1, it.param2, it.param3, it.param4)]
                    + [_json_number(x, True), _json_number(y, True), _json_number(it.z)]})
    plan = {"fileType": "Plan", "groundStation": "dragon", "version": 1,
            "geoFence": {"circles": [], "polygons": [], "version": 2},
            "rallyPoints": {"points": [], "version": 2},
            "mission": {"version": 2, "firmwareType": 0, "vehicleType": 2, "cruiseSpeed": 0.3, "hoverSpeed": 0.3,
                        "plannedHomePosition": home, "items": out}}
    Path(path).write_text(json.dumps(plan, indent=4) + "\n")


def _wpl_number(v: float) -> str:
    """Shortest text that reads back as the same float32 (the wire's type)."""
    return "nan" if math.isnan(v) else str(np.float32(v))


def _xy_text(item: MissionItem, v: float) -> str:
    scale = item.xy_scale()
    return f"{v:.7f}" if scale == 1e7 else f"{v:.4f}" if scale == 1e4 else str(int(v))


def write_wpl(path, items: list[MissionItem]) -> None:
    lines = [WPL_HEADER]
    for it in items:
        x, y = _natural(it)
        fields = [_wpl_number(v) for v in (it.param1, it.param2, it.param3, it.param4)]
        fields += [_xy_text(it, x), _xy_text(it, y), _wpl_number(it.z)]
        lines.append("\t".join([str(it.seq), "1" if it.seq == 0 else "0", str(it.frame), str(it.command)]
                               + fields + [str(it.autocontinue)]))
    Path(path).write_text("\n".join(lines) + "\n")


def write_mission(path, items: list[MissionItem], home_lat_lon_alt=None) -> None:
    """`.plan` when the name ends in .plan, else QGC WPL 110."""
    if str(path).endswith(".plan"):
        write_plan(path, items, home_lat_lon_alt)
    else:
        write_wpl(path, items)
