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
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from tools import lifecycle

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
    hal: str = "sitl"          # "hardware": through the hardware HAL against dragon sim --hil (real time)
    gcs: list[str] = field(default_factory=list)
    report: str | None = None
    log: str | None = None
    keep_logs: str | None = None
    progress: bool = False
    key: str | None = None
    control_port: int | None = None   # the bridge's UDP control port (None: a free one); dragon gcs sim-event's
    # the simulated world, passed through to the bridge (dragon sim)
    scene: str = "empty"
    profile: str = "realistic"
    wind: str | None = None
    sim_robot: str | None = None
    faults: dict = field(default_factory=dict)    # bridge option (no dashes) -> value, or list for repeatable ones


# the bridge's fault options `dragon sitl` passes through: name -> repeatable
BRIDGE_FAULTS = {"mass-error": False, "inertia-error": False, "rotor-loss": True, "mocap-latency": False,
                 "mocap-dropout": False, "servo-stuck": True, "noise-scale": False, "thrust-noise": False,
                 "event": True,
                 # issue 18: physics backend, turbulence source, atmosphere
                 "physics": False, "turbulence": False, "turbulence-model": False, "altitude": False,
                 "temperature": False}


# --method: the parameters each method sets (joint-only: the grasp without the internal wrench, issue 13)
METHOD_SETS = {"proposed": ("CTRL_METHOD=0",), "conventional": ("CTRL_METHOD=1",),
               "joint-only": ("CTRL_METHOD=0", "GRASP_METHOD=1")}


def board_sets(profile) -> list[str]:
    """The flight stack's settings of the simulated board (where --params or --set leave the default): the
    accelerometer DLPF the estimator inverts, EST_ACC_LPF_HZ, is the profile's (the realistic board's 5.7 Hz, the
    default) or 0 for the ideal world's unfiltered IMU (profile None)."""
    lpf = 0.0 if profile is None else float(profile["imu"]["accel_lpf_hz"])
    return [f"EST_ACC_LPF_HZ={lpf:g}"]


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


SEED_MAX = 2 ** 32 - 1


def check_seed(seed) -> None:
    """CommandError unless `seed` is a whole number in 0..SEED_MAX (what the bridge's SeedSequence is given)."""
    from tools.errors import CommandError
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= SEED_MAX:
        raise CommandError(f"--seed {seed}: must be a whole number in 0..{SEED_MAX}")


def sitl_capacity_problem(desc, source: str = "the robot description") -> str | None:
    """Why the SITL link cannot carry this robot's outputs (None if it can): the actuator message has
    hal.sitl.MAX_ESC duty and MAX_SERVO servo slots (two fans per link; joints + two gimbal servos per link)."""
    from hal.sitl import MAX_ESC, MAX_SERVO
    n_esc, n_servo = 2 * desc.n_links, desc.n_joints + 2 * desc.n_links
    if n_esc <= MAX_ESC and n_servo <= MAX_SERVO:
        return None
    return (f"{source}: {desc.n_links} links need {n_esc} ESC and {n_servo} servo outputs; the SITL link carries "
            f"at most {MAX_ESC} ESCs and {MAX_SERVO} servos (at most 6 links), so this robot cannot fly in SITL")
def world_argv(opt: SitlOptions) -> list[str]:
    """The bridge's world options: scene, profile, wind, the simulated robot and every fault option set."""
    argv = ["--scene", opt.scene]
    argv += ["--profile", opt.profile]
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
    world = {"profile": opt.profile, "seed": opt.seed,
             "scene": opt.scene}
    if opt.wind is not None:
        world["wind"] = opt.wind
    if opt.sim_robot:
        world["sim_robot"] = opt.sim_robot
    world.update({k: v for k, v in opt.faults.items() if v not in (None, [], ())})
    return world


def bridge_world_summary(log: str) -> dict | None:
    """The bridge's own account of its world (the `dragon sim: world {...}` line it prints when it ends)."""
    for line in reversed(log.splitlines()):
        if line.startswith("dragon sim: world "):
            try:
                return json.loads(line[len("dragon sim: world "):])
            except ValueError:
                return None
    return None


def validate_world(opt: SitlOptions, desc) -> None:
    """Refuse a world the bridge would refuse, before any process starts (one CommandError): the simulated robot
    must load and match the flight stack's (links, joints); every world option the bridge takes is parsed by the
    bridge's own parser and checked by its simulator set-up (profile, wind, turbulence, atmosphere, the ranges of
    the fault options: no MuJoCo model), and a scene, the faults that name a rotor or a servo, events and the JSBSim
    backend also by building the bridge's simulator from the same options (only when any is set: it costs a
    MuJoCo model; the other options' checks are all in the set-up)."""
    import argparse

    from params.robot_description import DescriptionError, load_description
    from tools.errors import CommandError

    class _Parser(argparse.ArgumentParser):
        def error(self, message):     # the option's own message, not argparse's usage and exit
            raise CommandError(f"world option: {message}")
    if opt.sim_robot:
        try:
            sim_desc = load_description(opt.sim_robot)
        except DescriptionError as e:
            raise CommandError(f"--sim-robot: {e}") from None
        if (sim_desc.n_links, sim_desc.n_joints) != (desc.n_links, desc.n_joints):
            raise CommandError(f"--sim-robot {opt.sim_robot}: {sim_desc.n_links} links / {sim_desc.n_joints} "
                               f"joint axes, but the flight stack's robot ({desc.name}) has {desc.n_links} links / "
                               f"{desc.n_joints} joint axes; the simulated robot must have the same")
    from tools.cmd_sim import build_simulator, register, simulator_setup
    parser = _Parser(prog="dragon", add_help=False)
    register(parser.add_subparsers(parser_class=_Parser))
    args, _ = parser.parse_known_args(["sim", "--seed", str(opt.seed), *world_argv(opt)])   # unknown: not the bridge's
    simulator_setup(args)
    if opt.scene != "empty" or opt.faults.get("physics") == "jsbsim" or any(
            opt.faults.get(name) not in (None, [], ()) for name, repeatable in BRIDGE_FAULTS.items() if repeatable):
        build_simulator(args)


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


def flight_sets(scenario, opt: SitlOptions) -> list[str]:
    """The flight's parameter settings, later ones winning: the scenario's, the user's --set, the method's."""
    return list(scenario.sets) + list(opt.sets) + list(METHOD_SETS[opt.method])


def check_control_port(port: int) -> None:
    """CommandError unless `port` is a UDP port on 127.0.0.1 the bridge can bind now (a taken one would leave
    the bridge without it, and the scenario's own events with nowhere to go)."""
    import socket

    from tools.errors import CommandError
    if not 0 < port < 65536:
        raise CommandError(f"--control-port {port}: allowed 1..65535")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError as e:
            raise CommandError(f"--control-port {port}: taken on 127.0.0.1 ({e.strerror})") from None


def check_flight(opt: SitlOptions):
    """Everything `run_scenario` refuses before any process starts (one CommandError naming what is wrong): the
    scenario, duration, seed, GCS URLs, the robot and the poses the scenario needs, the world (validate_world),
    the parameter file and settings. Sets opt.scene to the scenario's scene when none was given; returns
    (scenario, description, the flight's parameter registry)."""
    from flightstack.link.transport import parse_url
    from params.robot_description import load_description
    from tools.cmd_fly import build_registry
    from tools.errors import CommandError

    from .scenarios import SCENARIO_POSES, SCENARIOS
    if opt.scenario not in SCENARIOS:
        raise CommandError(f"unknown scenario '{opt.scenario}'; known scenarios: {', '.join(SCENARIOS)}")
    scenario = SCENARIOS[opt.scenario]
    if opt.duration is not None and not opt.duration > 0:
        raise CommandError("--duration must be positive")
    if scenario.sitl_link_only and opt.hal == "hardware":
        # the HIL bridge stops at its own time, and its clock starts before the vehicle's: the kill would come
        # during the takeoff; and the hardware HAL has no such link to lose (its devices fail one by one)
        raise CommandError(f"scenario '{opt.scenario}' ends the SITL bridge's link, which the hardware HAL does not "
                           f"use; its device faults are dragon sim --hil --hil-fault T:KIND (servo_silent, "
                           f"servo_corrupt, board_silent, mocap_stop)")
    check_seed(opt.seed)
    if opt.control_port is not None:
        check_control_port(opt.control_port)
    from tools.out_paths import check_output_dir, check_output_file
    for option, path in (("--report", opt.report), ("--log", opt.log)):
        if path:       # before the flight: its report or tlog is not lost to a path that cannot be written
            check_output_file(path, option)
    if opt.keep_logs:
        check_output_dir(opt.keep_logs, "--keep-logs")
    for url in opt.gcs:
        try:
            parse_url(url)
        except ValueError as e:
            raise CommandError(f"--gcs: {e}") from None
    desc = load_description(opt.robot)
    robot = opt.robot or "the default robot description"
    problem = sitl_capacity_problem(desc, robot)
    if problem:
        raise CommandError(problem)
    for pose in SCENARIO_POSES.get(opt.scenario, ("normal",)):
        if pose not in desc.poses:
            raise CommandError(f"scenario '{opt.scenario}' needs the pose '{pose}', which {robot} does not define "
                               f"(it defines: {', '.join(sorted(desc.poses)) or 'none'})")
    if scenario.scene and opt.scene == "empty":
        opt.scene = scenario.scene
    validate_world(opt, desc)
    registry = build_registry(opt.params, flight_sets(scenario, opt))
    return scenario, desc, registry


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
