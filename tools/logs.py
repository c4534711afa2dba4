"""Flight logs: read a .tlog, summarise it, and plot what an engineer looks at after a flight (CSV export in ENU
with units: tools/log_export.py).

    from tools.logs import read_tlog, summarize, plot_log
    log = read_tlog("flight.tlog")                    # every decodable packet, with wall and vehicle time
    report = summarize(log)                           # JSON-ready dict (dragon log summary --json)
    paths = plot_log("flight.tlog", "plots/")         # PNGs; list of paths (what `dragon sitl --plots` calls)

Time: `t` is the vehicle's clock in seconds (time_boot_ms / time_usec of its messages; simulation time in SITL), so
plots of a lockstep run show simulated seconds. Messages without a time field (HEARTBEAT, STATUSTEXT, the ground
station's commands) get the vehicle time interpolated at their wall-clock record time. A tlog the GcsLink appended to
across restarts holds several boots: each later boot continues the time axis where the previous one ended.
Frames: ENU world / FLU body like the flight stack (MAVLink's NED/FRD converted once, here, via params.frames).
The format (8-byte big-endian microseconds, then one raw MAVLink packet) is pymavlink's; corrupt bytes are skipped
and counted, never fatal.
"""
from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flightstack.link.dialect import mavlink as dialect
from flightstack.link.encode import heading_enu
from flightstack.link.modes import mode_name
from params import frames

SEVERITY_NAMES = ("EMERGENCY", "ALERT", "CRITICAL", "ERROR", "WARNING", "NOTICE", "INFO", "DEBUG")
MAV_TYPE_GCS = dialect.MAV_TYPE_GCS
MAV_AUTOPILOT_INVALID = dialect.MAV_AUTOPILOT_INVALID
FLYING_MODES = ("TAKEOFF", "HOVER", "TRANSFORM", "LAND", "GRASP", "MANIPULATE")
# requests ground stations send while connecting or monitoring: not events of the flight
ROUTINE_COMMANDS = {dialect.MAV_CMD_REQUEST_MESSAGE, dialect.MAV_CMD_RUN_PREARM_CHECKS,
                    dialect.MAV_CMD_SET_MESSAGE_INTERVAL, dialect.MAV_CMD_GET_MESSAGE_INTERVAL,
                    dialect.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, dialect.MAV_CMD_GET_HOME_POSITION}
_MAX_RECORD_GAP_US = 7 * 24 * 3600 * 10 ** 6   # a "timestamp" this far from the last one means we lost sync


class LogError(ValueError):
    """A file that is not a readable tlog (missing, empty, nothing decodable)."""


@dataclass
class Entry:
    wall: float          # s since the epoch (the record's timestamp)
    t: float             # vehicle time, s (continuous over boots)
    msg: object


@dataclass
class Tlog:
    """A decoded tlog: entries per message type in file order, plus bookkeeping."""
    path: Path
    size: int
    records: int = 0
    bad_records: int = 0             # records whose packet did not decode (CRC, unknown id)
    skipped_bytes: int = 0           # bytes skipped to resynchronise
    by_type: dict[str, list[Entry]] = field(default_factory=dict)
    order: list[Entry] = field(default_factory=list)
    vehicle: tuple[int, int] | None = None
    boots: int = 0
    lost_packets: int = 0            # gaps in the vehicle's sequence numbers

    # ------------------------------------------------------------------ access
    def entries(self, mtype: str, vehicle_only: bool = True) -> list[Entry]:
        es = self.by_type.get(mtype, [])
        if vehicle_only and self.vehicle is not None:
            es = [e for e in es if (e.msg.get_srcSystem(), e.msg.get_srcComponent()) == self.vehicle]
        return es

    def has(self, mtype: str) -> bool:
        return bool(self.entries(mtype))

    def series(self, mtype: str, fieldname: str):
        """(t, values) of one field; arrays come as 2-D (samples x length)."""
        es = self.entries(mtype)
        t = np.array([e.t for e in es], dtype=float)
        vals = [getattr(e.msg, fieldname) for e in es]
        return t, np.array(vals, dtype=float) if vals else np.zeros((0,))

    @property
    def t_range(self) -> tuple[float, float] | None:
        ts = [e.t for e in self.order if math.isfinite(e.t)]
        return (min(ts), max(ts)) if ts else None


def _msg_time(msg) -> float | None:
    d = msg.__dict__
    if "time_usec" in d and msg.get_type() not in ("TIMESYNC", "PING", "SYSTEM_TIME"):
        return d["time_usec"] * 1e-6
    if "time_boot_ms" in d:
        return d["time_boot_ms"] * 1e-3
    return None


def _split_records(data: bytes):
    """(timestamp_us, packet bytes, skipped) for every record; resynchronises on junk."""
    i, n = 0, len(data)
    last_ts = None
    skipped = 0
    while i + 8 + 8 <= n:
        magic = data[i + 8]
        if magic == 0xFD:
            total = 12 + data[i + 9] + (13 if data[i + 10] & 1 else 0)
        elif magic == 0xFE:
            total = 8 + data[i + 9]
        else:
            total = -1
        ts = int.from_bytes(data[i:i + 8], "big")
        plausible = last_ts is None or abs(ts - last_ts) < _MAX_RECORD_GAP_US
        if total < 0 or not plausible or i + 8 + total > n:
            i += 1
            skipped += 1
            continue
        yield ts, data[i + 8:i + 8 + total], skipped
        skipped = 0
        last_ts = ts
        i += 8 + total
    if n - i > 0:
        yield None, b"", skipped + (n - i)


def read_tlog(path, progress=None) -> Tlog:
    """Decode the whole tlog (LogError if it cannot be read or holds no MAVLink at all)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise LogError(f"{path}: cannot read ({e.strerror or e})") from None
    log = Tlog(p, len(data))
    parser = dialect.MAVLink(None)
    stamped: list[tuple[float, object]] = []
    for k, (ts, packet, skipped) in enumerate(_split_records(data)):
        log.skipped_bytes += skipped
        if ts is None:
            break
        log.records += 1
        try:
            msg = parser.decode(bytearray(packet))
        except Exception:  # noqa: BLE001 - any undecodable packet (CRC, unknown id, truncated) is counted
            log.bad_records += 1
            continue
        stamped.append((ts * 1e-6, msg))
        if progress is not None and k % 2000 == 0:
            progress(k, len(data))
    if not stamped:
        raise LogError(f"{path}: no MAVLink packets found ({len(data)} bytes)")
    log.vehicle = _find_vehicle([m for _, m in stamped])
    _assign_times(log, stamped)
    return log


def _find_vehicle(msgs) -> tuple[int, int] | None:
    hb = Counter((m.get_srcSystem(), m.get_srcComponent()) for m in msgs
                 if m.get_type() == "HEARTBEAT" and m.type != MAV_TYPE_GCS and m.autopilot != MAV_AUTOPILOT_INVALID)
    if hb:
        return hb.most_common(1)[0][0]
    return None


def _assign_times(log: Tlog, stamped) -> None:
    """Vehicle time for every entry (continuous over boots) and the vehicle's sequence gaps."""
    veh = log.vehicle
    offset = 0.0
    last_raw = None
    seg_end = 0.0
    boots = 1
    anchors_wall, anchors_t = [], []
    times: list[float | None] = []
    last_seq = None
    for wall, msg in stamped:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        raw = _msg_time(msg) if (veh is None or src == veh) else None
        if src == veh:
            seq = msg.get_seq()
            if last_seq is not None:
                gap = (seq - last_seq - 1) % 256
                log.lost_packets += 0 if gap == 255 else gap
            last_seq = seq
        if raw is not None:
            if last_raw is not None and raw < last_raw - 1.0:   # the vehicle restarted
                offset = seg_end
                boots += 1
            last_raw = raw
            t = raw + offset
            seg_end = max(seg_end, t)
            anchors_wall.append(wall)
            anchors_t.append(t)
            times.append(t)
        else:
            times.append(None)
    log.boots = boots if anchors_t else 0
    if anchors_t:
        aw, at = np.array(anchors_wall), np.maximum.accumulate(np.array(anchors_t))
    for (wall, msg), t in zip(stamped, times):
        if t is None:
            t = float(np.interp(wall, aw, at)) if anchors_t else wall - stamped[0][0]
        e = Entry(wall, t, msg)
        log.order.append(e)
        log.by_type.setdefault(msg.get_type(), []).append(e)


# ============================================================================================ summary
def _text(msg) -> str:
    raw = msg.text
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).split(b"\0", 1)[0].decode("ascii", "replace")
    return str(raw).split("\0", 1)[0]


def status_texts(log: Tlog) -> list[dict]:
    """The vehicle's STATUSTEXTs with chunked ones joined."""
    from tools.gcs.client import TextAssembler
    asm = TextAssembler()
    out = []
    for e in log.entries("STATUSTEXT"):
        text = asm.join(e.msg)
        if text is None:
            continue
        sev = int(e.msg.severity)
        out.append({"t": round(e.t, 3), "severity": SEVERITY_NAMES[sev] if 0 <= sev < 8 else str(sev),
                    "text": text})
    return out


def _sync_name(msg) -> str:
    raw = msg.name
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).split(b"\0", 1)[0].decode("ascii", "replace")
    return str(raw).split("\0", 1)[0]


def mode_timeline(log: Tlog) -> list[dict]:
    """[{t, mode, armed, system_status}] at every change of the vehicle's mode or arming state.

    From the 1 Hz HEARTBEAT, and, in `dragon sitl` logs, also from the lockstep sync markers (DEBUG_FLOAT_ARRAY
    "SYNC" every 0.1 s of simulation time, carrying custom_mode and armed; flightstack/runtime/sync.py), so short
    modes and the final disarm show there at 0.1 s resolution."""
    from flightstack.runtime.sync import MARKER_NAME, W_ARMED, W_MODE
    obs = []
    for e in log.entries("HEARTBEAT"):
        m = e.msg
        if m.type == MAV_TYPE_GCS or m.autopilot == MAV_AUTOPILOT_INVALID:
            continue
        obs.append((e.t, int(m.custom_mode), bool(m.base_mode & dialect.MAV_MODE_FLAG_SAFETY_ARMED),
                    int(m.system_status)))
    for e in log.entries("DEBUG_FLOAT_ARRAY"):
        m = e.msg
        if _sync_name(m) == MARKER_NAME and len(m.data) > W_ARMED and math.isfinite(m.data[W_MODE]):
            obs.append((e.t, int(round(m.data[W_MODE])), bool(m.data[W_ARMED] > 0.5), None))
    obs.sort(key=lambda o: o[0])
    out, last, status = [], None, None
    for t, mode, armed, st in obs:
        status = st if st is not None else status
        state = (mode_name(mode), armed)
        if state != last:
            out.append({"t": round(t, 3), "mode": state[0], "armed": state[1], "system_status": status})
            last = state
        elif out and st is not None and out[-1]["system_status"] != st:
            out.append({"t": round(t, 3), "mode": state[0], "armed": state[1], "system_status": st})
    return out


def _commands(log: Tlog) -> list[dict]:
    """Commands the ground stations sent and the vehicle's answers, in order."""
    from tools.gcs.client import command_name, result_name
    veh = log.vehicle
    out, pending = [], {}
    for e in log.order:
        m = e.msg
        mtype = m.get_type()
        src = (m.get_srcSystem(), m.get_srcComponent())
        if mtype in ("COMMAND_LONG", "COMMAND_INT") and src != veh:
            if m.command in ROUTINE_COMMANDS or (mtype == "COMMAND_LONG" and m.confirmation > 0):
                continue   # routine requests and re-sends
            item = {"t": round(e.t, 3), "command": command_name(m.command), "from": f"{src[0]}:{src[1]}",
                    "result": None}
            pending[(m.command, src)] = item
            out.append(item)
        elif mtype == "DRAGON_TRANSFORM_REQUEST" and src != veh:
            pose = m.pose if isinstance(m.pose, str) else bytes(m.pose).split(b"\0")[0].decode("ascii", "replace")
            item = {"t": round(e.t, 3), "command": f"MAV_CMD_DRAGON_TRANSFORM ({pose})", "from": f"{src[0]}:{src[1]}",
                    "result": None}
            pending[(dialect.MAV_CMD_DRAGON_TRANSFORM, src)] = item
            out.append(item)
        elif mtype == "COMMAND_ACK" and src == veh:
            key = (m.command, (m.target_system, m.target_component))
            item = pending.pop(key, None)
            if item is not None and item["result"] is None:
                item["result"] = result_name(m.result)
    return out


def _param_events(log: Tlog) -> tuple[list[dict], list[dict]]:
    """(parameter changes, PARAM_ERRORs the vehicle sent). A change is a PARAM_VALUE that answers a ground
    station's PARAM_SET ("requested" holds what was asked, "old" the value known before, None if the log did not
    show it) or that differs from the value the log showed before (a change made elsewhere)."""
    from tools.gcs.params import PARAM_ERROR_NAMES, param_id, param_value
    changes, errors, known, pending = [], [], {}, {}
    for e in log.order:
        m = e.msg
        mtype = m.get_type()
        src = (m.get_srcSystem(), m.get_srcComponent())
        if mtype == "PARAM_SET" and src != log.vehicle:
            pending[param_id(m)] = (param_value(m), f"{src[0]}:{src[1]}")
        elif mtype == "PARAM_VALUE" and src == log.vehicle:
            name, value = param_id(m), param_value(m)
            asked = pending.pop(name, None)
            if asked is not None or (name in known and known[name] != value):
                changes.append({"t": round(e.t, 3), "name": name, "old": known.get(name), "value": value,
                                "requested": None if asked is None else asked[0],
                                "from": None if asked is None else asked[1]})
            known[name] = value
        elif mtype == "PARAM_ERROR" and src == log.vehicle:
            name = param_id(m)
            asked = pending.pop(name, None)
            errors.append({"t": round(e.t, 3), "name": name, "error": PARAM_ERROR_NAMES.get(m.error, str(m.error)),
                           "requested": None if asked is None else asked[0]})
    return changes, errors


def _rms(a: np.ndarray) -> list[float]:
    return [round(float(x), 5) for x in np.sqrt(np.mean(a ** 2, axis=0))] if len(a) else []


def _mode_at(timeline: list[dict], t: np.ndarray) -> np.ndarray:
    """Mode name at each time (the last change at or before it)."""
    if not timeline:
        return np.array(["?"] * len(t))
    times = np.array([c["t"] for c in timeline])
    modes = np.array([c["mode"] for c in timeline])
    idx = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(modes) - 1)
    return modes[idx]


def summarize(log: Tlog) -> dict:
    """Everything `dragon log summary` reports, as a JSON-ready dict."""
    from tools.gcs.state import branch_mode
    tr = log.t_range
    walls = [e.wall for e in log.order]
    timeline = mode_timeline(log)
    texts = status_texts(log)
    commands = _commands(log)
    param_changes, param_errors = _param_events(log)
    # time in each mode
    time_in: dict[str, float] = {}
    end = tr[1] if tr else 0.0
    for a, b in zip(timeline, timeline[1:] + [{"t": end}]):
        time_in[a["mode"]] = round(time_in.get(a["mode"], 0.0) + max(0.0, b["t"] - a["t"]), 3)
    transitions = [{"t": b["t"], "from": a["mode"], "to": b["mode"]} for a, b in zip(timeline, timeline[1:])
                   if a["mode"] != b["mode"]]
    arming = [{"t": b["t"], "event": "armed" if b["armed"] else "disarmed"}
              for a, b in zip([{"armed": False}] + timeline, timeline) if a["armed"] != b["armed"]]
    status_changes = [{"t": b["t"], "system_status": b["system_status"]}
                      for a, b in zip(timeline, timeline[1:]) if a["system_status"] != b["system_status"]]
    # loop statistics (DRAGON_LOOP_STATUS windows)
    loop = None
    ls = log.entries("DRAGON_LOOP_STATUS")
    if ls:
        ms = [e.msg for e in ls]
        p50 = np.array([m.tick_us_p50 for m in ms])
        loop = {"windows": len(ms), "rate_hz": float(ms[-1].rate_hz), "ticks_total": int(ms[-1].ticks_total),
                "overruns_total": int(ms[-1].overruns_total), "long_loops": int(sum(m.long_loops for m in ms)),
                "overruns_in_windows": int(sum(m.overruns for m in ms)),
                "tick_us_p50_median": round(float(np.median(p50)), 1),
                "tick_us_p99_max": round(float(max(m.tick_us_p99 for m in ms)), 1),
                "tick_us_max": round(float(max(m.tick_us_max for m in ms)), 1)}
    sys_status = log.entries("SYS_STATUS")
    if sys_status and loop is not None:
        loads = np.array([e.msg.load / 10.0 for e in sys_status])
        loop["load_pct_mean"] = round(float(loads.mean()), 1)
        loop["load_pct_max"] = round(float(loads.max()), 1)
    # allocation and tracking (DRAGON_CONTROL_STATUS)
    alloc = tracking = None
    cs = log.entries("DRAGON_CONTROL_STATUS")
    if cs:
        ms = [e.msg for e in cs]
        t = np.array([e.t for e in cs])
        branches = Counter(branch_mode(m.branch) for m in ms)
        alloc = {"samples": len(ms), "branch_fraction": {k: round(v / len(ms), 4) for k, v in sorted(branches.items())},
                 "saturated_samples": sum(1 for m in ms if m.branch & dialect.DRAGON_ALLOC_BRANCH_SATURATED),
                 "not_converged_samples": sum(1 for m in ms if m.branch & dialect.DRAGON_ALLOC_BRANCH_NOT_CONVERGED),
                 "f_min_min": round(float(min(m.f_min for m in ms)), 4),
                 "tau_min_min": round(float(min(m.tau_min for m in ms)), 4),
                 "residual_max": float(max(m.residual for m in ms))}
        modes = _mode_at(timeline, t)
        pos = np.array([frames.vec_ned_to_enu(m.pos_error) for m in ms])
        att = np.array([frames.vec_frd_to_flu(m.att_error) for m in ms])
        tracking = {}
        for mode in sorted(set(modes) & set(FLYING_MODES)):
            sel = modes == mode
            tracking[mode] = {"samples": int(sel.sum()), "rms_pos_err_m": _rms(pos[sel]),
                              "rms_att_err_rad": _rms(att[sel]),
                              "max_att_err_rad": round(float(np.max(np.linalg.norm(att[sel], axis=1))), 5)}
    errors = [x for x in texts if x["severity"] in ("EMERGENCY", "ALERT", "CRITICAL", "ERROR")]
    warnings = [x for x in texts if x["severity"] == "WARNING"]
    refused = [c for c in commands if c["result"] not in (None, "ACCEPTED", "IN_PROGRESS")]
    unanswered = [c for c in commands if c["result"] is None]
    counts = Counter(e.msg.get_type() for e in log.order)
    return {
        "file": str(log.path), "bytes": log.size, "records": log.records, "messages": len(log.order),
        "bad_records": log.bad_records, "skipped_bytes": log.skipped_bytes,
        "vehicle": None if log.vehicle is None else f"{log.vehicle[0]}:{log.vehicle[1]}",
        "sources": {f"{s}:{c}": n for (s, c), n in sorted(Counter((e.msg.get_srcSystem(), e.msg.get_srcComponent())
                                                                    for e in log.order).items())},
        "boots": log.boots,
        "wall_start": min(walls), "wall_duration_s": round(max(walls) - min(walls), 3),
        "vehicle_time_s": None if tr is None else [round(tr[0], 3), round(tr[1], 3)],
        "duration_s": None if tr is None else round(tr[1] - tr[0], 3),
        "lost_packets": log.lost_packets,
        "modes": timeline, "transitions": transitions, "time_in_mode_s": time_in, "arming": arming,
        "system_status_changes": status_changes,
        "status_texts": texts,
        "commands": commands,
        "param_changes": param_changes,
        "errors": {"status_texts": errors, "warnings": len(warnings), "refused_commands": refused,
                   "unanswered_commands": unanswered, "param_errors": param_errors},
        "loop": loop, "allocation": alloc, "tracking": tracking,
        "message_counts": dict(sorted(counts.items())),
    }


def format_summary(s: dict) -> str:
    """The summary as text for a terminal."""
    lines = [f"{s['file']}: {s['messages']} messages ({s['bytes']} bytes), vehicle {s['vehicle']}, "
             f"{s['boots']} boot(s)"]
    vt = s["vehicle_time_s"]
    lines.append(f"duration {s['duration_s']} s vehicle time ({vt[0] if vt else '-'} .. {vt[1] if vt else '-'}), "
                 f"{s['wall_duration_s']} s wall clock; lost packets {s['lost_packets']}, bad records "
                 f"{s['bad_records']}, skipped bytes {s['skipped_bytes']}")
    lines.append("modes:")
    from tools.gcs.state import MAV_STATE_NAMES
    for m in s["modes"]:
        status = MAV_STATE_NAMES.get(m["system_status"], "") if m["system_status"] is not None else ""
        lines.append(f"  {m['t']:9.2f}  {m['mode']:<10} {'armed' if m['armed'] else 'disarmed':<9} {status}")
    lines.append("time in mode: " + ", ".join(f"{k} {v:.1f} s" for k, v in s["time_in_mode_s"].items()))
    lines.append("arming: " + (", ".join(f"{a['event']} at {a['t']:.2f}" for a in s["arming"]) or "never armed"))
    if s["commands"]:
        lines.append("commands:")
        for c in s["commands"]:
            lines.append(f"  {c['t']:9.2f}  {c['command']:<32} {c['result'] or 'NO ANSWER'}")
    if s["param_changes"]:
        lines.append("parameter changes:")
        for c in s["param_changes"]:
            old = "?" if c["old"] is None else f"{c['old']:g}"
            asked = "" if c["requested"] is None or c["requested"] == c["value"] else \
                f" (requested {c['requested']:g}: refused)"
            lines.append(f"  {c['t']:9.2f}  {c['name']} {old} -> {c['value']:g}{asked}")
    lines.append("status texts:")
    for x in s["status_texts"]:
        lines.append(f"  {x['t']:9.2f}  {x['severity']:<9} {x['text']}")
    err = s["errors"]
    lines.append(f"errors: {len(err['status_texts'])} error texts, {err['warnings']} warnings, "
                 f"{len(err['refused_commands'])} refused and {len(err['unanswered_commands'])} unanswered "
                 f"commands, {len(err['param_errors'])} parameter errors")
    for x in err["status_texts"]:
        lines.append(f"  {x['t']:9.2f}  {x['severity']:<9} {x['text']}")
    if s["loop"]:
        lp = s["loop"]
        lines.append(f"loop: {lp['rate_hz']:g} Hz, {lp['ticks_total']} ticks, {lp['overruns_total']} overruns, "
                     f"{lp['long_loops']} long loops, tick p50 {lp['tick_us_p50_median']} us, p99 max "
                     f"{lp['tick_us_p99_max']} us, max {lp['tick_us_max']} us"
                     + (f", load {lp['load_pct_mean']}% mean / {lp['load_pct_max']}% max" if "load_pct_mean" in lp
                        else ""))
    if s["allocation"]:
        a = s["allocation"]
        lines.append("allocation: " + ", ".join(f"{k} {v * 100:.1f}%" for k, v in a["branch_fraction"].items())
                     + f"; saturated {a['saturated_samples']}, not converged {a['not_converged_samples']}; "
                       f"min f_min {a['f_min_min']} N, min tau_min {a['tau_min_min']} Nm")
    if s["tracking"]:
        for mode, tr in s["tracking"].items():
            lines.append(f"tracking {mode}: rms e_r {tr['rms_pos_err_m']} m, rms e_R {tr['rms_att_err_rad']} rad, "
                         f"max |e_R| {tr['max_att_err_rad']} rad ({tr['samples']} samples)")
    return "\n".join(lines) + "\n"


# ============================================================================================ plots
@dataclass
class Figure:
    """A figure and the series it shows: {legend label: number of points} (written into the PNG's metadata)."""
    name: str
    fig: object
    series: dict[str, int] = field(default_factory=dict)


def _plot(ax, fig: Figure, t, y, label, **kw):
    ax.plot(t, y, label=label, **kw)
    fig.series[label] = int(len(t))


class Marks(list):
    """The mode timeline (a list, as mode_timeline returns it) plus the parameter changes, for marking plots."""

    def __init__(self, timeline: list[dict], params: list[dict] | None = None) -> None:
        super().__init__(timeline)
        self.params = list(params or [])


def _marks(ax, timeline, label: bool = False) -> None:
    """Mode changes as grey dotted lines and parameter changes as red dashed ones (named on the top axis when
    `label`), so the effect of a retuned gain lines up with the moment it was set."""
    prev = None
    for c in timeline:
        state = (c["mode"], c["armed"])
        if prev is not None and state != prev:
            ax.axvline(c["t"], color="0.6", lw=0.7, ls=":")
            if label:
                ax.text(c["t"], 1.0, f" {c['mode']}", transform=ax.get_xaxis_transform(), fontsize=7,
                        rotation=90, va="top", ha="left", color="0.35")
        prev = state
    groups: list[list[dict]] = []          # changes within 0.5 s of each other share one line (a file load)
    for p in getattr(timeline, "params", []):
        if groups and p["t"] - groups[-1][0]["t"] <= 0.5:
            groups[-1].append(p)
        else:
            groups.append([p])
    for g in groups:
        ax.axvline(g[0]["t"], color="tab:red", lw=0.8, ls="--", alpha=0.7)
        if label:
            text = ", ".join(f"{p['name']}={p['value']:g}" for p in g[:3]) + (f" +{len(g) - 3}" if len(g) > 3 else "")
            ax.text(g[0]["t"], 0.0, f" {text}", transform=ax.get_xaxis_transform(), fontsize=7,
                    rotation=90, va="bottom", ha="left", color="tab:red")


def _new(name: str, rows: int, title: str, height: float = 2.3):
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    f, axes = plt.subplots(rows, 1, figsize=(10, height * rows + 0.6), sharex=True, squeeze=False)
    f.suptitle(title)
    return Figure(name, f), [a[0] for a in axes]


def _finish(fig: Figure, axes, timeline) -> Figure:
    for i, ax in enumerate(axes):
        _marks(ax, timeline, label=(i == 0))
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=7, ncol=4)
    axes[-1].set_xlabel("vehicle time t [s]")
    fig.fig.tight_layout()
    return fig


def _enu_rows(values) -> np.ndarray:
    a = np.asarray(values, dtype=float).reshape(-1, 3)
    return np.column_stack([a[:, 1], a[:, 0], -a[:, 2]])


def _flu_rows(values) -> np.ndarray:
    a = np.asarray(values, dtype=float).reshape(-1, 3)
    return np.column_stack([a[:, 0], -a[:, 1], -a[:, 2]])


def fig_position(log: Tlog, timeline) -> Figure | None:
    lp, cs = log.entries("LOCAL_POSITION_NED"), log.entries("DRAGON_CONTROL_STATUS")
    if not lp and not cs:
        return None
    fig, axes = _new("position", 4, "CoG position (ENU) with target and error e_r")
    if lp:
        t = np.array([e.t for e in lp])
        p = _enu_rows([(e.msg.x, e.msg.y, e.msg.z) for e in lp])
    if cs:
        tc = np.array([e.t for e in cs])
        tgt = _enu_rows([e.msg.cog_target for e in cs])
        err = _enu_rows([e.msg.pos_error for e in cs])
    else:
        pt = log.entries("POSITION_TARGET_LOCAL_NED")
        tc = np.array([e.t for e in pt])
        tgt = _enu_rows([(e.msg.x, e.msg.y, e.msg.z) for e in pt]) if pt else np.zeros((0, 3))
        err = None
    for i, axis in enumerate("xyz"):
        ax = axes[i]
        ax.set_ylabel(f"{axis} [m]")
        if lp:
            _plot(ax, fig, t, p[:, i], f"{axis}")
        if len(tc):
            _plot(ax, fig, tc, tgt[:, i], f"{axis} target", ls="--")
    axes[3].set_ylabel("e_r [m]")
    if err is not None:
        for i, axis in enumerate("xyz"):
            _plot(axes[3], fig, tc, err[:, i], f"e_r {axis}")
    return _finish(fig, axes, timeline)


def _attitude_rows(log: Tlog):
    aq = log.entries("ATTITUDE_QUATERNION")
    if aq:
        t = np.array([e.t for e in aq])
        rpy = np.array([frames.rpy_from_rot(frames.rot_ned_frd_to_enu_flu(frames.quat_to_rot(
            (e.msg.q1, e.msg.q2, e.msg.q3, e.msg.q4)))) for e in aq])
        return t, rpy
    at = log.entries("ATTITUDE")
    if at:
        t = np.array([e.t for e in at])
        rpy = np.array([frames.rpy_from_rot(frames.rot_ned_frd_to_enu_flu(frames.rot_from_rpy(
            e.msg.roll, e.msg.pitch, e.msg.yaw))) for e in at])
        return t, rpy
    return None


def fig_attitude(log: Tlog, timeline) -> Figure | None:
    att = _attitude_rows(log)
    cs = log.entries("DRAGON_CONTROL_STATUS")
    if att is None and not cs:
        return None
    fig, axes = _new("attitude", 4, "{CoG} attitude (ENU/FLU, ZYX) with target and error e_R")
    if cs:
        tc = np.array([e.t for e in cs])
        yaw_t = np.array([heading_enu(e.msg.yaw_target) for e in cs])
        err = _flu_rows([e.msg.att_error for e in cs])
    for i, name in enumerate(("roll", "pitch", "yaw")):
        ax = axes[i]
        ax.set_ylabel(f"{name} [deg]")
        if att is not None:
            _plot(ax, fig, att[0], np.degrees(att[1][:, i]), name)
        if cs:
            target = np.degrees(yaw_t) if i == 2 else np.zeros(len(tc))
            _plot(ax, fig, tc, target, f"{name} target" + ("" if i == 2 else " (level {CoG})"), ls="--")
    axes[3].set_ylabel("e_R [deg]")
    if cs:
        for i, name in enumerate(("roll", "pitch", "yaw")):
            _plot(axes[3], fig, tc, np.degrees(err[:, i]), f"e_R {name}")
    return _finish(fig, axes, timeline)


def fig_rotors(log: Tlog, timeline) -> Figure | None:
    cs = log.entries("DRAGON_CONTROL_STATUS")
    if not cs:
        return None
    n = max(int(e.msg.n_rotors) for e in cs)
    if n == 0:
        return None
    fig, axes = _new("rotors", 3, "Per-rotor thrust and vectoring angles (cf. paper Fig. 13 a/b)")
    t = np.array([e.t for e in cs])
    thrust = np.array([e.msg.thrust[:n] for e in cs])
    phi = np.degrees(np.array([e.msg.phi[:n] for e in cs]))
    theta = np.degrees(np.array([e.msg.theta[:n] for e in cs]))
    axes[0].set_ylabel("thrust lambda [N]")
    axes[1].set_ylabel("phi [deg]")
    axes[2].set_ylabel("theta [deg]")
    for i in range(n):
        _plot(axes[0], fig, t, thrust[:, i], f"lambda_{i + 1}")
        _plot(axes[1], fig, t, phi[:, i], f"phi_{i + 1}")
        _plot(axes[2], fig, t, theta[:, i], f"theta_{i + 1}")
    axes[0].set_title("(a) thrust", fontsize=9, loc="left")
    axes[1].set_title("(b) gimbal roll phi", fontsize=9, loc="left")
    axes[2].set_title("(b) gimbal pitch theta", fontsize=9, loc="left")
    return _finish(fig, axes, timeline)


def gyro_series(log: Tlog):
    """(t, rates FLU [N x 3], source) from ATTITUDE (or ATTITUDE_QUATERNION), None without either."""
    for mtype in ("ATTITUDE", "ATTITUDE_QUATERNION"):
        es = log.entries(mtype)
        if len(es) >= 2:
            t = np.array([e.t for e in es])
            rates = _flu_rows([(e.msg.rollspeed, e.msg.pitchspeed, e.msg.yawspeed) for e in es])
            return t, rates, mtype
    return None


def spectrum(t: np.ndarray, y: np.ndarray):
    """(frequencies Hz, amplitude spectral density per sqrt(Hz), sample rate Hz) of `y` resampled to a uniform
    grid at its median sampling interval (Welch, Hann windows); None with fewer than 16 samples."""
    from scipy.signal import welch
    order = np.argsort(t, kind="stable")
    t, y = t[order], y[order]
    keep = np.concatenate([[True], np.diff(t) > 0])
    t, y = t[keep], y[keep]
    if len(t) < 16:
        return None
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        return None
    grid = np.arange(t[0], t[-1], dt)
    yu = np.interp(grid, t, y)
    fs = 1.0 / dt
    f, pxx = welch(yu - yu.mean(), fs=fs, nperseg=min(256, len(yu)))
    return f, np.sqrt(pxx), fs


def fig_gyro(log: Tlog, timeline) -> Figure | None:
    g = gyro_series(log)
    if g is None:
        return None
    t, rates, source = g
    import matplotlib.pyplot as plt
    fig = Figure("gyro", plt.figure(figsize=(10, 7.5)))
    fig.fig.suptitle(f"Body rates (FLU, from {source}) and their spectrum (cf. paper Fig. 14)")
    ax1 = fig.fig.add_subplot(2, 1, 1)
    ax2 = fig.fig.add_subplot(2, 1, 2)
    armed = [c for c in timeline if c["armed"]]
    sel = np.ones(len(t), bool)
    if armed:   # the spectrum of the flight, not of the vehicle sitting on the ground
        t0 = armed[0]["t"]
        after = [c["t"] for c in timeline if c["t"] > t0 and not c["armed"]]
        sel = (t >= t0) & (t <= (after[0] if after else t[-1]))
        if sel.sum() < 16:
            sel = np.ones(len(t), bool)
    ax1.set_ylabel("rate [deg/s]")
    ax1.set_xlabel("vehicle time t [s]")
    fs = None
    for i, axis in enumerate(("x (roll)", "y (pitch)", "z (yaw)")):
        _plot(ax1, fig, t, np.degrees(rates[:, i]), f"omega_{axis}")
        sp = spectrum(t[sel], rates[sel, i])
        if sp is not None:
            f, asd, fs = sp
            ax2.semilogy(f[1:], np.degrees(asd[1:]), label=f"omega_{axis}")
            fig.series[f"spectrum: omega_{axis}"] = int(len(f) - 1)
    _marks(ax1, timeline, label=True)
    ax2.set_xlabel("frequency [Hz]" + (f" (samples at {fs:.1f} Hz; Nyquist {fs / 2:.1f} Hz)" if fs else ""))
    ax2.set_ylabel("ASD [deg/s/sqrt(Hz)]")
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper right", fontsize=7, ncol=3)
    fig.fig.tight_layout()
    return fig


def fig_joints(log: Tlog, timeline) -> Figure | None:
    js = log.entries("DRAGON_JOINT_STATUS")
    if not js:
        return None
    n = max(int(e.msg.n_joints) for e in js)
    if n == 0:
        return None
    from tools.gcs.state import joint_names
    names = joint_names(n)
    fig, axes = _new("joints", 2, "Joint angles and torques")
    t = np.array([e.t for e in js])
    q = np.degrees(np.array([e.msg.q[:n] for e in js]))
    qt = np.degrees(np.array([e.msg.q_target[:n] for e in js]))
    tq = np.array([e.msg.torque[:n] for e in js])
    ts = np.array([e.msg.torque_static[:n] for e in js])
    axes[0].set_ylabel("angle [deg]")
    axes[1].set_ylabel("torque [Nm]")
    for i, name in enumerate(names):
        line = axes[0].plot(t, q[:, i], label=name)[0]
        fig.series[f"angle: {name}"] = len(t)
        axes[0].plot(t, qt[:, i], ls="--", color=line.get_color(), lw=0.8)
        fig.series[f"angle: {name} target"] = len(t)
        line = axes[1].plot(t, tq[:, i], label=name)[0]
        fig.series[f"torque: {name}"] = len(t)
        axes[1].plot(t, ts[:, i], ls="--", color=line.get_color(), lw=0.8)
        fig.series[f"torque: {name} static (eq 21)"] = len(t)
    axes[0].set_title("measured (solid), commanded (dashed)", fontsize=9, loc="left")
    axes[1].set_title("measured (solid), static model eq 21 (dashed)", fontsize=9, loc="left")
    return _finish(fig, axes, timeline)


def fig_wrench(log: Tlog, timeline) -> Figure | None:
    we = log.entries("DRAGON_WRENCH_ESTIMATE")
    if not we:
        return None
    fig, axes = _new("wrench", 3, "Estimated external wrench (eq 104) and object mass (eq 105)")
    t = np.array([e.t for e in we])
    f = _enu_rows([e.msg.force for e in we])
    tq = _flu_rows([e.msg.torque for e in we])
    axes[0].set_ylabel("force ENU [N]")
    axes[1].set_ylabel("torque FLU [Nm]")
    axes[2].set_ylabel("object mass [kg]")
    for i, axis in enumerate("xyz"):
        _plot(axes[0], fig, t, f[:, i], f"f_ex {axis}")
        _plot(axes[1], fig, t, tq[:, i], f"tau_ex {axis}")
    _plot(axes[2], fig, t, np.array([e.msg.object_mass for e in we]), "m_obj")
    return _finish(fig, axes, timeline)


def fig_allocation(log: Tlog, timeline) -> Figure | None:
    cs = log.entries("DRAGON_CONTROL_STATUS")
    if not cs:
        return None
    from tools.gcs.state import branch_mode
    fig, axes = _new("allocation", 3, "Allocation: guaranteed control force/torque and branch")
    t = np.array([e.t for e in cs])
    axes[0].set_ylabel("force [N]")
    axes[1].set_ylabel("torque [Nm]")
    _plot(axes[0], fig, t, np.array([e.msg.f_min for e in cs]), "f_min")
    _plot(axes[0], fig, t, np.array([e.msg.f_min_fixed_roll for e in cs]), "f'_min (rolls fixed)", ls="--")
    _plot(axes[1], fig, t, np.array([e.msg.tau_min for e in cs]), "tau_min")
    _plot(axes[1], fig, t, np.array([e.msg.tau_min_fixed_roll for e in cs]), "tau'_min (rolls fixed)", ls="--")
    levels = {"normal": 0, "sr_inverse": 1, "singularity_avoidance": 2}
    _plot(axes[2], fig, t, np.array([levels[branch_mode(e.msg.branch)] for e in cs]), "branch", drawstyle="steps-post")
    axes[2].set_yticks([0, 1, 2], ["normal", "SR-inverse", "sing. avoid."])
    axes[2].set_ylim(-0.5, 2.5)
    return _finish(fig, axes, timeline)


def fig_loop(log: Tlog, timeline) -> Figure | None:
    ls = log.entries("DRAGON_LOOP_STATUS")
    if not ls:
        return None
    fig, axes = _new("loop", 2, "Control loop timing (per 1 s window)")
    t = np.array([e.t for e in ls])
    axes[0].set_ylabel("tick [us]")
    for fieldname, label in (("tick_us_p50", "p50"), ("tick_us_p99", "p99"), ("tick_us_max", "max")):
        _plot(axes[0], fig, t, np.array([getattr(e.msg, fieldname) for e in ls]), label)
    axes[1].set_ylabel("count per window")
    _plot(axes[1], fig, t, np.array([e.msg.long_loops for e in ls]), "long loops", drawstyle="steps-post")
    _plot(axes[1], fig, t, np.array([e.msg.overruns for e in ls]), "overruns", drawstyle="steps-post")
    return _finish(fig, axes, timeline)


FIGURES = (fig_position, fig_attitude, fig_rotors, fig_gyro, fig_joints, fig_wrench, fig_allocation, fig_loop)


def build_figures(log: Tlog) -> list[Figure]:
    """Every figure the log has data for (matplotlib figures; close them with matplotlib.pyplot.close)."""
    marks = Marks(mode_timeline(log), _param_events(log)[0])
    return [f for f in (build(log, marks) for build in FIGURES) if f is not None]


def plot_log(tlog, out_dir, dpi: int = 110) -> list[Path]:
    """Read `tlog` (a path or a Tlog) and write one PNG per figure into `out_dir`; returns the paths. Each PNG's
    metadata holds its series and their point counts ("Series", JSON). LogError for an unreadable tlog."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    log = tlog if isinstance(tlog, Tlog) else read_tlog(tlog)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise LogError(f"cannot create {out}: {e.strerror or e}") from None
    paths = []
    for fig in build_figures(log):
        path = out / f"{fig.name}.png"
        try:
            fig.fig.savefig(path, dpi=dpi, metadata={"Title": f"{fig.name} - {log.path.name}",
                                                     "Software": "dragon log plot",
                                                     "Series": json.dumps(fig.series)})
        finally:
            plt.close(fig.fig)
        paths.append(path)
    return paths
