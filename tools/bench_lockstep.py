"""`dragon bench lockstep`: where the wall time of a lockstep SITL hover goes, period by period (issue 11 item 4).

`hover_vs_bare_physics` (dragon bench sitl) says how many times its bare physics the whole lockstep hover costs;
this says which party holds the critical path and for how long. The hover scenario is flown with wall-clock stamps
(perf_counter ns, one clock for the three processes) written by each party (tools/sitl/options.py `timeline`):
- the bridge: when it took each command (its period's physics starts) and when it sent the frame after it;
- the flight stack: every read that brought bytes from the bridge and every command it sent;
- the scenario driver: every wait for a marker and every datagram it read.

Each period, from one command taken to the next, is split into four consecutive parts that sum to it exactly:
`bridge` (its physics steps, sensors and the frame's encoding and send), `frame_handoff` (the frame sent to the
flight stack's read of it: the transit, or the flight stack still busy with its previous period's work after its
command: telemetry, the link, a sync marker), `flight` (frame read to command sent: the flight stack's critical
path) and `command_handoff` (the command's transit and the bridge's decoding of it). A period in which the driver
read a datagram (a sync marker, every SYNC_PERIOD_S) is a marker period; `marker_excess_us_per_period` is what the
marker periods and the period after each cost above the quiet periods' median, averaged over all periods.
`bare_us_per_period` is MuJoCo's own step for the robot in the air (the lowest of a measurement before and one
after the flight, as dragon bench sitl) times the physics steps per period; each part is also given as a multiple
of it, so that 3.5 (issue 11's target for the whole) can be read against the parts."""
from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np


def period_parts(bridge: dict, fly: dict) -> np.ndarray:
    """(n, 4) wall-clock parts in ns per lockstep period: bridge, frame_handoff, flight, command_handoff; the rows
    sum to the periods command_in[k] -> command_in[k + 1]. A period without a read and a command of the flight
    stack between its two commands (none such in a lockstep) ends the table."""
    cin = np.asarray(bridge["command_in"], dtype=np.int64)
    fout = np.asarray(bridge["frame_out"], dtype=np.int64)
    reads = np.asarray(fly["bytes_in"], dtype=np.int64)
    sends = np.asarray(fly["command_out"], dtype=np.int64)
    rows = []
    for k in range(min(len(cin), len(fout)) - 1):
        i = int(np.searchsorted(reads, cin[k], side="right"))     # the flight stack's first read after it
        if i >= len(reads):
            break
        j = int(np.searchsorted(sends, reads[i], side="right"))   # its first command after that read
        if j >= len(sends) or sends[j] > cin[k + 1]:
            break
        # the frame is sent before the bridge stamps it: a read that beat the stamp is a hand-off of 0
        frame_sent = min(fout[k], reads[i])
        rows.append((frame_sent - cin[k], reads[i] - frame_sent, sends[j] - reads[i], cin[k + 1] - sends[j]))
    return np.array(rows, dtype=np.int64).reshape(-1, 4)


PARTS = ("bridge", "frame_handoff", "flight", "command_handoff")


def timeline_figures(bridge: dict, fly: dict, driver: dict | None, bare_us_per_period: float | None) -> dict:
    """The table's figures (us): per part its median, mean and mean / bare_us_per_period; the periods'; the marker
    periods' share and excess; the driver's work per marker."""
    parts = period_parts(bridge, fly)
    if len(parts) == 0:
        raise ValueError("the timelines hold no complete lockstep period")
    us = parts / 1000.0
    period = us.sum(axis=1)
    start = np.asarray(bridge["command_in"], dtype=np.int64)[:len(parts) + 1]
    out = {"periods": int(len(parts)), "period_us_p50": round(float(np.median(period)), 1),
           "period_us_mean": round(float(period.mean()), 1)}
    for name, col in zip(PARTS, us.T):
        out[f"{name}_us_p50"] = round(float(np.median(col)), 1)
        out[f"{name}_us_mean"] = round(float(col.mean()), 1)
    marker = np.zeros(len(parts), dtype=bool)
    if driver is not None and driver.get("datagram_in"):
        got = np.asarray(driver["datagram_in"], dtype=np.int64)
        k = np.searchsorted(start, got, side="right") - 1      # the period each datagram arrived in
        marker[k[(k >= 0) & (k < len(parts))]] = True
        waits = np.asarray(driver["wait"], dtype=np.int64)
        # the driver's work per marker: from its last read to its next wait
        busy = [int(w - got[np.searchsorted(got, w) - 1]) for w in waits if np.searchsorted(got, w) > 0]
        out["driver_us_per_marker_p50"] = round(float(np.median(busy)) / 1000.0, 1) if busy else None
    touched = marker | (np.roll(marker, 1) & (np.arange(len(parts)) > 0))    # a marker period and the one after
    quiet = period[~touched] if (~touched).any() else period
    out["marker_periods"] = int(marker.sum())
    out["quiet_period_us_p50"] = round(float(np.median(quiet)), 1)
    out["marker_excess_us_per_period"] = round(float((period[touched] - np.median(quiet)).sum() / len(period)), 1)
    if bare_us_per_period:
        out["bare_us_per_period"] = round(bare_us_per_period, 1)
        out["period_vs_bare"] = round(float(period.mean()) / bare_us_per_period, 3)
        for name, col in zip(PARTS, us.T):
            out[f"{name}_vs_bare"] = round(float(col.mean()) / bare_us_per_period, 3)
    return out


def bench_lockstep(args) -> dict:
    """Fly the hover (args.hover_seconds of hover, the realistic profile) with the three timelines, and return
    timeline_figures with the bare step measured around it."""
    from tools.bench_sitl import mj_step_us_air
    from tools.sitl.runner import SitlOptions, physics_hz_for, run_scenario
    with tempfile.TemporaryDirectory(prefix="dragon-timeline-") as tmp:
        before = mj_step_us_air()
        r = run_scenario(SitlOptions("hover", duration=float(args.hover_seconds), seed=int(args.seed),
                                     timeline=tmp))
        mj = min(before, mj_step_us_air())
        if not r["completed"]:
            raise RuntimeError(f"bench lockstep: the hover did not complete: {r['error']}")
        read = {name: json.loads((Path(tmp) / f"{name}.json").read_text()) for name in ("bridge", "fly", "driver")}
    rate = float(r["loop"].get("rate_hz") or 100.0)
    steps = physics_hz_for(rate) / rate
    out = {"mj_step_us_air": round(mj, 2), "physics_steps_per_period": steps, "hover_sim_s": r["sim_time_s"],
           "hover_wall_s": r["wall_time_s"]}
    out.update(timeline_figures(read["bridge"], read["fly"], read["driver"], steps * mj))
    return out
