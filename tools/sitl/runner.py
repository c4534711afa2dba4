"""`dragon sitl`: start the bridge and the flight stack as separate processes, drive the scenario, write the report.

Processes (all on loopback, free ports):
    dragon sim --lockstep --port 0 [world options] ...        the bridge; its port is read from its log
    dragon fly --hal sitl --sim-port P --sync udpout:...      the flight stack; joins the driver's lockstep
    this process                                               the scenario driver (tools/sitl/driver.py)
Children are always terminated (finally + atexit); every wait is bounded in wall time as well as in sim time.

The report (DESIGN.md): scenario, method, completed, crashed, sim_time_s, wall_time_s, realtime_factor,
rms_pos_err_m, rms_att_err_rad, max_att_err_rad, loop {ticks, overruns, tick_us_p50, tick_us_p99}, events, plus the
scenario's own figures. wall_time_s / realtime_factor cover the flight (first sync marker to the end, both
processes included); startup_s is the process start and kernel loading before it.
"""
from __future__ import annotations

import atexit
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

STARTUP_TIMEOUT_S = 300.0     # cold numba compile of a fresh clone included
MARKER_TIMEOUT_S = 60.0
BRIDGE_TIMEOUT_S = 120.0      # the bridge gives up after this long without an actuator command
SIM_MARGIN_S = 300.0          # the bridge stops by itself this long (simulated) after the scenario should have
LISTEN_RE = re.compile(r"listening on 127\.0\.0\.1:(\d+)")


@dataclass
class SitlOptions:
    scenario: str
    duration: float | None = None
    method: str = "proposed"
    robot: str | None = None
    params: str | None = None
    sets: list[str] = field(default_factory=list)
    seed: int = 0
    realtime: bool = False
    gcs: list[str] = field(default_factory=list)
    report: str | None = None
    log: str | None = None
    keep_logs: str | None = None
    progress: bool = False
    # the simulated world, passed through to the bridge (dragon sim); None / empty = the bridge's default
    scene: str = "empty"
    profile: str | None = None
    wind: str | None = None
    sim_robot: str | None = None
    faults: dict = field(default_factory=dict)    # bridge option (no dashes) -> value, or list for repeatable ones


# the bridge's fault options `dragon sitl` passes through: name -> repeatable
BRIDGE_FAULTS = {"mass-error": False, "inertia-error": False, "rotor-loss": True, "mocap-latency": False,
                 "mocap-dropout": False, "servo-stuck": True, "noise-scale": False, "thrust-noise": False,
                 "event": True}


class SitlError(RuntimeError):
    """The SITL processes could not be started."""


SENSOR_HZ = 200                # the bridge's IMU rate (its mocap runs at 100 Hz, a divisor)
PHYSICS_MAX_HZ = 5000


def physics_hz_for(rate_hz: float) -> float:
    """The bridge's physics rate: the smallest common multiple of the loop rate and the sensor rates that is at
    least 1 kHz (the bridge needs whole physics steps per frame and per sensor sample)."""
    if not float(rate_hz).is_integer():
        raise SitlError(f"LOOP_RATE_HZ {rate_hz:g}: SITL needs a whole number of Hz")
    base = math.lcm(int(rate_hz), SENSOR_HZ)
    hz = base * max(1, math.ceil(1000 / base))
    if hz > PHYSICS_MAX_HZ:
        raise SitlError(f"LOOP_RATE_HZ {rate_hz:g} would need {hz} Hz physics (loop and {SENSOR_HZ} Hz sensor "
                        f"steps); choose a rate sharing more factors with {SENSOR_HZ}, e.g. 100, 200, 250, 400")
    return float(hz)


def world_argv(opt: SitlOptions) -> list[str]:
    """The bridge's world options: scene, profile, wind, the simulated robot and every fault option set."""
    argv = ["--scene", opt.scene]
    argv += ["--profile", opt.profile] if opt.profile is not None else []
    argv += ["--wind", opt.wind] if opt.wind is not None else []
    argv += ["--robot", opt.sim_robot or opt.robot] if (opt.sim_robot or opt.robot) else []
    for name, value in opt.faults.items():
        if name not in BRIDGE_FAULTS:
            raise SitlError(f"unknown world option '{name}'; known: {', '.join(BRIDGE_FAULTS)}")
        for v in (value if BRIDGE_FAULTS[name] else [value]):
            argv += [f"--{name}", f"{v}"]
    return argv


def world_report(opt: SitlOptions) -> dict:
    """What the report records of the world: the profile, the seed and every non-default option."""
    world = {"profile": opt.profile if opt.profile is not None else "default", "seed": opt.seed,
             "scene": opt.scene}
    if opt.wind is not None:
        world["wind"] = opt.wind
    if opt.sim_robot:
        world["sim_robot"] = opt.sim_robot
    world.update({k: v for k, v in opt.faults.items() if v not in (None, [], ())})
    return world


def validate_world(opt: SitlOptions, desc) -> None:
    """Refuse a world the bridge would refuse, before any process starts (one CommandError): the simulated robot
    must load and match the flight stack's (links, joints); scene, faults and events are checked by building the
    bridge's simulator from the same options (only when any is set: it costs a MuJoCo model). --profile and --wind
    are the bridge's to validate (it refuses them with its own message, which the report's log tail shows)."""
    import argparse

    from params.robot_description import DescriptionError, load_description
    from tools.cli import CommandError
    if opt.sim_robot:
        try:
            sim_desc = load_description(opt.sim_robot)
        except DescriptionError as e:
            raise CommandError(f"--sim-robot: {e}") from None
        if (sim_desc.n_links, sim_desc.n_joints) != (desc.n_links, desc.n_joints):
            raise CommandError(f"--sim-robot {opt.sim_robot}: {sim_desc.n_links} links / {sim_desc.n_joints} "
                               f"joint axes, but the flight stack's robot ({desc.name}) has {desc.n_links} links / "
                               f"{desc.n_joints} joint axes; the simulated robot must have the same")
    if opt.scene == "empty" and not any(v not in (None, [], ()) for v in opt.faults.values()):
        return
    from tools.cmd_sim import build_simulator, register
    parser = argparse.ArgumentParser(prog="dragon", add_help=False)
    register(parser.add_subparsers())
    args, _ = parser.parse_known_args(["sim", *world_argv(opt)])   # options this bridge does not know: its own
    build_simulator(args)


def _child_env() -> dict:
    env = dict(os.environ)
    env.setdefault("MAVLINK20", "1")
    env["PYTHONUNBUFFERED"] = "1"
    return env


class Children:
    """The child processes, with their logs; `close()` terminates whatever still runs."""

    def __init__(self, log_dir: Path):
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen] = {}
        atexit.register(self.close)

    def start(self, name: str, argv: list[str]) -> subprocess.Popen:
        log = open(self.log_dir / f"{name}.log", "wb")
        p = subprocess.Popen([sys.executable, "-m", "tools.cli", *argv], stdout=log, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL, env=_child_env())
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

    def wait(self, name: str, timeout: float) -> int | None:
        try:
            return self.procs[name].wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def close(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.terminate()
        for p in self.procs.values():
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)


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


def run_scenario(opt: SitlOptions) -> dict:
    """Fly the scenario; returns the report (and writes it and the tlog where asked)."""
    from params.robot_description import load_description
    from tools.cmd_fly import build_registry
    from .driver import DriverError, SitlGcs
    from .scenarios import SCENARIOS, ScenarioContext, ScenarioFailed, criteria

    from tools.cli import CommandError
    if opt.scenario not in SCENARIOS:
        raise CommandError(f"unknown scenario '{opt.scenario}'; known scenarios: {', '.join(SCENARIOS)}")
    scenario = SCENARIOS[opt.scenario]
    if opt.duration is not None and not opt.duration > 0:
        raise CommandError("--duration must be positive")
    desc = load_description(opt.robot)
    validate_world(opt, desc)
    sets = list(opt.sets) + [f"CTRL_METHOD={0 if opt.method == 'proposed' else 1}"]
    registry = build_registry(opt.params, sets)   # validates everything before any process starts
    rate = float(registry.get("LOOP_RATE_HZ"))
    physics_hz = physics_hz_for(rate)
    duration = opt.duration if opt.duration is not None else scenario.default_duration

    log_dir = Path(opt.keep_logs) if opt.keep_logs else Path(tempfile.mkdtemp(prefix="dragon-sitl-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    summary_path = log_dir / "fly_summary.json"
    children = Children(log_dir)
    gcs = SitlGcs()
    progress = Progress(opt.progress, opt.scenario)
    wall_start = time.monotonic()
    error = None
    completed = False
    ctx = ScenarioContext(gcs, list(desc.poses))
    marker = None
    wall0 = None
    try:
        bridge = ["sim", *world_argv(opt), "--port", "0", "--control-port", "0", "--seed", str(opt.seed),
                  "--rate-hz", f"{rate:g}", "--physics-hz", f"{physics_hz:g}",
                  "--timeout", f"{BRIDGE_TIMEOUT_S:g}", "--duration", f"{duration + SIM_MARGIN_S:g}"]
        bridge += [] if opt.realtime else ["--lockstep"]
        children.start("bridge", bridge)
        port = children.wait_port("bridge", 60.0)
        fly = ["fly", "--hal", "sitl", "--sim-port", str(port), "--sync", f"udpout:127.0.0.1:{gcs.address[1]}",
               "--summary", str(summary_path), "--connect-timeout", "60", "--sync-timeout", f"{MARKER_TIMEOUT_S:g}"]
        for url in opt.gcs:
            fly += ["--gcs", url]
        fly += ["--robot", opt.robot] if opt.robot else []
        fly += ["--params", opt.params] if opt.params else []
        for s in sets:
            fly += ["--set", s]
        fly += ["--log", opt.log] if opt.log else []
        proc = children.start("fly", fly)

        def alive() -> bool:
            return proc.poll() is None

        try:
            marker = gcs.next_marker(STARTUP_TIMEOUT_S, alive)
            wall0 = time.monotonic()
            gen = scenario.run(ctx, {"duration": duration, "altitude": float(registry.get("TKOFF_ALT")),
                                     "desc": desc})
            while True:
                ctx.on_marker(marker)
                try:
                    next(gen)
                except StopIteration:
                    completed = True
                    break
                except ScenarioFailed as e:
                    error = str(e)
                    break
                if ctx.crashed:
                    error = f"crashed (true tilt {ctx.max_tilt:.2f} rad)"
                    break
                gcs.ack(marker)
                progress.show(marker.t, time.monotonic() - wall0, ctx.mode, ctx.current_phase)
                marker = gcs.next_marker(MARKER_TIMEOUT_S, alive)
            gcs.ack(marker, stop=True)
        except DriverError as e:
            error = str(e)
        wall = time.monotonic() - wall0 if wall0 is not None else 0.0
        progress.done()
        children.wait("fly", 30.0)
        # a lockstep bridge stops when its client leaves; a free-running one keeps going (close() ends it)
        children.wait("bridge", 1.0 if opt.realtime else 30.0)
    finally:
        children.close()
        gcs.close()

    fly_summary = {}
    try:
        fly_summary = json.loads(summary_path.read_text())
    except (OSError, ValueError):
        if error is None:
            error = "the flight stack wrote no summary"
    acc = ctx.measured(list(scenario.rms_phases))
    fig = acc.figures()
    crit = criteria(scenario, acc)
    sim_time = marker.t if marker is not None else 0.0
    events = sorted(ctx.events + [{"t": round(t, 3), "event": "text", "severity": sev, "text": text}
                                  for t, sev, text in gcs.view.texts if not text.startswith("PERF:")],
                    key=lambda e: e["t"])
    loop = fly_summary.get("loop", {})
    report = {
        "scenario": opt.scenario,
        "method": opt.method,
        "seed": opt.seed,
        "world": world_report(opt),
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
                 "tick_us_max": loop.get("tick_us_max")},
        "params": {k: v for k, v in registry.changed_from_default().items()},
        "events": events,
    }
    if opt.keep_logs:
        report["logs"] = str(log_dir)
    elif error is not None:
        report["logs"] = str(log_dir)      # kept for the post-mortem
        report["log_tail"] = {n: children.log_text(n)[-1500:] for n in ("bridge", "fly")}
    else:
        shutil.rmtree(log_dir, ignore_errors=True)
    if opt.report:
        Path(opt.report).parent.mkdir(parents=True, exist_ok=True)
        Path(opt.report).write_text(json.dumps(report, indent=2) + "\n")
    return report


def run_from_args(args) -> int:
    opt = SitlOptions(scenario=args.scenario, duration=args.duration, method=args.method, robot=args.robot,
                      params=args.params, sets=list(args.set), seed=args.seed, realtime=args.realtime,
                      gcs=list(args.gcs), report=args.report, log=args.log, keep_logs=args.keep_logs,
                      progress=sys.stderr.isatty() and not args.quiet, scene=args.scene,
                      profile=args.profile, wind=args.wind, sim_robot=args.sim_robot,
                      faults={name: getattr(args, name.replace("-", "_")) for name in BRIDGE_FAULTS
                              if getattr(args, name.replace("-", "_")) not in (None, [])})
    from tools.cli import CommandError
    plots_dir = getattr(args, "plots", None)
    tmp_log = None
    if plots_dir and not opt.log:   # the plots need the flight's tlog: record one next to them
        Path(plots_dir).mkdir(parents=True, exist_ok=True)
        opt.log = tmp_log = str(Path(plots_dir) / "flight.tlog")
    try:
        report = run_scenario(opt)
    except SitlError as e:
        raise CommandError(str(e)) from None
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
