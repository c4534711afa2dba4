"""`dragon sitl`: start the bridge and the flight stack as separate processes, drive the scenario, write the report.

Processes (all on loopback, free ports):
    dragon sim --lockstep --port 0 [world options] ...        the bridge; its port is read from its log
    dragon fly --hal sitl --sim-port P --sync udpout:...      the flight stack; joins the driver's lockstep
    this process                                               the scenario driver (tools/sitl/driver.py)
Children are always terminated (finally + atexit), run in process groups of their own with a parent-death
signal, and remove the temporary folder if this process is killed (tools/lifecycle.py); SIGTERM, SIGINT and SIGHUP
end the flight with a partial report (error "interrupted by SIG...") and exit status 128 + the signal number.
Every wait is bounded in wall time as well as in sim time.

The report (DESIGN.md): scenario, method, completed, crashed, sim_time_s, wall_time_s, realtime_factor,
rms_pos_err_m, rms_att_err_rad, max_att_err_rad, loop {ticks, overruns, tick_us_p50, tick_us_p99}, events, plus the
scenario's own figures. wall_time_s / realtime_factor cover the flight (first sync marker to the end, both
processes included); startup_s is the process start and kernel loading before it.
"""
from __future__ import annotations

import atexit
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tools import lifecycle

from .options import (  # the names other modules import from here too (see __all__)
    BRIDGE_FAULTS,
    METHOD_SETS,
    SitlError,
    SitlOptions,
    board_sets,
    check_flight,
    check_seed,
    flight_sets,
    physics_hz_for,
    sitl_capacity_problem,
    validate_world,
    world_argv,
    world_report,
)

STARTUP_TIMEOUT_S = 300.0     # cold numba compile of a fresh clone included
MARKER_TIMEOUT_S = 60.0
CONNECT_TIMEOUT_S = 180.0     # the flight stack's wait for the bridge's first frame: a cold period-kernel compile
                              # (20-60 s) runs after the port is announced, beside the flight stack's own
BRIDGE_TIMEOUT_S = 120.0      # the bridge gives up after this long without an actuator command
SIM_MARGIN_S = 300.0          # the bridge stops by itself this long (simulated) after the scenario should have
CHILD_STOP_S = 1.2            # a child still there this long after SIGTERM is killed
REALTIME_LOOP_SPIN_US = 300   # LOOP_SPIN_US of `dragon sitl --realtime` unless set (its minimum: sleep, then spin)
SYNC_PERIOD_S = 0.1           # dragon fly's --sync-period default: one marker per 0.1 s of loop time
LISTEN_RE = re.compile(r"listening on 127\.0\.0\.1:(\d+)")


def bridge_world_summary(log: str) -> dict | None:
    """The bridge's own account of its world (the `dragon sim: world {...}` line it prints when it ends)."""
    for line in reversed(log.splitlines()):
        if line.startswith("dragon sim: world "):
            try:
                return json.loads(line[len("dragon sim: world "):])
            except ValueError:
                return None
    return None


def _child_env() -> dict:
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    return env


class Children:
    """The child processes, with their logs; `close()` terminates whatever still runs. `tmpdir`: the temporary
    folder the children remove if this process dies without doing so (None when the logs are to be kept)."""

    def __init__(self, log_dir: Path, tmpdir: Path | None = None):
        self.log_dir = log_dir
        self.tmpdir = tmpdir
        self.procs: dict[str, subprocess.Popen] = {}
        atexit.register(self.close)

    def start(self, name: str, argv: list[str]) -> subprocess.Popen:
        log = open(self.log_dir / f"{name}.log", "wb")
        p = subprocess.Popen([sys.executable, "-m", "tools.cli", *argv], stdout=log, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL, env=lifecycle.child_env(_child_env(), self.tmpdir),
                             process_group=0, preexec_fn=lifecycle.child_preexec(os.getpid()))
        log.close()
        self.procs[name] = p
        return p

    def log_text(self, name: str) -> str:
        try:
            return (self.log_dir / f"{name}.log").read_text(errors="replace")
        except OSError:
            return ""

    def wait_port(self, name: str, timeout: float) -> int:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            m = LISTEN_RE.search(self.log_text(name))
            if m:
                return int(m.group(1))
            if self.procs[name].poll() is not None:
                break
            time.sleep(0.05)
        raise SitlError(f"the bridge did not start listening: {self.log_text(name)[-2000:]}")

    def wait_for(self, name: str, parse, timeout: float):
        """`parse(log text)` once it is not None (e.g. the HIL bridge's device paths)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = parse(self.log_text(name))
            if found is not None:
                return found
            if self.procs[name].poll() is not None:
                break
            time.sleep(0.05)
        raise SitlError(f"the {name} did not start: {self.log_text(name)[-2000:]}")

    def wait(self, name: str, timeout: float) -> int | None:
        try:
            return self.procs[name].wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def close(self, timeout_s: float = CHILD_STOP_S) -> None:
        """SIGTERM to every child's group, SIGKILL to those still there after `timeout_s`."""
        for p in self.procs.values():
            if p.poll() is None:
                lifecycle.signal_group(p, signal.SIGTERM)
        deadline = time.monotonic() + timeout_s
        for p in self.procs.values():
            lifecycle.terminate_group(p, max(0.0, deadline - time.monotonic()))


class Progress:
    """One self-overwriting line on a terminal: simulated time, real-time factor, mode, phase."""

    def __init__(self, enabled: bool, label: str):
        self.enabled, self.label = enabled, label
        self._last = 0.0

    def show(self, t: float, wall: float, mode: str, phase: str | None) -> None:
        now = time.monotonic()
        if not self.enabled or now - self._last < 0.25:
            return
        self._last = now
        rtf = t / wall if wall > 0 else 0.0
        sys.stderr.write(f"\rdragon sitl {self.label}: t={t:7.2f} s  x{rtf:5.1f} real time  {mode:<9} "
                         f"{phase or '':<18}")
        sys.stderr.flush()

    def done(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


def scenario_step(ctx, gen, markers: list) -> bool:
    """Account the sync windows of `markers` (oldest first), then advance the scenario once, on the newest: in
    lockstep one marker per step; in real time every marker queued since the last step (SitlGcs.newest_markers),
    so that the scenario acts on the vehicle's present. True when the scenario has finished."""
    for marker in markers:
        ctx.on_marker(marker)
    try:
        next(gen)
    except StopIteration:
        return True
    return False


def run_scenario(opt: SitlOptions) -> dict:
    """Fly the scenario; returns the report (and writes it and the tlog where asked)."""
    from tools.cmd_fly import build_registry, load_key

    from .driver import DriverError, SitlGcs
    from .scenarios import ScenarioContext, ScenarioFailed, criteria
    scenario, desc, registry = check_flight(opt)     # validates everything before any process starts
    if opt.faults.get("physics") == "jsbsim":  # said before the flight, not only in the report
        from sim_bridge.jsbsim_backend import LIMITATIONS
        print(f"dragon sitl: {LIMITATIONS}", file=sys.stderr, flush=True)
    # real time over the SITL transport: the loop sleeps between ticks as with the hardware HAL (tools/cmd_hil.py).
    # Busy-waiting through the idle time (the default, for an idle machine) competes with the bridge and the
    # driver for the 2 cores of a loaded machine: transform at load 11-12, 472 overruns in 5298 ticks busy-waiting,
    # 304 in 5170 sleeping (the tick itself slower, p50 2.1 -> 3.7 ms: cold caches); --params or --set win
    from sim_bridge.profiles import ProfileError, load_profile
    try:
        profile = load_profile(opt.profile)
    except ProfileError as e:
        raise SitlError(str(e)) from None
    sets = flight_sets(scenario, opt)
    board = [s for s in board_sets(profile) if s.split("=")[0] not in registry.changed_from_default()]
    if board:   # the simulated board's settings, unless --params or --set chose them
        sets = board + sets
        registry = build_registry(opt.params, sets)
    if opt.realtime and opt.hal == "sitl" and "LOOP_SPIN_US" not in registry.changed_from_default():
        sets.insert(0, f"LOOP_SPIN_US={REALTIME_LOOP_SPIN_US}")
        registry = build_registry(opt.params, sets)
    key = load_key(opt.key)
    if opt.realtime:
        # imported now, not at the end of the measured phases (flight_figures): scipy.signal takes 2 s to import
        # here and 5 s under load, the vehicle flies on meanwhile (it took the driver 4.2 s behind)
        import flightstack.analysis.spectrum  # noqa: F401
    rate = float(registry.get("LOOP_RATE_HZ"))
    physics_hz = physics_hz_for(rate)
    duration = opt.duration if opt.duration is not None else scenario.default_duration

    log_dir = Path(opt.keep_logs) if opt.keep_logs else Path(tempfile.mkdtemp(prefix="dragon-sitl-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    summary_path = log_dir / "fly_summary.json"
    children = Children(log_dir, None if opt.keep_logs else log_dir)
    gcs = SitlGcs(signing_key=key)
    progress = Progress(opt.progress, opt.scenario)
    wall_start = time.monotonic()
    error = None
    completed = False
    ctx = ScenarioContext(gcs, list(desc.poses))
    marker = None
    wall0 = None
    wall = 0.0
    interrupted = None
    try:
        from . import hil
        from .bridge_events import BridgeEvents
        # the driver's events at a simulation time (bridge_events.py), and the user's (dragon gcs sim-event)
        control_port = opt.control_port or hil.free_udp_port()
        bridge = ["sim", *world_argv(opt), "--port", "0", "--control-port", str(control_port), "--seed", str(opt.seed),
                  "--rate-hz", f"{rate:g}", "--physics-hz", f"{physics_hz:g}",
                  "--timeout", f"{BRIDGE_TIMEOUT_S:g}", "--duration", f"{duration + SIM_MARGIN_S:g}"]
        bridge += [] if opt.realtime else ["--lockstep"]
        if opt.timeline:
            bridge += ["--timeline", str(Path(opt.timeline) / "bridge.json")]
            gcs.timeline = {"wait": [], "datagram_in": []}
        # the world's copy of the flight stack's ESC map follows its driver (hal/esc.py, ESC_V_BLEND)
        esc_map = [] if int(registry.get("ESC_V_BLEND")) else ["--esc-nearest"]
        bridge += esc_map
        robot_args = list(scenario.bridge_args) + (
            list(scenario.bridge_args_for(desc)) if scenario.bridge_args_for is not None else [])
        bridge += robot_args
        if opt.hal == "hardware":
            mocap_port = hil.free_udp_port()
            children.start("bridge", hil.bridge_argv(world_argv(opt) + esc_map, opt.seed, rate, physics_hz,
                                                     duration + SIM_MARGIN_S, mocap_port, control_port) + robot_args)
            fly = hil.fly_argv(*children.wait_for("bridge", hil.devices, 60.0))
            ctx.bridge_events = BridgeEvents(control_port, exact=False)    # real time: sent when due
        else:
            children.start("bridge", bridge)
            port = children.wait_port("bridge", STARTUP_TIMEOUT_S)   # the kernel compiles before it listens
            ctx.bridge_events = BridgeEvents(control_port, exact=not opt.realtime)
            fly = ["fly", "--hal", "sitl", "--sim-port", str(port)]
        fly += ["--sync", f"udpout:127.0.0.1:{gcs.address[1]}",
                "--summary", str(summary_path), "--connect-timeout", f"{CONNECT_TIMEOUT_S:g}", "--sync-timeout", f"{MARKER_TIMEOUT_S:g}"]
        for url in opt.gcs:
            fly += ["--gcs", url]
        fly += ["--robot", opt.robot] if opt.robot else []
        fly += ["--params", opt.params] if opt.params else []
        for s in sets:
            fly += ["--set", s]
        fly += ["--log", opt.log] if opt.log else []
        fly += ["--timeline", str(Path(opt.timeline) / "fly.json")] if opt.timeline else []
        fly += ["--key", opt.key] if opt.key else []
        proc = children.start("fly", fly)

        def alive() -> bool:
            return proc.poll() is None

        try:
            marker = gcs.next_marker(STARTUP_TIMEOUT_S, alive)
            wall0 = time.monotonic()
            gen = scenario.run(ctx, {"duration": duration, "altitude": float(registry.get("TKOFF_ALT")),
                                     "desc": desc, "method": opt.method})
            pending = [marker]
            while True:
                marker = pending[-1]
                try:
                    if scenario_step(ctx, gen, pending):
                        completed = True
                        break
                except ScenarioFailed as e:
                    error = str(e)
                    break
                if ctx.crashed and scenario.abort_on_crash:
                    error = f"crashed (true tilt {ctx.max_tilt:.2f} rad)"
                    break
                gcs.ack(marker)
                progress.show(marker.t, time.monotonic() - wall0, ctx.mode, ctx.current_phase)
                pending = (gcs.newest_markers(MARKER_TIMEOUT_S, alive) if opt.realtime
                           else [gcs.next_marker(MARKER_TIMEOUT_S, alive)])
            gcs.ack(marker, stop=True)
        except DriverError as e:
            if scenario.ends_with_exit and not alive() and marker is not None:
                completed = True
            else:
                error = str(e)
        wall = time.monotonic() - wall0 if wall0 is not None else 0.0
        progress.done()
        ctx.figures["fly_exit_code"] = children.wait("fly", 30.0)
        if scenario.ends_with_exit and "fault" in ctx.figures:
            fault = ctx.figures["fault"]
            from .fault_scenarios import failsafe_says
            seen = [t for t, _s, text in gcs.view.texts if failsafe_says(fault["expect"], text)]
            fault["reaction_s"] = round(max(seen[0] - fault["t"], 0.0), 3) if seen else None
        # a lockstep bridge stops when its client leaves; a free-running one keeps going (close() ends it)
        children.wait("bridge", 1.0 if opt.realtime or opt.hal == "hardware" else 30.0)
    except KeyboardInterrupt as e:         # SIGINT, or SIGTERM / SIGHUP (lifecycle.Terminated)
        lifecycle.ignore_termination()     # a second signal must not cut the cleanup short
        interrupted = e
        error = f"interrupted by {lifecycle.signal_name(e)}"
        wall = time.monotonic() - wall0 if wall0 is not None else 0.0
        progress.done()
    finally:
        children.close()
        gcs.close()
        if ctx.bridge_events is not None:
            ctx.bridge_events.close()
        if opt.timeline and gcs.timeline is not None:
            (Path(opt.timeline) / "driver.json").write_text(json.dumps(gcs.timeline))

    fly_summary = {}
    try:
        fly_summary = json.loads(summary_path.read_text())
    except (OSError, ValueError):
        if error is None:
            error = "the flight stack wrote no summary"
    bridge_world = bridge_world_summary(children.log_text("bridge"))
    acc = ctx.measured(list(scenario.rms_phases))
    fig = acc.figures()
    ctx.bridge_log = children.log_text("bridge")
    crit = scenario.fault_criteria(ctx) if scenario.fault_criteria else criteria(scenario, acc)
    sim_time = marker.t if marker is not None else 0.0
    events = sorted(ctx.events + [{"t": round(t, 3), "event": "text", "severity": sev, "text": text}
                                  for t, sev, text in gcs.view.texts if not text.startswith("PERF:")],
                    key=lambda e: e["t"])
    loop = fly_summary.get("loop", {})
    report = {
        "scenario": opt.scenario,
        "method": opt.method,
        "seed": opt.seed,
        "profile": opt.profile,
        "world": world_report(opt),
        "bridge_world": bridge_world,  # what the bridge simulated: physics (and what it ignores), wind seen, air
        "completed": completed,
        "crashed": ctx.crashed,
        "passed": completed and not ctx.crashed and all(c.ok for c in crit),
        "error": error,
        "sim_time_s": round(sim_time, 3),
        "wall_time_s": round(wall, 3),
        "realtime_factor": round(sim_time / wall, 2) if wall > 0 else None,
        "startup_s": round((wall0 or time.monotonic()) - wall_start, 2),
        "rms_pos_err_m": fig["rms_pos_err_m"],
        "rms_att_err_rad": fig["rms_att_err_rad"],
        "max_att_err_rad": fig["max_att_err_rad"],
        "max_pos_err_m": fig["max_pos_err_m"],
        "rms_phases": list(scenario.rms_phases),
        "error_source": "controller e_r (eq 23, world) and e_R (eq 26, body) at every tick of the rms_phases; "
                        "truth: the same errors against the bridge's DRAGON_GROUND_TRUTH",
        "truth": fig.get("truth"),
        "criteria": [c.as_dict() for c in crit],
        "duration_s": duration,
        "note": scenario.note,
        **ctx.figures,
        "max_true_tilt_rad": round(ctx.max_tilt, 4),
        "phases": {name: a.figures() for name, a in ctx.phases.items()},
        "loop": {"rate_hz": loop.get("rate_hz", rate), "ticks": loop.get("ticks", 0),
                 "overruns": loop.get("overruns", 0), "long_loops": loop.get("long_loops", 0),
                 "tick_us_p50": loop.get("tick_us_p50"), "tick_us_p99": loop.get("tick_us_p99"),
                 "tick_us_max": loop.get("tick_us_max"),
                 # lockstep waits for the bridge's frame that blocked at once: the machine's CPUs were contended
                 # (params/lockstep_spin.py); 0 when the flight stack could poll throughout
                 "lockstep_blocked_waits": fly_summary.get("transport", {}).get("lockstep_blocked")},
        "params": {k: v for k, v in registry.changed_from_default().items()},
        "events": events,
    }
    if opt.realtime:
        report["driver"] = gcs.lag.figures(SYNC_PERIOD_S)
    if opt.hal == "hardware":
        report["hal"] = {"backend": "hardware (HIL: dragon sim --hil)", "devices": fly_summary.get("hal"),
                         "bus": fly_summary.get("hal_figures")}
    if interrupted is not None:
        report["interrupted"] = lifecycle.signal_name(interrupted)
        report["exit_status"] = lifecycle.exit_status(interrupted)
    if opt.keep_logs:
        report["logs"] = str(log_dir)
    elif interrupted is not None:
        shutil.rmtree(log_dir, ignore_errors=True)       # asked to stop: leave nothing behind
    elif error is not None:
        report["logs"] = str(log_dir)      # kept for the post-mortem
        report["log_tail"] = {n: children.log_text(n)[-1500:] for n in ("bridge", "fly")}
    else:
        shutil.rmtree(log_dir, ignore_errors=True)
    if opt.report:
        try:
            Path(opt.report).parent.mkdir(parents=True, exist_ok=True)
            Path(opt.report).write_text(json.dumps(report, indent=2) + "\n")
        except OSError as e:    # checked before the flight; gone since (disk full, folder removed): said, not lost
            report["report_error"] = f"--report {opt.report!r}: {e.strerror or e}"
            print(f"dragon sitl: {report['report_error']}; the report is on stdout only", file=sys.stderr, flush=True)
    return report


def run_from_args(args) -> int:
    opt = SitlOptions(scenario=args.scenario, duration=args.duration, method=args.method, robot=args.robot,
                      params=args.params, sets=list(args.set), seed=args.seed,
                      realtime=args.realtime or getattr(args, "hal", "sitl") == "hardware",
                      hal=getattr(args, "hal", "sitl"),
                      gcs=list(args.gcs), report=args.report, log=args.log, keep_logs=args.keep_logs,
                      progress=sys.stderr.isatty() and not args.quiet, key=getattr(args, "key", None),
                      control_port=getattr(args, "control_port", None),
                      scene=args.scene, profile=args.profile, wind=args.wind, sim_robot=args.sim_robot,
                      faults={name: getattr(args, name.replace("-", "_")) for name in BRIDGE_FAULTS
                              if getattr(args, name.replace("-", "_")) not in (None, [])})
    from tools.errors import CommandError
    plots_dir = getattr(args, "plots", None)
    tmp_log = None
    if plots_dir:
        from tools.out_paths import check_output_dir
        check_output_dir(plots_dir, "--plots")
    if plots_dir and not opt.log:   # the plots need the flight's tlog: record one next to them
        opt.log = tmp_log = str(Path(plots_dir) / "flight.tlog")
    lifecycle.raise_on_termination()
    try:
        report = run_scenario(opt)
    except SitlError as e:
        raise CommandError(str(e)) from None
    if report.get("interrupted"):
        print(json.dumps(report, indent=2))
        return report["exit_status"]
    if plots_dir:
        from tools.logs import LogError, plot_log
        try:
            report["plots"] = [str(p) for p in plot_log(opt.log, plots_dir)]
        except LogError as e:
            report["plots_error"] = str(e)
        if tmp_log:
            report["log"] = tmp_log
    print(json.dumps(report, indent=2))
    return 0 if report["passed"] else 1


__all__ = ["BRIDGE_FAULTS", "METHOD_SETS", "Children", "SitlError", "SitlOptions", "board_sets", "bridge_world_summary",
           "check_flight", "check_seed", "flight_sets", "physics_hz_for", "run_from_args", "run_scenario",
           "scenario_step", "sitl_capacity_problem", "validate_world", "world_argv", "world_report"]
