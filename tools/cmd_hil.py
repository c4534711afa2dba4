"""The hardware-in-the-loop options of `dragon sim --hil` and the hardware HAL options of `dragon fly --hal hardware`
(kept here so the two commands' files only carry a hook)."""
from __future__ import annotations

import json
import signal
import sys

HARDWARE_LOOP_SPIN_US = 300      # LOOP_SPIN_US with the hardware HAL unless set (its minimum)


def add_sim_arguments(p) -> None:
    h = p.add_argument_group("hardware in the loop (--hil: emulated devices instead of the TCP bridge, real time)")
    h.add_argument("--hil", action="store_true",
                   help="present the simulated robot through its devices: a Dynamixel bus and a flight-controller "
                        "board on pseudo-terminals, the mocap relay on UDP (paths printed); fly it with "
                        "dragon fly --hal hardware")
    h.add_argument("--servo-baud", type=int, default=1_000_000, help="emulated servo bus baud rate (default 1M)")
    h.add_argument("--board-baud", type=int, default=921600, help="emulated board link baud rate (default 921600)")
    h.add_argument("--return-delay-us", type=float, default=0.0,
                   help="the servos' Return Delay Time, us (default 0)")
    h.add_argument("--mocap-out", default="udpout:127.0.0.1:14560", metavar="udpout:HOST:PORT",
                   help="where the mocap relay sends (default udpout:127.0.0.1:14560)")
    h.add_argument("--hil-fault", action="append", default=[], metavar="T:KIND[:ARG]",
                   help="device fault at sim time T: servo_silent:K, servo_corrupt:K, board_silent, mocap_stop")
    h.add_argument("--hil-nice", type=int, default=-10, metavar="N",
                   help="scheduling niceness of the emulated devices (-20..19, default -10: real devices are not "
                        "descheduled by the onboard computer's load; falls back to the inherited one, said so, "
                        "when not permitted)")


def run_sim(args, sim) -> int:
    from sim_bridge.hil.server import HilServer, parse_fault
    from tools.errors import CommandError
    if args.lockstep:
        raise CommandError("--hil runs at real time: real buses have no lockstep (drop --lockstep)")
    for option, baud in (("--servo-baud", args.servo_baud), ("--board-baud", args.board_baud)):
        if not 9600 <= baud <= 4_500_000:
            raise CommandError(f"{option} {baud}: allowed 9600..4500000")
    if not -20 <= args.hil_nice <= 19:
        raise CommandError(f"--hil-nice {args.hil_nice}: allowed -20..19")
    try:
        faults = [parse_fault(f) for f in args.hil_fault]
        server = HilServer(sim, args.mocap_out, args.servo_baud, args.board_baud,
                           return_delay_s=args.return_delay_us * 1e-6, duration=args.duration, speed=args.speed,
                           faults=faults, nice=args.hil_nice, control_port=args.control_port or None,
                           log=lambda t: print(f"dragon sim: {t}", file=sys.stderr, flush=True))
    except ValueError as e:
        raise CommandError(str(e)) from None
    print(f"dragon sim: {server.device_text()}", file=sys.stderr, flush=True)
    summary = server.serve()
    summary["scene"] = args.scene
    summary["world"] = sim.world_summary()
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"dragon sim: {summary['frames']} frames, {summary['sim_time_s']} s simulated in "
              f"{summary['wall_time_s']} s ({summary['reason']}, {summary['late_frames']} frames late, at most "
              f"{summary['max_late_s']:.3f} s; longest frame's work {summary['max_frame_work_s']:.3f} s, latest wake-up "
              f"{summary['max_wake_late_s']:.3f} s; {summary['stall_watch']['stalls']} stalls > "
              f"{summary['stall_watch']['threshold_s']:g} s, watchdog woke at most "
              f"{summary['stall_watch']['max_watch_late_s']:.3f} s late; niceness {summary['nice']})", file=sys.stderr)
        for rec in summary["stall_watch"]["first"]:
            print(f"dragon sim: stall {json.dumps(rec)}", file=sys.stderr)
    if summary["reason"] == "interrupted":
        from tools import lifecycle
        return 128 + int(lifecycle.received or signal.SIGINT)
    return 0


def add_fly_arguments(p) -> None:
    h = p.add_argument_group("hardware HAL (--hal hardware; ports also from --hal-config FILE.yaml)")
    h.add_argument("--hal-config", default=None, metavar="FILE.yaml",
                   help="HAL config file: servo_bus, servo_baud, servo_ids, servo_latency_ms, board, board_baud, "
                        "mocap, ... (command-line options override it)")
    h.add_argument("--servo-bus", default=None, metavar="PORT", help="Dynamixel bus serial device")
    h.add_argument("--servo-baud", type=int, default=None, help="servo bus baud rate (default 1000000)")
    h.add_argument("--servo-latency-ms", type=float, default=None,
                   help="USB adapter latency of the servo bus, ms (packet timeout; default 1)")
    h.add_argument("--board", default=None, metavar="PORT", help="flight-controller board serial device")
    h.add_argument("--board-baud", type=int, default=None, help="board link baud rate (default 921600)")
    h.add_argument("--mocap", default=None, metavar="udpin:HOST:PORT", help="where the mocap relay sends to")


def open_hardware(args, desc, registry, say):
    """The hardware backend of `dragon fly --hal hardware`, its devices open; CommandError naming the device."""
    from hal.hardware import HardwareConfig, HardwareHal
    from hal.interface import HalOpenError
    from tools.errors import CommandError
    try:
        cfg = HardwareConfig.from_file(args.hal_config) if args.hal_config else HardwareConfig()
    except (ValueError, TypeError) as e:
        raise CommandError(str(e)) from None
    for name in ("servo_bus", "servo_baud", "servo_latency_ms", "board", "board_baud", "mocap"):
        value = getattr(args, name)
        if value is not None:
            setattr(cfg, name, value)
    missing = cfg.missing()
    if missing:
        raise CommandError(f"--hal hardware: no device given for {', '.join(missing)} (or in --hal-config)")
    if "LOOP_SPIN_US" not in registry.changed_from_default():
        # the loop must sleep between ticks: a busy-waiting loop holds the interpreter, and the servo bus thread
        # would read its status packets only at the interpreter's switch interval
        registry.set_many({"LOOP_SPIN_US": HARDWARE_LOOP_SPIN_US})
        say(f"hardware HAL: LOOP_SPIN_US {HARDWARE_LOOP_SPIN_US} (the loop sleeps between ticks for the servo bus "
            f"thread)")
    try:
        hal = HardwareHal(desc, cfg, period=1.0 / float(registry.get("LOOP_RATE_HZ")))
        hal.open()
    except HalOpenError as e:
        raise CommandError(str(e)) from None
    except ValueError as e:
        raise CommandError(f"--hal hardware: {e}") from None
    say(f"hardware HAL: servo bus {cfg.servo_bus} ({cfg.servo_baud} baud), board {cfg.board} "
        f"({cfg.board_baud} baud), mocap {cfg.mocap}")
    return hal
