"""`dragon bench control|sitl|loop|tick|lockstep|manip [--json]`: speed is measured here, never asserted by timed tests."""
from __future__ import annotations

import importlib
import json
import math

from tools.errors import CommandError


def register(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks (control loop, SITL physics)")
    bsub = p.add_subparsers(dest="bench", metavar="WHAT")
    bsub.required = True
    c = bsub.add_parser("control", help="control-loop kernels (tools.bench_control)")
    c.add_argument("--json", action="store_true", help="print one JSON object")
    c.add_argument("--ticks", type=int, default=10000, help="control ticks to time (at least 10000)")
    c.add_argument("--seed", type=int, default=0, help="seed of the random configurations and targets")
    c.add_argument("--robot", default=None, help="robot description YAML (default: the quad)")
    c.set_defaults(handler=_runner("tools.bench_control", "bench_control"))
    s = bsub.add_parser("sitl", help="SITL bridge physics: physics_rtf, physics_contacts_rtf")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per case (default 5)")
    s.add_argument("--repeats", type=int, default=2, help="best of N (default 2, at least 1)")
    s.add_argument("--no-link", action="store_true", help="skip the lockstep TCP loopback case")
    s.add_argument("--no-hover", action="store_true", help="skip hover_rtf (the whole lockstep SITL hover flight)")
    s.add_argument("--no-jsbsim", action="store_true", help="skip the JSBSim backend's in-air run (jsbsim_*)")
    s.add_argument("--profile", default="realistic", metavar="ideal|realistic|FILE.yaml",
                   help="simulated world of the in-process runs (default realistic, as dragon sim/sitl)")
    s.add_argument("--hover-seconds", type=float, default=10.0, help="hover time of the hover_rtf flight (s)")
    s.set_defaults(handler=_runner("tools.bench_jsbsim", "bench_sitl_both_backends"))
    lp = bsub.add_parser("loop", help="the onboard loop's tick times and overruns: lockstep, real time against "
                                      "the bridge, and alone, per rate; plus the machine's stall floor")
    lp.add_argument("--json", action="store_true", help="print one JSON object")
    lp.add_argument("--seconds", type=float, default=10.0, help="hover seconds per case (default 10)")
    lp.add_argument("--rates", default="100,400", help="loop rates in Hz, comma-separated (default 100,400)")
    lp.set_defaults(handler=_runner("tools.bench_hover", "bench_loop_command"))
    tk = bsub.add_parser("tick", help="the flight tick's stages in an in-process lockstep hover (tools.bench_tick)")
    tk.add_argument("--json", action="store_true", help="print one JSON object")
    tk.add_argument("--ticks", type=int, default=1000, help="hover ticks to time (default 1000, at least 100)")
    tk.add_argument("--seed", type=int, default=0, help="seed of the simulated world")
    tk.add_argument("--profile", default="realistic", metavar="ideal|realistic|FILE.yaml",
                    help="simulated world (default realistic)")
    tk.set_defaults(handler=_runner("tools.bench_tick", "bench_tick"))
    ls = bsub.add_parser("lockstep", help="where a lockstep SITL hover's wall time goes, period by period: bridge, "
                                          "hand-offs, flight stack, markers (tools.bench_lockstep)")
    ls.add_argument("--json", action="store_true", help="print one JSON object")
    ls.add_argument("--hover-seconds", type=float, default=10.0, help="hover time of the flight (s, default 10)")
    ls.add_argument("--seed", type=int, default=0, help="seed of the simulated world")
    ls.set_defaults(handler=_runner("tools.bench_lockstep", "bench_lockstep"))
    mp = bsub.add_parser("manip", help="QP solvers of the whole-body manipulation planning step (Appendix E) and "
                                       "the planning step's cost (tools.bench_manip)")
    mp.add_argument("--json", action="store_true", help="print one JSON object")
    mp.add_argument("--cases", type=int, default=50, help="planning QPs per case family (default 50, at least 5)")
    mp.add_argument("--seed", type=int, default=0, help="seed of the random poses and goals")
    mp.add_argument("--robot", default=None, help="robot description YAML (default: the quad)")
    mp.set_defaults(handler=_runner("tools.bench_manip", "bench_manip"))


def _positive(option: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0):       # NaN too
        raise CommandError(f"{option} {value:g}: must be a positive number of seconds")


def _at_least(option: str, value: int, lo: int) -> None:
    if value < lo:
        raise CommandError(f"{option} {value}: must be at least {lo}")


def check_bench_args(args) -> None:
    """The bench's arguments refused before anything is measured (CommandError naming the option), not clipped
    to a figure of another run than the one asked for."""
    what = args.bench
    if what in ("sitl", "loop"):
        _positive("--seconds", args.seconds)
    if what == "sitl":
        _at_least("--repeats", args.repeats, 1)
    if what in ("sitl", "lockstep"):
        _positive("--hover-seconds", args.hover_seconds)
    if what == "lockstep":
        from tools.sitl.options import check_seed
        check_seed(args.seed)
    if what == "loop":
        try:
            rates = [float(r) for r in args.rates.split(",")]
        except ValueError:
            raise CommandError(f"--rates {args.rates!r}: expected loop rates in Hz, comma-separated, e.g. 100,400") from None
        if not rates or not all(math.isfinite(r) for r in rates):
            raise CommandError(f"--rates {args.rates!r}: expected finite loop rates in Hz, comma-separated")
    if what == "control":
        _at_least("--ticks", args.ticks, 10000)
    if what == "tick":
        _at_least("--ticks", args.ticks, 100)
    if what == "manip":
        _at_least("--cases", args.cases, 5)
    profile = getattr(args, "profile", None)
    if profile is not None:
        from sim_bridge.profiles import ProfileError, load_profile
        try:
            load_profile(profile)
        except ProfileError as e:
            raise CommandError(str(e)) from None


def _runner(module: str, func: str):
    def run(args) -> int:
        check_bench_args(args)
        result = getattr(importlib.import_module(module), func)(args)  # lazy: heavy imports only when asked
        if args.json:
            print(json.dumps(result))
        else:
            width = max(len(k) for k in result) if result else 0
            for k, v in result.items():
                print(f"{k:<{width}}  {v}")
        return 0
    return run
