"""`dragon fly --hal sitl|hardware ...`: the onboard program alone (flightstack.runtime.Vehicle).

With `dragon sim --scene empty` (free-running, real time) on the default port, `dragon fly --hal sitl --gcs
udpout:127.0.0.1:14550` flies it from MAVProxy or QGroundControl with no further flags; with a lockstep bridge the
loop follows the bridge's clock. `--sync URL` joins a scripted ground station to the lockstep (used by `dragon sitl`;
see flightstack/runtime/sync.py).
"""
from __future__ import annotations

import json
import signal
import sys

STOP_GRACE_S = 0.5      # after SIGTERM / SIGINT / SIGHUP the loop gets this long to stop by itself


def register(sub) -> None:
    p = sub.add_parser("fly", help="run the onboard flight stack (HAL -> estimator -> control -> HAL, GCS link)",
                       description="Run the onboard program. SITL: connects to the bridge (`dragon sim`) over TCP "
                                   "(docs/sitl_protocol.md) and serves ground stations over MAVLink.")
    p.add_argument("--hal", choices=("sitl", "hardware"), default="sitl", help="hardware abstraction (default sitl)")
    p.add_argument("--sim-host", default="127.0.0.1", help="SITL bridge host (default 127.0.0.1)")
    p.add_argument("--sim-port", type=int, default=4560, help="SITL bridge TCP port (default 4560)")
    p.add_argument("--gcs", action="append", default=None, metavar="URL",
                   help="ground-station link, repeatable: udpout:HOST:PORT, udpin:HOST:PORT, tcp:, tcpin: "
                        "(default udpout:127.0.0.1:14550 unless --sync is given)")
    p.add_argument("--robot", default=None, help="robot description YAML (default: the quad)")
    p.add_argument("--params", default=None, metavar="FILE", help="flight parameter file (.parm or .params)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="set a parameter (repeatable)")
    p.add_argument("--log", default=None, metavar="FILE.tlog", help="record the GCS link traffic as a .tlog")
    p.add_argument("--key", default=None, metavar="FILE",
                   help="MAVLink 2 signing key file (a passphrase as MAVProxy's `signing setup`, or 64 hex digits): "
                        "sign every packet, and with LINK_SIGN_REQ=1 accept only signed ones (HEARTBEAT and "
                        "RADIO_STATUS excepted)")
    p.add_argument("--duration", type=float, default=None, help="stop after S seconds of loop time")
    p.add_argument("--connect-timeout", type=float, default=60.0, help="wait S s for the bridge (default 60)")
    p.add_argument("--frame-timeout", type=float, default=30.0,
                   help="stop when the bridge sends no frame for S s (default 30)")
    p.add_argument("--sync", default=None, metavar="URL",
                   help="scenario-driver link that joins the lockstep: at every sync period the vehicle waits for "
                        "the driver's acknowledgement (used by `dragon sitl`)")
    p.add_argument("--sync-period", type=float, default=0.1, help="sync cadence in loop seconds (default 0.1)")
    p.add_argument("--sync-timeout", type=float, default=60.0, help="give up after S s without an ack")
    p.add_argument("--rt-priority", type=int, default=0, metavar="N",
                   help="real-time loop: SCHED_FIFO priority N and locked memory (needs root or CAP_SYS_NICE; "
                        "ArduPilot uses 12; default 0 = normal scheduling)")
    p.add_argument("--summary", default=None, metavar="FILE.json", help="write the run summary (loop statistics)")
    p.add_argument("--timeline", default=None, metavar="FILE.json",
                   help="--hal sitl: write when bytes came from the bridge and each command went out (perf_counter "
                        "ns; dragon bench lockstep reads it)")
    p.add_argument("--quiet", action="store_true", help="no progress messages on stderr")
    from tools.cmd_hil import add_fly_arguments
    add_fly_arguments(p)
    p.set_defaults(handler=run)


def build_registry(params_file: str | None, sets: list[str]):
    """Flight parameters: defaults, then the file, then each --set (all validated, each step atomic)."""
    from flightstack.parameters import ParameterRegistry
    from tools.errors import CommandError
    registry = ParameterRegistry()
    if params_file:
        registry.load_file(params_file)
    values = {}
    for item in sets:
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise CommandError(f"--set '{item}': expected NAME=VALUE, e.g. LOOP_RATE_HZ=400")
        try:
            values[name.strip().upper()] = float(value)
        except ValueError:
            raise CommandError(f"--set '{item}': value '{value}' is not a number") from None
    if values:
        registry.set_many(values)
    return registry


def load_key(path: str | None) -> bytes | None:
    """The signing key of `--key FILE` (None without it); CommandError naming the file if it is unusable."""
    from flightstack.link.signing import KeyFileError, load_key_file
    from tools.errors import CommandError
    if path is None:
        return None
    try:
        return load_key_file(path)
    except KeyFileError as e:
        raise CommandError(f"--key: {e}") from None


def run(args) -> int:
    from flightstack.link.transport import parse_url
    from flightstack.runtime.sync import SyncLost
    from flightstack.runtime.vehicle import Vehicle, VehicleConfig
    from hal.sitl import SitlTimeout, SitlTransport
    from params.robot_description import load_description
    from tools.errors import CommandError
    from tools.lifecycle import Terminated

    def say(text: str) -> None:
        if not args.quiet:
            print(f"dragon fly: {text}", file=sys.stderr, flush=True)

    # the default GCS output only when no link at all was given (`dragon sitl` passes only --sync)
    gcs = args.gcs if args.gcs is not None else ([] if args.sync else ["udpout:127.0.0.1:14550"])
    try:
        for url in gcs + ([args.sync] if args.sync else []):
            parse_url(url)
    except ValueError as e:
        raise CommandError(str(e)) from None
    if args.duration is not None and not args.duration > 0:
        raise CommandError("--duration must be positive")
    from tools.cmd_sim import check_port
    check_port("--sim-port", args.sim_port, allow_zero=False)
    for option, value in (("--connect-timeout", args.connect_timeout), ("--frame-timeout", args.frame_timeout),
                          ("--sync-period", args.sync_period), ("--sync-timeout", args.sync_timeout)):
        if not value > 0:       # also refuses NaN
            raise CommandError(f"{option} {value:g}: must be a positive number of seconds")
    if not 0 <= args.rt_priority <= 99:
        raise CommandError("--rt-priority must be 0..99")
    key = load_key(args.key)
    from tools.out_paths import check_output_file
    if args.timeline and args.hal != "sitl":
        raise CommandError("--timeline records the SITL bridge's exchange: it needs --hal sitl")
    for option, path in (("--log", args.log), ("--summary", args.summary), ("--timeline", args.timeline)):
        if path:   # checked before the vehicle starts: a summary written only at the end is not lost then
            check_output_file(path, option)
    desc = load_description(args.robot)
    from tools.sitl.options import sitl_capacity_problem
    problem = sitl_capacity_problem(desc, args.robot or "the default robot description")
    if problem:
        raise CommandError(problem)
    registry = build_registry(args.params, args.set)
    if args.hal == "hardware":       # the devices are opened now: a missing or wrong port fails here, named
        from tools.cmd_hil import open_hardware
        transport = open_hardware(args, desc, registry, say)
    else:
        transport = SitlTransport(args.sim_host, args.sim_port, desc)
        if args.timeline:
            transport.timeline = {"bytes_in": [], "command_out": []}
    cfg = VehicleConfig(gcs_urls=gcs, sync_url=args.sync, sync_period=args.sync_period,
                        sync_timeout=args.sync_timeout, tlog_path=args.log, duration=args.duration,
                        frame_timeout=args.frame_timeout, rt_priority=args.rt_priority, signing_key=key)
    try:
        vehicle = Vehicle(desc, registry, transport, cfg, log=say)
    except OSError as e:
        transport.close()
        raise CommandError(f"cannot open the GCS links {gcs}: {e.strerror or e}") from None
    rc = 0
    stopped_by: list[int] = []
    try:
        vehicle.warm_up()
        if args.hal == "hardware":
            say("waiting for the first sensor data")
            first = _first_hardware_frame(transport, args.connect_timeout)
        else:
            say(f"connecting to the SITL bridge at {args.sim_host}:{args.sim_port}")
            try:
                transport.connect(timeout=args.connect_timeout)
                first = transport.next_frame(timeout=args.connect_timeout)
            except SitlTimeout as e:
                raise CommandError(str(e)) from None
        if args.hal == "hardware":
            say(f"devices answering; GCS: {', '.join(gcs)}")
        else:
            say(f"connected ({'lockstep' if first.lockstep else 'free-running'} bridge, "
                f"{1.0 / first.period:g} Hz frames); GCS: {', '.join(gcs)}")

        def on_signal(signum, _frame) -> None:
            # stop at the next tick; a loop blocked in a wait (a lockstep peer that died with our parent) is
            # broken out of STOP_GRACE_S later; the summary is written either way
            stopped_by.append(signum)
            vehicle.exit_reason = signal.Signals(signum).name
            vehicle.stop()
            signal.setitimer(signal.ITIMER_REAL, STOP_GRACE_S)

        def on_grace_over(_signum, _frame) -> None:
            raise Terminated(stopped_by[0])
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
            signal.signal(sig, on_signal)
        signal.signal(signal.SIGALRM, on_grace_over)
        try:
            vehicle.run(first)
        except SyncLost as e:
            say(str(e))
            vehicle.exit_reason = "sync lost"
            rc = 3
        except Terminated:
            say("stopped in a wait")
        if vehicle.sensor_link_lost_armed:
            rc = 4                       # the bridge went away in flight: the loop could not go on
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        vehicle.close()
    summary = vehicle.summary()
    if args.summary:
        with open(args.summary, "w") as f:
            json.dump(summary, f)
    if args.timeline:
        with open(args.timeline, "w") as f:
            json.dump(transport.timeline, f)
    loop = summary["loop"]
    say(f"stopped ({summary['reason']}) at t={summary['sim_time_s']:.2f} s: {loop['ticks']} ticks, "
        f"{loop['overruns']} overruns, tick p50 {loop['tick_us_p50']:.0f} us, p99 {loop['tick_us_p99']:.0f} us")
    return 128 + stopped_by[0] if stopped_by and rc == 0 else rc


def _first_hardware_frame(hal, timeout: float):
    """The first frame with IMU data from the board (the devices are open); CommandError naming the silent one."""
    import time

    from tools.errors import CommandError
    deadline = time.monotonic() + timeout
    while True:
        try:
            frame = hal.next_frame(timeout=max(0.0, deadline - time.monotonic()))
            if frame.imu:
                return frame
        except TimeoutError:
            pass
        if time.monotonic() >= deadline:
            faults = [f"{name}: {h.fault}" for name, h in hal.health().items() if not h.ok]
            hal.close()
            raise CommandError(f"--hal hardware: no IMU data within {timeout:g} s ({'; '.join(faults) or 'silent'})")
