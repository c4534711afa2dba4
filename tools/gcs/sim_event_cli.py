"""`dragon gcs sim-event NAME [ARG ...]`: a scene event or a fault sent live to a running bridge's UDP control port
(`dragon sim`, `dragon sim --hil`; docs/sitl_protocol.md), for a hand-flown SITL session: a rotor that loses
thrust, a sagging battery, a mocap or IMU outage, a stuck servo, while the vehicle is watched from a ground station.

The event is applied at the bridge's next step, or at simulation time `--at T`. The bridge checks it against its
robot and scene and answers ACCEPTED or DENIED with its reason. Exit status: 0 accepted, 1 refused by the bridge,
2 bad input, 3 no answer.
"""
from __future__ import annotations

import json
import math
import sys

EXIT_REFUSED, EXIT_NO_ANSWER = 1, 3


def live_event_names() -> list[str]:
    from sim_bridge.events import EVENT_SPECS
    return sorted(name for name, spec in EVENT_SPECS.items() if spec.mav_id is not None)


def check_live_event(name: str, args: list[float], at: float | None) -> None:
    """What can be sent at all (the bridge checks the rest against its robot and scene); CommandError else."""
    from sim_bridge.events import EVENT_SPECS, live_arg_count
    from tools.errors import CommandError
    spec = EVENT_SPECS.get(name)
    if spec is None:
        raise CommandError(f"unknown event '{name}'; live events: {', '.join(live_event_names())}")
    if spec.mav_id is None:
        want = ":".join(a.upper() for a in spec.args)
        raise CommandError(f"event '{name}' cannot be sent live; schedule it when the bridge starts: "
                           f"dragon sim --event T:{name}:{want}")
    n_max = live_arg_count(name)
    if not spec.n_required <= len(args) <= n_max:
        names = " ".join(a.upper() for a in spec.args[:n_max]) or "no arguments"
        raise CommandError(f"event '{name}' takes {names} ({spec.n_required} required), got {len(args)}")
    if not all(math.isfinite(a) for a in args):
        raise CommandError(f"event '{name}': the arguments must be finite numbers, got {args}")
    if at is not None and not (math.isfinite(at) and at > 0):
        raise CommandError(f"--at {at}: a simulation time > 0 s")


def _run(args) -> int:
    from tools.errors import CommandError
    from tools.sitl.bridge_events import BridgeEventError, BridgeEvents, BridgeNoAnswer
    name = args.name.strip().lower()
    check_live_event(name, args.args, args.at)
    if not 0 < args.control_port < 65536:
        raise CommandError(f"--control-port {args.control_port}: allowed 1..65535")
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise CommandError(f"--timeout {args.timeout}: a positive number of seconds")
    events = BridgeEvents(args.control_port, exact=False, timeout_s=args.timeout)
    result, text, rc = "ACCEPTED", None, 0
    try:
        events.schedule(args.at, name, args.args)
    except BridgeNoAnswer as e:
        result, text, rc = "NO_ANSWER", f"{e} (is a bridge running with --control-port {args.control_port}?)", \
            EXIT_NO_ANSWER
    except BridgeEventError as e:
        result, text, rc = "DENIED", str(e), EXIT_REFUSED
    finally:
        events.close()
    if args.json:
        print(json.dumps({"event": name, "args": args.args, "at": args.at, "result": result, "text": text}))
    else:
        line = f"sim-event {name}: {result}" + (f" ({text})" if text else "")
        print(line, file=sys.stdout if rc == 0 else sys.stderr)
    return rc


def _events_text() -> str:
    from sim_bridge.events import EVENT_SPECS, live_arg_count
    lines = ["events:"]
    for name in live_event_names():
        spec = EVENT_SPECS[name]
        args = " ".join(a.upper() for a in spec.args[:live_arg_count(name)])
        lines.append(f"  {name} {args}".rstrip() + f": {spec.help}")
    return "\n".join(lines)


def register(sub) -> None:
    import argparse
    p = sub.add_parser("sim-event", help="a scene event or fault, live, on a running bridge's control port "
                                         "(MAV_CMD_DRAGON_SIM_EVENT)", description=__doc__, epilog=_events_text(),
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("name", metavar="NAME", help="the event (below)")
    p.add_argument("args", type=float, nargs="*", metavar="ARG", help="its arguments (below)")
    p.add_argument("--at", type=float, default=None, metavar="T", help="at simulation time T s (default: now)")
    p.add_argument("--control-port", type=int, default=4561, metavar="PORT",
                   help="the bridge's UDP control port on 127.0.0.1 (default 4561, dragon sim's)")
    p.add_argument("--timeout", type=float, default=2.0, metavar="S", help="wait for the bridge's answer (default 2 s)")
    p.add_argument("--json", action="store_true", help="print the outcome as one JSON object")
    p.set_defaults(handler=_run)
