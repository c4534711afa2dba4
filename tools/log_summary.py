"""Flight logs, summary: mode timeline, status texts, commands and their answers, parameter changes, loop,
allocation and tracking figures of a decoded tlog (`dragon log summary`). Frames: ENU world / FLU body, MAVLink's
NED/FRD converted once, here, via params.frames.
"""
from __future__ import annotations

import math
from collections import Counter

import numpy as np

from flightstack.link.dialect import mavlink as dialect
from flightstack.link.modes import mode_name
from params import frames

from .log_read import MAV_AUTOPILOT_INVALID, MAV_TYPE_GCS, Tlog

SEVERITY_NAMES = ("EMERGENCY", "ALERT", "CRITICAL", "ERROR", "WARNING", "NOTICE", "INFO", "DEBUG")
FLYING_MODES = ("TAKEOFF", "HOVER", "TRANSFORM", "LAND", "GRASP", "MANIPULATE")
# requests ground stations send while connecting or monitoring: not events of the flight
ROUTINE_COMMANDS = {dialect.MAV_CMD_REQUEST_MESSAGE, dialect.MAV_CMD_RUN_PREARM_CHECKS,
                    dialect.MAV_CMD_SET_MESSAGE_INTERVAL, dialect.MAV_CMD_GET_MESSAGE_INTERVAL,
                    dialect.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, dialect.MAV_CMD_GET_HOME_POSITION}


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


def param_events(log: Tlog) -> tuple[list[dict], list[dict]]:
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
    param_changes, param_errors = param_events(log)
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
                 "residual_max": float(max(m.residual for m in ms)),
                 # MAVLink 2 extensions (0 from a vehicle that predates them): stage 2's withheld D terms and eq 86
                 "s2_withheld_max": round(float(max(m.s2_withheld for m in ms)), 6),
                 "s2_withheld_mean": round(float(np.mean([m.s2_withheld for m in ms])), 6),
                 "sing_offset_samples": sum(1 for m in ms if m.sing_offset != 0.0),
                 "sing_offset_max_abs_rad": round(float(max(abs(m.sing_offset) for m in ms)), 4)}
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
                       f"min f_min {a['f_min_min']} N, min tau_min {a['tau_min_min']} Nm; stage 2 withheld max "
                       f"{a['s2_withheld_max']}; eq 86 offset on {a['sing_offset_samples']} samples (max "
                       f"{a['sing_offset_max_abs_rad']} rad)")
    if s["tracking"]:
        for mode, tr in s["tracking"].items():
            lines.append(f"tracking {mode}: rms e_r {tr['rms_pos_err_m']} m, rms e_R {tr['rms_att_err_rad']} rad, "
                         f"max |e_R| {tr['max_att_err_rad']} rad ({tr['samples']} samples)")
    return "\n".join(lines) + "\n"
