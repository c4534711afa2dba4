"""`dragon gcs ACTION ... --link URL`: the operator's ground station on plain MAVLink.

    dragon gcs monitor [--once] [--json] [--duration S] [--param NAME ...] [--rate HZ]
    dragon gcs arm [--force] | disarm [--force] | takeoff ALT | land | transform POSE [--duration S]
    dragon gcs hold X Y Z [YAW] [--tolerance M] | mode NAME | grasp [FORCE] | release
    dragon gcs servo-torque on|off [--servos all|joints|gimbals]   (disarmed: limp joints to place by hand)
    dragon gcs manipulate --goal X,Y [--yaw DEG] [--contact side|bottom] | manipulate --stop
Every command waits for its COMMAND_ACK (re-sent on silence), prints the result and the vehicle's reason for a refusal;
`--wait` also waits until the effect shows in the telemetry. Exit status: 0 accepted (and done, with --wait),
1 refused by the vehicle, 2 bad input or no vehicle on the link, 3 no answer / --wait timed out.
Positions and yaw are ENU (x east, y north, z up; yaw in degrees from east, counter-clockwise; --yaw-rad for radians).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys

DEFAULT_LINK = "udpin:127.0.0.1:14550"   # `dragon fly` sends to udpout:127.0.0.1:14550 by default
EXIT_REFUSED, EXIT_NO_ANSWER = 1, 3


def default_link() -> str:
    return os.environ.get("DRAGON_LINK", DEFAULT_LINK)


def add_link_options(p: argparse.ArgumentParser) -> None:
    """--link and friends, shared with `dragon param`."""
    g = p.add_argument_group("link")
    g.add_argument("--link", default=None, metavar="URL",
                   help=f"ground-station side of the vehicle's MAVLink link: udpin:HOST:PORT (the vehicle sends "
                        f"to it), udpout:HOST:PORT (the vehicle listens there), tcp:HOST:PORT, tcpin:HOST:PORT "
                        f"(default $DRAGON_LINK or {DEFAULT_LINK}, where `dragon fly` sends by default)")
    g.add_argument("--connect-timeout", type=float, default=5.0, metavar="S",
                   help="wait S s for the vehicle's heartbeat (default 5)")
    g.add_argument("--target-system", type=int, default=None, metavar="ID", help="vehicle sysid (default: first seen)")
    g.add_argument("--target-component", type=int, default=None, metavar="ID", help="vehicle compid")
    g.add_argument("--source-system", type=int, default=255, metavar="ID", help="our sysid (default 255; the vehicle takes commands only from SYSID_MYGCS, 255 by "
                        "default)")
    g.add_argument("--source-component", type=int, default=190, metavar="ID", help="our compid (default 190)")
    g.add_argument("--key", default=None, metavar="FILE",
                   help="MAVLink 2 signing key file (a passphrase, MAVProxy's convention, or 64 hex digits): sign "
                        "what we send and accept only signed answers")


def open_client(args):
    """A connected GcsClient from the link options; CommandError when there is no vehicle."""
    from flightstack.link.signing import KeyFileError, load_key_file
    from tools.errors import CommandError
    from tools.gcs.client import GcsClient, GcsError
    if not args.connect_timeout > 0:
        raise CommandError("--connect-timeout must be positive")
    try:
        key = load_key_file(args.key) if getattr(args, "key", None) else None
    except KeyFileError as e:
        raise CommandError(f"--key: {e}") from None
    try:
        client = GcsClient(args.link or default_link(), sysid=args.source_system, compid=args.source_component,
                           target_system=args.target_system, target_component=args.target_component,
                           signing_key=key)
    except GcsError as e:
        raise CommandError(str(e)) from None
    try:
        client.connect(args.connect_timeout)
    except GcsError as e:
        client.close()
        raise CommandError(str(e)) from None
    return client


def _angle(value: float, args) -> float:
    return math.radians(value) if getattr(args, "yaw_deg", True) else value


# ------------------------------------------------------------------------------------------- monitor
def _monitor(args) -> int:
    from rich.console import Console

    from flightstack.parameters import name_problem
    from tools.errors import CommandError
    from tools.gcs.client import GcsError
    from tools.gcs.monitor import Monitor, collect_once, render, run_live
    for name in args.param:
        problem = name_problem(name)
        if problem:
            raise CommandError(problem)
    if args.rate is not None and not 0 < args.rate <= 1000:
        raise CommandError("--rate must be in (0, 1000] Hz")
    if args.json and not args.once and args.duration is None:
        raise CommandError("--json needs --once or --duration (one snapshot at the end)")
    if args.duration is not None and not args.duration > 0:
        raise CommandError("--duration must be positive")
    client = open_client(args)
    try:
        monitor = Monitor(client, args.param)
        if args.rate is not None:
            request_rates(client, args.rate)
        if args.once:
            snap = collect_once(monitor, args.timeout)
        elif args.json:
            monitor.start()
            import time
            end = time.monotonic() + args.duration
            while time.monotonic() < end:
                monitor.pump(min(0.05, max(0.0, end - time.monotonic())))
            snap = monitor.snapshot()
        else:
            console = Console(stderr=False)
            snap = run_live(monitor, console, duration=args.duration, refresh_hz=args.refresh)
            return 0
    except GcsError as e:
        raise CommandError(str(e)) from None
    finally:
        client.close()
    if args.json:
        print(json.dumps(snap, indent=None if args.compact else 2, default=_json_default))
    else:
        out = Console()
        out.print(render(snap, *out.size))
    if args.once and not snap.get("complete"):
        print(f"dragon gcs monitor: incomplete snapshot, missing {', '.join(snap['missing'])}", file=sys.stderr)
        return EXIT_NO_ANSWER
    return 0


def _json_default(o):
    try:
        return float(o)
    except (TypeError, ValueError):
        return str(o)


HIGH_RATE_STREAMS = ("ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "DRAGON_CONTROL_STATUS",
                     "DRAGON_JOINT_STATUS", "POSITION_TARGET_LOCAL_NED", "ACTUATOR_OUTPUT_STATUS")


def request_rates(client, hz: float) -> None:
    """MAV_CMD_SET_MESSAGE_INTERVAL for the high-rate streams (the vehicle has one schedule for all its links)."""
    from flightstack.link.dialect import mavlink as d
    from tools.errors import CommandError
    for name in HIGH_RATE_STREAMS:
        mid = getattr(d, f"MAVLINK_MSG_ID_{name}")
        out = client.command_long(d.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / hz, 0, 0, 0, 0, 0)
        if not out.ok:
            raise CommandError(f"the vehicle refused {name} at {hz:g} Hz: {out.result_name} {out.text or ''}")


# ------------------------------------------------------------------------------------------- commands
def _command(args) -> int:
    from tools.errors import CommandError
    from tools.gcs import commands as C
    from tools.gcs.client import GcsError
    if args.attempts < 1 or not args.ack_timeout > 0:
        raise CommandError("--attempts must be >= 1 and --ack-timeout positive")
    wait_timeout = getattr(args, "wait_timeout", None)
    if getattr(args, "wait", False) and not (math.isfinite(wait_timeout) and wait_timeout > 0):
        raise CommandError(f"--wait-timeout {wait_timeout:g}: must be a positive number of seconds")
    action = args.gcs_action
    kw = {"timeout": args.ack_timeout, "attempts": args.attempts}
    try:
        # validate the arguments before touching the link
        if action == "hold":
            call = lambda c: C.hold(c, args.x, args.y, args.z,
                                    None if args.yaw is None else _angle(args.yaw, args), **kw)
            for label in ("x", "y", "z"):
                C._finite(label, getattr(args, label))
            if args.yaw is not None:
                C._finite("yaw", args.yaw)
            if not (math.isfinite(args.tolerance) and args.tolerance > 0):
                raise GcsError(f"hold: --tolerance {args.tolerance:g} m must be a positive number")
        elif action == "takeoff":
            if not (math.isfinite(args.altitude) and args.altitude > 0):
                raise GcsError(f"takeoff altitude {args.altitude:g} m must be a positive number")
            call = lambda c: C.takeoff(c, args.altitude, **kw)
        elif action == "transform":
            if not args.pose.isascii() or not 0 < len(args.pose) <= 16 or not math.isfinite(args.duration) \
                    or args.duration < 0:
                raise GcsError(f"transform: pose {args.pose!r} must be 1..16 ASCII characters and --duration >= 0")
            call = lambda c: C.transform(c, args.pose, args.duration, **kw)
        elif action == "mode":
            from flightstack.link.modes import mode_number
            try:
                mode_number(args.mode)
            except ValueError as e:
                raise GcsError(str(e)) from None
            call = lambda c: C.set_mode(c, args.mode, **kw)
        elif action == "grasp":
            if not (math.isfinite(args.force) and args.force >= 0):
                raise GcsError(f"grasp: contact force {args.force:g} N must be >= 0")
            call = lambda c: C.grasp(c, args.force, **kw)
        elif action in ("arm", "disarm"):
            fn = C.arm if action == "arm" else C.disarm
            call = lambda c: fn(c, args.force, **kw)
        elif action == "land":
            call = lambda c: C.land(c, **kw)
        elif action == "release":
            call = lambda c: C.release(c, **kw)
        elif action == "servo-torque":
            call = lambda c: C.servo_torque(c, args.state == "on", args.servos, **kw)
        elif action == "manipulate":
            goal = None
            if not args.stop:
                try:
                    goal = tuple(float(v) for v in (args.goal or "").split(","))
                except ValueError:
                    goal = ()
                if len(goal) != 2 or not all(math.isfinite(v) for v in goal):
                    raise GcsError(f"manipulate: --goal {args.goal!r} must be X,Y (ENU m)")
            if args.yaw is not None:
                C._finite("yaw", args.yaw)      # before the link, as hold's
            yaw = None if args.yaw is None else (math.radians(args.yaw) if args.yaw_deg else args.yaw)
            call = lambda c: C.manipulate(c, goal, yaw, args.contact, args.stop, **kw)
        else:
            raise CommandError(f"unknown action {action}")
    except GcsError as e:
        raise CommandError(str(e)) from None
    client = open_client(args)
    waited = None
    wait_error = None
    try:
        outcome = call(client)
        if outcome.ok and getattr(args, "wait", False):
            try:
                waited = C.wait_effect(client, action, args, args.wait_timeout)
            except GcsError as e:
                wait_error = str(e)
    except GcsError as e:
        raise CommandError(str(e)) from None
    finally:
        client.close()
    rc = 0 if outcome.ok else (EXIT_NO_ANSWER if outcome.result is None else EXIT_REFUSED)
    if wait_error:
        rc = EXIT_NO_ANSWER
    if args.json:
        out = {"action": action, **outcome.as_dict()}
        if getattr(args, "wait", False):
            out["waited_s"] = None if waited is None else round(waited, 3)
            out["wait_error"] = wait_error
        print(json.dumps(out))
    else:
        if outcome.result is None:
            line = f"{action}: no COMMAND_ACK after {outcome.attempts} attempt(s) ({outcome.elapsed_s:.1f} s)"
        else:
            line = f"{action}: {outcome.result_name}"
            if outcome.text:
                line += f" ({outcome.text})"
        print(line, file=sys.stdout if outcome.ok else sys.stderr)
        if waited is not None:
            print(f"{action}: done after {waited:.1f} s")
        if wait_error:
            print(f"{action}: {wait_error}", file=sys.stderr)
    return rc


def _add_command_options(p, wait: bool = True) -> None:
    p.add_argument("--ack-timeout", type=float, default=1.0, metavar="S", help="wait per attempt (default 1 s)")
    p.add_argument("--attempts", type=int, default=3, help="send at most N times (default 3)")
    p.add_argument("--json", action="store_true", help="print the outcome as one JSON object")
    if wait:
        p.add_argument("--wait", action="store_true", help="after ACCEPTED, wait until the effect shows in the "
                                                           "telemetry")
        p.add_argument("--wait-timeout", type=float, default=60.0, metavar="S", help="(default 60 s)")
    add_link_options(p)
    p.set_defaults(handler=_command)


def register(subparsers) -> None:
    parser = subparsers.add_parser("gcs", help="ground station: live monitor and vehicle commands over MAVLink",
                                   description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="gcs_action", metavar="ACTION")
    sub.required = True

    p = sub.add_parser("monitor", help="live dashboard (--once --json: one snapshot as JSON)")
    p.add_argument("--once", action="store_true", help="collect one complete snapshot, print it and exit")
    p.add_argument("--json", action="store_true", help="print the snapshot as JSON (with --once or --duration)")
    p.add_argument("--compact", action="store_true", help="JSON on one line")
    p.add_argument("--duration", type=float, default=None, metavar="S", help="run S seconds, then exit")
    p.add_argument("--timeout", type=float, default=5.0, metavar="S",
                   help="--once: give up on a complete snapshot after S s (default 5)")
    p.add_argument("--param", action="append", default=[], metavar="NAME",
                   help="watch a parameter (repeatable); its changes show live")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="ask the vehicle to stream attitude, position, control and joint status at HZ")
    p.add_argument("--refresh", type=float, default=5.0, metavar="HZ", help="redraws per second (default 5)")
    add_link_options(p)
    p.set_defaults(handler=_monitor)

    p = sub.add_parser("arm", help="arm (MAV_CMD_COMPONENT_ARM_DISARM)")
    p.add_argument("--force", action="store_true", help="skip the pre-arm checks (magic 2989)")
    _add_command_options(p)
    p = sub.add_parser("disarm", help="disarm")
    p.add_argument("--force", action="store_true", help="disarm even in flight (magic 21196)")
    _add_command_options(p)
    p = sub.add_parser("takeoff", help="take off to ALT m above home (MAV_CMD_NAV_TAKEOFF)")
    p.add_argument("altitude", type=float, metavar="ALT")
    _add_command_options(p)
    p = sub.add_parser("land", help="land here and disarm (MAV_CMD_NAV_LAND)")
    _add_command_options(p)
    p = sub.add_parser("transform", help="move the joints to the named POSE (DRAGON_TRANSFORM_REQUEST)")
    p.add_argument("pose", metavar="POSE")
    p.add_argument("--duration", type=float, default=0.0, metavar="S", help="at least S s (default: fastest)")
    _add_command_options(p)
    p = sub.add_parser("hold", help="hold the CoG at ENU X Y Z m [YAW deg] (MAV_CMD_DO_REPOSITION)")
    p.add_argument("x", type=float, metavar="X")
    p.add_argument("y", type=float, metavar="Y")
    p.add_argument("z", type=float, metavar="Z")
    p.add_argument("yaw", type=float, nargs="?", default=None, metavar="YAW")
    p.add_argument("--yaw-rad", dest="yaw_deg", action="store_false", help="YAW is in radians (default degrees)")
    p.add_argument("--tolerance", type=float, default=0.1, metavar="M", help="--wait: within M m (default 0.1)")
    _add_command_options(p)
    p = sub.add_parser("mode", help="switch flight mode by name (MAV_CMD_DO_SET_MODE)")
    p.add_argument("mode", metavar="NAME")
    _add_command_options(p)
    p = sub.add_parser("grasp", help="grasp the object (MAV_CMD_DRAGON_GRASP)")
    p.add_argument("force", type=float, nargs="?", default=0.0, metavar="FORCE", help="contact force N (0 = default)")
    _add_command_options(p, wait=False)
    p = sub.add_parser("release", help="release the object (MAV_CMD_DRAGON_RELEASE)")
    _add_command_options(p, wait=False)
    p = sub.add_parser("servo-torque", help="disarmed: servo torque off (limp, the links placed by hand) or on again "
                                            "(MAV_CMD_DRAGON_SERVO_TORQUE)")
    p.add_argument("state", choices=("on", "off"))
    p.add_argument("--servos", choices=("all", "joints", "gimbals"), default="all", help="which servos (default all)")
    _add_command_options(p, wait=False)
    p = sub.add_parser("manipulate", help="move the plate to a goal pose (MAV_CMD_DRAGON_MANIPULATE); progress in "
                                          "the monitor")
    p.add_argument("--goal", default=None, metavar="X,Y", help="object goal position, ENU m")
    p.add_argument("--yaw", type=float, default=None, help="object goal yaw (default: its present yaw)")
    p.add_argument("--yaw-rad", dest="yaw_deg", action="store_false", help="--yaw in radians (default degrees)")
    p.add_argument("--contact", default="side", choices=("side", "bottom"))
    p.add_argument("--stop", action="store_true", help="abort the manipulation (hover in place)")
    _add_command_options(p, wait=False)
    from tools.gcs.mission_cli import register as register_mission
    register_mission(sub, add_link_options)
    from tools.gcs.sim_event_cli import register as register_sim_event
    register_sim_event(sub)
