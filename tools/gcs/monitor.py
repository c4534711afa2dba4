"""`dragon gcs monitor`: the live terminal dashboard, and the one-shot JSON snapshot.

The loop drains every packet that has arrived before each redraw (redraws are capped at `refresh_hz`, and a redraw
costs a few milliseconds), so full-rate telemetry never queues up in the socket: the dashboard shows the newest
values and the link panel's loss figure would reveal a backlog the kernel had to drop.
"""
from __future__ import annotations

import math
import time

from rich.console import Console, Group
from rich.panel import Panel
from rich.table import Table
from rich.text import Text

from flightstack.link.dialect import mavlink as dialect

from .client import GcsClient
from .state import VehicleState

SEVERITY_STYLES = {"EMERGENCY": "bold white on red", "ALERT": "bold white on red", "CRITICAL": "bold red",
                   "ERROR": "red", "WARNING": "yellow", "NOTICE": "cyan", "INFO": "white", "DEBUG": "dim"}
MODE_STYLES = {"DISARMED": "dim", "IDLE": "yellow", "TAKEOFF": "cyan", "HOVER": "green", "TRANSFORM": "magenta",
               "LAND": "cyan", "GRASP": "magenta", "MANIPULATE": "magenta", "AUTO": "blue", "RTL": "cyan"}
PREARM_REFRESH_S = 5.0
# what a complete snapshot needs, and what --once asks the vehicle to send at once instead of waiting for a stream
SNAPSHOT_MESSAGES = ("HEARTBEAT", "SYS_STATUS", "LOCAL_POSITION_NED", "ATTITUDE_QUATERNION", "DRAGON_CONTROL_STATUS",
                     "DRAGON_JOINT_STATUS", "DRAGON_LOOP_STATUS")
REQUESTED_AT_START = (dialect.MAVLINK_MSG_ID_SYS_STATUS, dialect.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                      dialect.MAVLINK_MSG_ID_LOCAL_POSITION_NED, dialect.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
                      dialect.MAVLINK_MSG_ID_ATTITUDE, dialect.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED,
                      dialect.MAVLINK_MSG_ID_DRAGON_CONTROL_STATUS, dialect.MAVLINK_MSG_ID_DRAGON_JOINT_STATUS,
                      dialect.MAVLINK_MSG_ID_DRAGON_LOOP_STATUS, dialect.MAVLINK_MSG_ID_DRAGON_WRENCH_ESTIMATE,
                      dialect.MAVLINK_MSG_ID_BATTERY_STATUS, dialect.MAVLINK_MSG_ID_DRAGON_MANIPULATION_STATUS,
                      dialect.MAVLINK_MSG_ID_DRAGON_GRASP_STATUS)


class Monitor:
    """Connects the client to a VehicleState, watches parameters, refreshes the pre-arm list."""

    def __init__(self, client: GcsClient, watch_params: list[str] | None = None) -> None:
        self.client = client
        self.state = VehicleState()
        self.watch = list(watch_params or [])
        if client.vehicle_heartbeat is not None:   # the heartbeat connect() waited for: the header knows the state
            self.state.feed(client.vehicle_heartbeat)
        client.add_observer(self.state.feed)
        self._next_prearm = 0.0
        self.renders = 0

    def start(self, request_all: bool = True) -> None:
        """Ask for the current pre-arm problems, the watched parameters and (for a quick first picture) one of each
        telemetry message. Fire-and-forget: the answers arrive through the normal stream."""
        ts, tc = self.client.target
        mav = self.client.mav
        if request_all:
            for mid in REQUESTED_AT_START:
                mav.command_long_send(ts, tc, dialect.MAV_CMD_REQUEST_MESSAGE, 0, mid, 0, 0, 0, 0, 0, 0)
        hb = self.client.vehicle_heartbeat
        if hb is None or not hb.base_mode & dialect.MAV_MODE_FLAG_SAFETY_ARMED:
            self.refresh_prearm()    # pre-arm checks matter (and are reported) only while disarmed
        for name in self.watch:
            mav.param_request_read_send(ts, tc, name.encode("ascii"), -1)

    def refresh_prearm(self) -> None:
        ts, tc = self.client.target
        self.client.mav.command_long_send(ts, tc, dialect.MAV_CMD_RUN_PREARM_CHECKS, 0, 0, 0, 0, 0, 0, 0, 0)
        self._next_prearm = time.monotonic() + PREARM_REFRESH_S

    def pump(self, timeout: float) -> int:
        """Process everything that arrived (waiting up to `timeout` for something); returns the message count."""
        n = len(self.client.poll(timeout))
        snap_prearm = self.state.last.get("SYS_STATUS")
        not_ready = snap_prearm is not None and not (snap_prearm.onboard_control_sensors_health
                                                     & dialect.MAV_SYS_STATUS_PREARM_CHECK)
        if not_ready and time.monotonic() >= self._next_prearm:
            self.refresh_prearm()
        return n

    def snapshot(self) -> dict:
        return self.state.snapshot(self.client.stats.summary() | {"url": self.client.url},
                                   self.watch if self.watch else None)

    def complete(self) -> bool:
        """Every message a snapshot needs has arrived, and every watched parameter."""
        return self.state.has(*SNAPSHOT_MESSAGES) and all(n in self.state.params for n in self.watch)


def collect_once(monitor: Monitor, timeout: float, settle_s: float = 0.5) -> dict:
    """Pump until the snapshot is complete and at least `settle_s` has passed (pre-arm texts, rates), or until
    `timeout`; returns the snapshot with 'complete' telling which."""
    start = time.monotonic()
    monitor.start()
    while True:
        elapsed = time.monotonic() - start
        if elapsed >= timeout or (elapsed >= settle_s and monitor.complete()):
            break
        monitor.pump(min(0.05, max(0.0, timeout - elapsed)))
    snap = monitor.snapshot()
    snap["complete"] = monitor.complete()
    snap["missing"] = [m for m in SNAPSHOT_MESSAGES if m not in monitor.state.last] + \
        [f"param {n}" for n in monitor.watch if n not in monitor.state.params]
    return snap


# ------------------------------------------------------------------------------------------- rendering
def _num(v, fmt="{:+.3f}", none="-") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return none
    return fmt.format(v)



def _health_text(snap: dict, compact: bool) -> Text:
    """The health and pre-arm panel: sensors, load, battery, pre-arm problems (compact: tighter numbers and at most
    two problems, for an 80x24 screen)."""
    health = snap.get("health") or {}
    hl = Text()
    for name, status in (health.get("sensors") or {}).items():
        hl.append(f"{name} ", style="bold")
        hl.append(f"{status} " if compact else f"{status}  ", style="green" if status == "ok" else "red")
    if compact:
        hl.append(f"\nload {_num(health.get('load_pct'), '{:.0f}')}% batt {_num(health.get('battery_v'), '{:.1f}')} V")
    else:
        hl.append(f"\nload {_num(health.get('load_pct'), '{:.1f}')}%  battery {_num(health.get('battery_v'), '{:.2f}')} V")
    pre = snap.get("prearm") or {}
    hl.append("\npre-arm: ")
    if pre.get("ok"):
        hl.append("ready", style="green")
    elif pre.get("ok") is None:
        hl.append("unknown", style="dim")
    else:
        hl.append("NOT READY", style="bold red")
        problems = pre.get("problems") or ["(no reason yet)" if compact else "(no reason received yet)"]
        for prob in problems[:2] if compact else problems:
            hl.append(f"\n {prob}" if compact else f"\n  {prob}", style="red")
    return hl

def _deg(v, fmt="{:+.1f}") -> str:
    return _num(None if v is None else math.degrees(v), fmt)


def _limp(joints: dict) -> str:
    """A panel title's note of the servos whose torque is off (MAV_CMD_DRAGON_SERVO_TORQUE), else ''."""
    limp = joints.get("torque_off") or []
    return f" [b red]TORQUE OFF: {', '.join(limp)}[/]" if limp else ""


def _table(title: str, columns: list[str], *, box=None) -> Table:
    t = Table(title=None, show_edge=False, box=box, pad_edge=False, expand=False, show_header=True,
              header_style="bold")
    for i, c in enumerate(columns):
        t.add_column(c, justify="left" if i == 0 else "right")
    return t


COMPACT_WIDTH, COMPACT_HEIGHT = 120, 40     # below either, the compact layout (every panel fits 80x24)


def render(snap: dict, width: int | None = None, height: int | None = None) -> Group:
    """The dashboard for one snapshot (a rich renderable); the compact layout on a terminal smaller than
    COMPACT_WIDTH x COMPACT_HEIGHT (None: the full layout)."""
    compact = (width is not None and width < COMPACT_WIDTH) or (height is not None and height < COMPACT_HEIGHT)
    link = snap.get("link") or {}
    age = link.get("heartbeat_age_s")
    stale = age is None or age > 3.0
    head = Text()
    head.append("DRAGON ", style="bold")
    v = snap.get("vehicle")
    head.append(f"{v['sysid']}:{v['compid']} " if v else "no vehicle ", style="bold" if v else "bold red")
    head.append(f"{link.get('url', '')}  ")
    head.append(f"HB {_num(age, '{:.1f}')} s ", style="bold red" if stale else "green")
    loss = link.get("recent_loss_pct", 0.0)
    head.append(f"loss {loss:.1f}% ({link.get('lost', 0)}/{link.get('received', 0) + link.get('lost', 0)}) ",
                style="red" if loss > 1.0 else "green")
    head.append(f"{link.get('rate_msgs_per_s', 0):.0f} msg/s   ")
    mode = snap.get("mode") or "?"
    head.append(f" {mode} ", style="reverse " + MODE_STYLES.get(mode, ""))
    head.append("  ARMED " if snap.get("armed") else "  disarmed ", style="bold red" if snap.get("armed") else "dim")
    head.append(f" {snap.get('system_status') or '?'}  {snap.get('landed_state') or ''}  ")
    head.append(f"t={_num(snap.get('vehicle_time_s'), '{:.2f}')} s")
    if compact:   # one header line: no URL, no message rate
        head = Text(no_wrap=True, overflow="ellipsis")
        head.append(f"DRAGON {v['sysid']}:{v['compid']} " if v else "no vehicle ", style="bold" if v else "bold red")
        head.append(f"HB {_num(age, '{:.1f}')} s ", style="bold red" if stale else "green")
        head.append(f"loss {loss:.1f}% ({link.get('lost', 0)}) ", style="red" if loss > 1.0 else "green")
        head.append(f" {mode} ", style="reverse " + MODE_STYLES.get(mode, ""))
        head.append(" ARMED " if snap.get("armed") else " disarmed ", style="bold red" if snap.get("armed") else "dim")
        head.append(f"{snap.get('system_status') or '?'} {snap.get('landed_state') or ''} "
                    f"t={_num(snap.get('vehicle_time_s'), '{:.1f}')} s")
        return _render_compact(snap, head)

    # pose with targets and errors
    pose = _table("pose", ["ENU", "value", "target", "error"])
    cog, att = snap.get("cog") or {}, snap.get("attitude") or {}
    p, tgt, err = cog.get("position") or [None] * 3, cog.get("target") or [None] * 3, cog.get("error") or [None] * 3
    for i, axis in enumerate("xyz"):
        pose.add_row(f"{axis} m", _num(p[i]), _num(tgt[i]), _num(err[i]))
    rpy, aerr = att.get("rpy") or [None] * 3, att.get("error") or [None] * 3
    targets = [0.0, 0.0, att.get("yaw_target")] if att else [None] * 3
    for i, axis in enumerate(("roll", "pitch", "yaw")):
        pose.add_row(f"{axis} deg", _deg(rpy[i]), _deg(targets[i]), _deg(aerr[i]))
    rates = att.get("rates") or [None] * 3
    pose.add_row("rates deg/s", *(_deg(r) for r in rates))

    # health and pre-arm
    hl = _health_text(snap, compact=False)

    # rotors
    rot = snap.get("rotors") or {}
    rotors = _table("rotors", ["rotor", "thrust N", "phi deg", "theta deg"])
    for i, (f, ph, th) in enumerate(zip(rot.get("thrust") or [], rot.get("phi") or [], rot.get("theta") or [])):
        rotors.add_row(str(i + 1), _num(f, "{:.2f}"), _deg(ph), _deg(th))

    alloc = snap.get("allocation") or {}
    al = Text()
    if alloc:
        branch = alloc.get("branch", "?")
        al.append(f"{alloc.get('method')}  branch ")
        al.append(branch, style="green" if branch == "normal" else "bold yellow")
        extra = [f for f in alloc.get("branch_flags", []) if f in ("saturated", "not_converged")]
        if extra:
            al.append("  " + " ".join(extra), style="bold red")
        al.append(f"\nf_min {_num(alloc.get('f_min'), '{:.2f}')} N  tau_min {_num(alloc.get('tau_min'), '{:.2f}')} Nm")
        al.append(f"\nf'_min {_num(alloc.get('f_min_fixed_roll'), '{:.2f}')} N  "
                  f"tau'_min {_num(alloc.get('tau_min_fixed_roll'), '{:.2f}')} Nm")
        al.append(f"\niter {alloc.get('iterations')}/{alloc.get('iterations_refined')}  "
                  f"residual {_num(alloc.get('residual'), '{:.2e}')}")
        al.append(f"\nstage 2 withheld {_num(alloc.get('s2_withheld'), '{:.3f}')}  "
                  f"joint load {_num(alloc.get('s2_joint_load'), '{:.3f}')} Nm")
        k, off = alloc.get("sing_rotor"), alloc.get("sing_offset")
        if isinstance(k, int) and k >= 0 and off:      # eq 86's offset, on the rotor it turns (1-based as above)
            al.append(f"  offset rotor {k + 1} {_deg(off)} deg")
        w = alloc.get("wrench_des") or []
        al.append("\nw_des F " + " ".join(_num(x, "{:+.1f}") for x in w[:3]) + " N  tau "
                  + " ".join(_num(x, "{:+.2f}") for x in w[3:]) + " Nm")
    we = snap.get("wrench_estimate")
    if we:
        al.append("\next F " + " ".join(_num(x, "{:+.2f}") for x in we["force"]) + " N  tau "
                  + " ".join(_num(x, "{:+.2f}") for x in we["torque"]) + f" Nm  m {_num(we['object_mass'], '{:.2f}')} kg")
    mp = snap.get("manipulation")
    if mp and (mp["phase"] != "idle" or mp["contact_lost"]):
        al.append(f"\nmanip {mp['phase']}  e_r {_num(mp['e_r'])} m  e_psi {_num(mp['e_psi'])} rad  "
                  f"obj {_num(mp['object_position'][0], '{:+.2f}')},{_num(mp['object_position'][1], '{:+.2f}')} m "
                  f"{_num(mp['object_yaw'], '{:+.3f}')} rad", style="magenta")
        al.append("\nmodel F (eq 177) " + " ".join(_num(x, "{:+.2f}") for x in mp["model_force"]) + " N"
                  + (f"  QP p99 {_num(mp['qp_us_p99'], '{:.0f}')} us" if mp["qp_us_p99"] else "")
                  + (f"  contact lost {mp['contact_lost']}x" if mp["contact_lost"] else ""))

    gs = snap.get("grasp")
    if gs and gs["phase"] != "idle":
        n_rotors = len(snap.get("rotors") or []) or 8
        contact = " (contact)" if gs["contact"] else ""
        al.append(f"\ngrasp {gs['phase']}{contact}  f_c {_num(gs['contact_force'], '{:.1f}')} N  "
                  f"m_obj {_num(gs['object_mass'], '{:.2f}')} kg  |f_in| "
                  + " ".join(_num(x, "{:.1f}") for x in gs["internal_force_norm"][:n_rotors]) + " N")
        al.append("\ntau plan " + " ".join(_num(x, "{:+.2f}") for x in gs["tau_planned"]) + "  joint-only "
                  + " ".join(_num(x, "{:+.2f}") for x in gs["tau_joint_only"]) + "  meas "
                  + " ".join(_num(x, "{:+.2f}") for x in gs["tau_measured"]) + " Nm")

    # joints
    js = snap.get("joints") or {}
    joints = _table("joints", [f"joint ({js.get('pose') or '-'})", "q deg", "target", "torque Nm", "static"])
    for name, q, qt, tq, ts in zip(js.get("names") or [], js.get("q") or [], js.get("q_target") or [],
                                   js.get("torque") or [], js.get("torque_static") or []):
        joints.add_row(name, _deg(q), _deg(qt), _num(tq, "{:+.2f}"), _num(ts, "{:+.2f}"))

    loop = snap.get("loop") or {}
    lp = Text()
    if loop:
        lp.append(f"{_num(loop.get('rate_hz'), '{:.0f}')} Hz  ticks {loop.get('ticks')}/s  "
                  f"p50 {_num(loop.get('tick_us_p50'), '{:.0f}')} us  p99 {_num(loop.get('tick_us_p99'), '{:.0f}')} us"
                  f"  max {_num(loop.get('tick_us_max'), '{:.0f}')} us\n")
        over = loop.get("overruns", 0)
        lp.append(f"long {loop.get('long_loops')}  overruns {over} (total {loop.get('overruns_total')} of "
                  f"{loop.get('ticks_total')})", style="red" if over else "")
    params = snap.get("params") or {}
    if params:
        lp.append("\n" + "  ".join(f"{n}={_num(v, '{:g}')}" for n, v in params.items()))

    texts = Text()
    for t in list(snap.get("status_texts") or [])[-8:]:
        vt = t.get("vehicle_time_s")
        texts.append(f"{_num(vt, '{:8.2f}'):>8} {t['severity']:<9} ", style="dim")
        texts.append(t["text"] + "\n", style=SEVERITY_STYLES.get(t["severity"], ""))

    grid = Table.grid(expand=True, padding=(0, 1))
    grid.add_column(ratio=1)
    grid.add_column(ratio=1)
    grid.add_row(Panel(pose, title="CoG pose (ENU)"), Panel(hl, title="health"))
    grid.add_row(Panel(rotors, title="rotors"), Panel(al, title="allocation"))
    grid.add_row(Panel(joints, title="joints" + _limp(js)), Panel(lp, title="loop / params"))
    return Group(head, grid, Panel(texts, title="status texts"))


def _render_compact(snap: dict, head: Text) -> Group:
    """80x24: two header lines, then pose | health, rotors | joints, allocation + loop | status texts, all framed,
    with short labels so no name is cut (pose rates, static torques and the wrench estimate are left out)."""
    from rich import box
    frame = dict(box=box.ROUNDED, padding=(0, 0))
    pose = _table("pose", ["ENU", "value", "target", "err"])
    cog, att = snap.get("cog") or {}, snap.get("attitude") or {}
    p, tgt, err = cog.get("position") or [None] * 3, cog.get("target") or [None] * 3, cog.get("error") or [None] * 3
    for i, axis in enumerate("xyz"):
        pose.add_row(f"{axis} m", _num(p[i], "{:+.2f}"), _num(tgt[i], "{:+.2f}"), _num(err[i], "{:+.3f}"))
    rpy, aerr = att.get("rpy") or [None] * 3, att.get("error") or [None] * 3
    targets = [0.0, 0.0, att.get("yaw_target")] if att else [None] * 3
    for i, axis in enumerate(("roll", "pitch", "yaw")):
        pose.add_row(f"{axis} deg", _deg(rpy[i]), _deg(targets[i]), _deg(aerr[i]))

    hl = _health_text(snap, compact=True)

    rot = snap.get("rotors") or {}
    rotors = _table("rotors", ["#", "thrust N", "phi deg", "theta deg"])
    for i, (f, ph, th) in enumerate(zip(rot.get("thrust") or [], rot.get("phi") or [], rot.get("theta") or [])):
        rotors.add_row(str(i + 1), _num(f, "{:.2f}"), _deg(ph), _deg(th))
    js = snap.get("joints") or {}
    joints = _table("joints", ["joint", "q deg", "target", "tau Nm"])
    for name, q, qt, tq in zip(js.get("names") or [], js.get("q") or [], js.get("q_target") or [],
                               js.get("torque") or []):
        joints.add_row(name, _deg(q), _deg(qt), _num(tq, "{:+.2f}"))

    alloc, loop = snap.get("allocation") or {}, snap.get("loop") or {}
    al = Text()
    if alloc:
        branch = alloc.get("branch", "?")
        al.append(f"{alloc.get('method')} ")
        al.append(branch, style="green" if branch == "normal" else "bold yellow")
        al.append(f" f_min {_num(alloc.get('f_min'), '{:.1f}')} N")
    if loop:
        over = loop.get("overruns", 0)
        al.append(f"\n{_num(loop.get('rate_hz'), '{:.0f}')} Hz p99 {_num(loop.get('tick_us_p99'), '{:.0f}')} us "
                  f"over {over}", style="red" if over else "")
    texts = Text(no_wrap=True, overflow="ellipsis")
    for t in list(snap.get("status_texts") or [])[-2:]:
        texts.append(t["text"] + "\n", style=SEVERITY_STYLES.get(t["severity"], ""))
    texts.rstrip()

    grid = Table.grid(expand=True, padding=(0, 0))
    grid.add_column(ratio=1)
    grid.add_column(ratio=1)
    grid.add_row(Panel(pose, title="CoG pose (ENU)", **frame), Panel(hl, title="health", **frame))
    grid.add_row(Panel(rotors, title="rotors", **frame),
                 Panel(joints, title=f"joints ({js.get('pose') or '-'})" + _limp(js), **frame))
    grid.add_row(Panel(al, title="allocation / loop", **frame), Panel(texts, title="status texts", **frame))
    return Group(head, grid)


def run_live(monitor: Monitor, console: Console, *, duration: float | None = None, refresh_hz: float = 5.0) -> dict:
    """The interactive dashboard until Ctrl-C or `duration` seconds; returns the last snapshot."""
    from rich.live import Live
    monitor.start(request_all=False)
    period = 1.0 / max(0.5, refresh_hz)
    start = time.monotonic()
    next_draw = start
    def draw():
        w, h = console.size
        return render(monitor.snapshot(), w, h)

    with Live(draw(), console=console, auto_refresh=False, transient=False) as live:
        try:
            while duration is None or time.monotonic() - start < duration:
                monitor.pump(max(0.0, min(0.05, next_draw - time.monotonic())))
                if time.monotonic() >= next_draw:
                    live.update(draw(), refresh=True)
                    monitor.renders += 1
                    next_draw = time.monotonic() + period
        except KeyboardInterrupt:
            pass
    return monitor.snapshot()
