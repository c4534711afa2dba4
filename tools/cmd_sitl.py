"""`dragon sitl --scenario NAME ...`: fly a scenario end to end in SITL and write its report.

Launches the bridge (`dragon sim --lockstep`) and the flight stack (`dragon fly --hal sitl --sync ...`) as separate
processes on loopback, and drives the vehicle as a ground station over MAVLink from this process (tools/sitl).
The report JSON (DESIGN.md) goes to --report and stdout; the exit status is 0 only when the scenario's criteria held.
"""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("sitl", help="fly a SITL scenario (bridge + flight stack + scripted GCS) and report",
                       description="Run a SITL scenario in lockstep: the bridge and the flight stack as separate "
                                   "processes, a scenario driver acting as ground station over MAVLink.")
    p.add_argument("form", nargs="?", choices=("compare",), default=None,
                   help="compare: fly the scenario with both methods (same seed) and print them side by side")
    p.add_argument("--scenario", required=True,
                   help="hover | transform | singular | mission | mission_gcs | grasp-box | grasp-cylinder | "
                        "grasp-slip | plate-side | plate-side-prev | plate-bottom | plate-bottom-prev | a fault "
                        "scenario fs-rotor-50, fs-rotor-100, fs-mocap-0.5, fs-mocap-5, fs-gcs-loss, fs-battery, "
                        "fs-battery-crit, fs-imu-loss, fs-servo-stuck, fs-gimbal-stuck, fs-weak-takeoff, fs-fence, "
                        "fs-bridge-kill (docs/failsafes.md)")
    p.add_argument("--duration", type=float, default=None,
                   help="hover time of the scenario's measured hover phase, s (scenario default otherwise)")
    p.add_argument("--method", choices=("proposed", "conventional", "joint-only"), default="proposed",
                   help="control method (CTRL_METHOD 0 / 1); joint-only: proposed, grasping without the internal "
                        "wrench (GRASP_METHOD 1)")
    p.add_argument("--robot", default=None, help="robot description YAML (default: the quad)")
    p.add_argument("--params", default=None, metavar="FILE", help="flight parameter file")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="set a parameter (repeatable)")
    p.add_argument("--seed", type=int, default=0, help="simulation seed (default 0)")
    p.add_argument("--realtime", action="store_true", help="run the bridge free-running at real time")
    p.add_argument("--hal", choices=("sitl", "hardware"), default="sitl",
                   help="hardware: fly through the hardware HAL against dragon sim --hil (emulated servo bus, "
                        "board and mocap relay; real time)")
    p.add_argument("--gcs", action="append", default=[], metavar="URL",
                   help="extra ground-station output of the vehicle, e.g. udpout:127.0.0.1:14550 (repeatable)")
    p.add_argument("--report", default=None, metavar="FILE.json", help="write the report here too")
    p.add_argument("--log", default=None, metavar="FILE.tlog", help="record the vehicle's GCS link traffic")
    p.add_argument("--key", default=None, metavar="FILE",
                   help="MAVLink 2 signing key file for the vehicle's GCS links (see dragon fly --key); the "
                        "scenario driver signs with it too")
    p.add_argument("--plots", default=None, metavar="DIR",
                   help="after the flight, write the log plots (dragon log plot) of its tlog into DIR")
    p.add_argument("--keep-logs", default=None, metavar="DIR", help="keep the child processes' logs in DIR")
    p.add_argument("--control-port", type=int, default=None, metavar="PORT",
                   help="the bridge's UDP control port (default: a free one): live faults by hand with dragon gcs "
                        "sim-event NAME ARG.. --control-port PORT")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument("--json", action="store_true", help="compare: print one JSON object (both reports)")
    w = p.add_argument_group("simulated world (passed to the bridge, dragon sim; the report records what is set)")
    w.add_argument("--scene", default="empty", help="empty | plate | box | cylinder (default empty)")
    w.add_argument("--profile", default="realistic", metavar="ideal|realistic|FILE.yaml",
                   help="simulation profile (dragon sim --profile; default realistic)")
    w.add_argument("--wind", default=None, metavar="SPEED[:DIR]",
                   help="steady wind, m/s, blowing towards DIR degrees clockwise from north (dragon sim --wind)")
    w.add_argument("--turbulence", default=None, choices=("light", "moderate", "severe"),
                   help="turbulence on top of --wind (MIL-F-8785C intensities)")
    w.add_argument("--turbulence-model", default=None, choices=("dryden", "milspec", "tustin"),
                   help="turbulence source: dryden (default) or JSBSim's milspec / tustin")
    w.add_argument("--physics", default=None, choices=("mujoco", "jsbsim"),
                   help="physics backend of the bridge (default mujoco; jsbsim: one rigid body, cross-checks)")
    w.add_argument("--altitude", type=float, default=None, metavar="M",
                   help="field elevation above sea level, m (ISA density scales thrust and drag)")
    w.add_argument("--temperature", type=float, default=None, metavar="DEG_C", help="air temperature, deg C")
    w.add_argument("--sim-robot", default=None, metavar="FILE",
                   help="the bridge simulates this description while the flight stack is given --robot "
                        "(same number of links and joints)")
    w.add_argument("--mass-error", type=float, default=None, help="simulated masses = description x (1 + E)")
    w.add_argument("--inertia-error", type=float, default=None, help="simulated inertias = description x (1 + E)")
    w.add_argument("--rotor-loss", action="append", default=[], metavar="I:FRACTION",
                   help="rotor module I keeps FRACTION of its thrust from t=0 (repeatable)")
    w.add_argument("--mocap-latency", type=float, default=None, help="motion-capture latency, s")
    w.add_argument("--mocap-dropout", type=float, default=None, help="probability that a mocap sample is lost")
    w.add_argument("--servo-stuck", action="append", type=int, default=[], metavar="I",
                   help="servo I (wire order) stuck from t=0 (repeatable)")
    w.add_argument("--noise-scale", type=float, default=None, help="sensor noise scale factor")
    w.add_argument("--thrust-noise", type=float, default=None, help="thrust noise per fan, N (std dev)")
    w.add_argument("--event", action="append", default=[], metavar="T:NAME[:ARG..]",
                   help="scheduled scene event or fault, e.g. 5:rotor_loss:2:0.5 (repeatable)")
    p.set_defaults(handler=run)


def run(args) -> int:
    if args.form == "compare":
        from tools.sitl.compare import run_compare
        return run_compare(args)
    from tools.sitl.runner import run_from_args
    return run_from_args(args)
