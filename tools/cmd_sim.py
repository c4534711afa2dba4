"""`dragon sim --scene NAME ...`: the SITL physics bridge alone (free-running in real time by default,
`--lockstep` for lockstep; `dragon sitl` starts it in lockstep)."""
from __future__ import annotations

import json
import signal
import sys


def register(sub) -> None:
    p = sub.add_parser("sim", help="run the SITL physics bridge (MuJoCo) alone",
                       description="Run the SITL physics bridge. The flight stack connects over TCP "
                                   "(docs/sitl_protocol.md).")
    p.add_argument("--scene", default="empty", help="empty | plate | hatch | box | cylinder (default empty)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true", help="wait for each actuator command (bridge is the clock)")
    mode.add_argument("--realtime", action="store_true", help="free-running, paced to the wall clock (default)")
    p.add_argument("--speed", type=float, default=1.0, help="free-running pace, x real time (default 1)")
    p.add_argument("--port", type=int, default=4560, help="TCP port (default 4560; 0 = any free port)")
    p.add_argument("--control-port", type=int, default=4561, help="UDP port for live events (0 = none)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--robot", default=None, help="robot description YAML (default: the quad)")
    p.add_argument("--rate-hz", type=float, default=100.0, help="sensor frame / control rate (default 100)")
    p.add_argument("--physics-hz", type=float, default=1000.0, help="physics rate (default 1000)")
    p.add_argument("--imu-hz", type=float, default=None, help="IMU rate (default 200; realistic: the profile's)")
    p.add_argument("--profile", default="realistic", metavar="ideal|realistic|FILE.yaml",
                   help="simulated world: realistic (default; sim_bridge/profiles/realistic.yaml), ideal (the robot "
                        "is its description exactly), or a profile file of the same schema")
    p.add_argument("--wind", default=None, metavar="SPEED[:DIR_DEG]",
                   help="steady wind, m/s, blowing towards DIR_DEG clockwise from north (default 0: still air)")
    p.add_argument("--turbulence", default=None, choices=("light", "moderate", "severe"),
                   help="Dryden turbulence on top of --wind (MIL-F-8785C intensities)")
    p.add_argument("--turbulence-model", default="dryden", choices=("dryden", "milspec", "tustin"),
                   help="turbulence source: dryden (sim_bridge/wind.py, default) or JSBSim's milspec / tustin "
                        "(sim_bridge/jsbsim_wind.py)")
    p.add_argument("--physics", default="mujoco", choices=("mujoco", "jsbsim"),
                   help="physics backend: mujoco (default, the physics of record) or jsbsim (the robot as one rigid "
                        "body, for cross-checks; no scenes with objects)")
    p.add_argument("--altitude", type=float, default=None, metavar="M",
                   help="field elevation above sea level, m: ISA air density scales thrust and drag (default 0)")
    p.add_argument("--temperature", type=float, default=None, metavar="DEG_C",
                   help="air temperature, deg C (default: ISA at --altitude)")
    p.add_argument("--event", action="append", default=[], metavar="T:NAME[:ARG..]",
                   help="scheduled scene event or fault, e.g. 3.0:release_object, 5:rotor_loss:2:0.5 (repeatable)")
    p.add_argument("--duration", type=float, default=None, help="stop after S simulated seconds")
    p.add_argument("--timeout", type=float, default=30.0, help="lockstep: give up after S s without a command")
    p.add_argument("--initial-pose", default="normal", help="named pose of the joints at start (default normal)")
    p.add_argument("--esc-nearest", action="store_true",
                   help="the flight stack's ESC map that the ideal world inverts (and a profile's esc_curve 0) is the "
                        "nearest reference table alone, as with ESC_V_BLEND 0 (default: blended, ESC_V_BLEND 1)")
    p.add_argument("--object-pos", default=None, metavar="X,Y,Z", help="plate centre / held object position, ENU m")
    f = p.add_argument_group("faults")
    f.add_argument("--mocap-latency", type=float, default=0.0, help="motion-capture latency, s")
    f.add_argument("--mocap-dropout", type=float, default=0.0, help="probability that a mocap sample is lost")
    f.add_argument("--noise-scale", type=float, default=1.0, help="sensor noise scale factor")
    f.add_argument("--thrust-noise", type=float, default=None,
                   help="thrust noise per fan, N (std dev; default 0.1, realistic: the profile's)")
    f.add_argument("--rotor-loss", action="append", default=[], metavar="I:FRACTION",
                   help="rotor module I keeps FRACTION of its thrust from t=0 (repeatable)")
    f.add_argument("--servo-stuck", action="append", type=int, default=[], metavar="I",
                   help="servo I (wire order) stuck from t=0 (repeatable)")
    f.add_argument("--mass-error", type=float, default=0.0, help="simulated masses = description x (1 + E)")
    f.add_argument("--inertia-error", type=float, default=0.0, help="simulated inertias = description x (1 + E)")
    f.add_argument("--drag-imbalance", type=float, default=0.0, help="net fan-pair yaw drag, Nm per N")
    p.add_argument("--render", default=None, metavar="FILE.mp4|FILE.png",
                   help="render offscreen (MUJOCO_GL=egl): a video, or the last frame as an image")
    p.add_argument("--render-fps", type=float, default=30.0)
    p.add_argument("--json", action="store_true", help="print the run summary as one JSON object")
    p.add_argument("--timeline", default=None, metavar="FILE.json",
                   help="lockstep: write when each command was taken and each frame sent (perf_counter ns; "
                        "dragon bench lockstep reads it)")
    from tools.cmd_hil import add_sim_arguments
    add_sim_arguments(p)
    p.set_defaults(handler=run)


def check_port(option: str, port: int, allow_zero: bool = True) -> None:
    """CommandError unless `port` is a TCP/UDP port number (0 = any free port, where allowed)."""
    from tools.errors import CommandError
    low = 0 if allow_zero else 1
    if not low <= port <= 65535:
        raise CommandError(f"{option} {port}: must be a port number in {low}..65535"
                           + (" (0 = any free port)" if allow_zero else ""))


def _parse_rotor_loss(items):
    from tools.errors import CommandError
    out = []
    for text in items:
        try:
            i, frac = text.split(":")
            out.append((int(i), float(frac)))
        except ValueError:
            raise CommandError(f"--rotor-loss '{text}': expected I:FRACTION, e.g. 2:0.5") from None
    return tuple(out)


def build_simulator(args):
    """Simulator from the parsed options (shared with `dragon sitl`); raises CommandError on bad options."""
    from params.robot_description import DescriptionError
    from sim_bridge.events import EventError
    from sim_bridge.profiles import ProfileError
    from sim_bridge.simulator import Simulator
    from tools.errors import CommandError
    setup = simulator_setup(args)
    try:
        return Simulator(**setup)
    except (DescriptionError, EventError, ProfileError, ValueError) as e:
        raise CommandError(str(e)) from None


def simulator_setup(args) -> dict:
    """The Simulator's arguments from the parsed options, every option checked but the ones only a built world
    can judge (no MuJoCo model: cheap enough for a campaign spec to check each of its worlds); CommandError on
    bad options."""
    from params.robot_description import DescriptionError, load_description
    from sim_bridge.events import EventError, parse_event
    from sim_bridge.model import ModelOptions
    from sim_bridge.profiles import ProfileError, load_profile
    from sim_bridge.scenes import SCENES, SceneOptions
    from sim_bridge.sensors import SensorConfig
    from sim_bridge.simulator import SimConfig
    from sim_bridge.wind import WindConfig, parse_wind
    from tools.errors import CommandError
    from tools.sitl.options import check_seed, sitl_capacity_problem
    check_seed(args.seed)
    if args.scene not in SCENES:
        raise CommandError(f"unknown scene '{args.scene}'; known scenes: {', '.join(SCENES)}")
    try:
        desc = load_description(args.robot)
        problem = sitl_capacity_problem(desc, args.robot or "the default robot description")
        if problem:
            raise CommandError(problem)
        desc.pose(args.initial_pose)
        obj = None
        if args.object_pos:
            try:
                obj = tuple(float(v) for v in args.object_pos.split(","))
            except ValueError:
                raise CommandError(f"--object-pos '{args.object_pos}': expected X,Y,Z in metres, e.g. "
                                   "0.5,0,0.2") from None
        profile = load_profile(args.profile)
        wind = None
        if args.wind is not None or args.turbulence is not None:
            speed, direction = parse_wind(args.wind) if args.wind is not None else (0.0, 0.0)
            wind = WindConfig(speed, direction, args.turbulence, model=getattr(args, "turbulence_model", "dryden"))
        atmosphere = None
        if getattr(args, "altitude", None) is not None or getattr(args, "temperature", None) is not None:
            from sim_bridge.atmosphere import AtmosphereConfig
            atmosphere = AtmosphereConfig(0.0 if args.altitude is None else args.altitude, args.temperature)
        model = ModelOptions(physics_hz=args.physics_hz, mass_scale=1.0 + args.mass_error,
                             inertia_scale=1.0 + args.inertia_error, drag_imbalance=args.drag_imbalance)
        sensors, thrust_noise = _sensor_config(args, profile, SensorConfig)
        cfg = SimConfig(rate_hz=args.rate_hz, model=model, sensors=sensors, scene=SceneOptions(object_position=obj),
                        thrust_noise=thrust_noise, initial_pose=args.initial_pose, lockstep=args.lockstep,
                        rotor_loss=_parse_rotor_loss(args.rotor_loss), stuck_servos=tuple(args.servo_stuck),
                        noise_scale=args.noise_scale, profile=profile, wind=wind,
                        physics=getattr(args, "physics", "mujoco"), atmosphere=atmosphere,
                        esc_voltage_blend=not getattr(args, "esc_nearest", False))
        n_servos = desc.n_joints + 2 * desc.n_links
        events = tuple(parse_event(e, desc.n_rotors, n_servos, args.scene) for e in args.event)
        return {"desc": desc, "scene": args.scene, "config": cfg, "seed": args.seed, "events": events}
    except (DescriptionError, EventError, ProfileError, ValueError) as e:
        raise CommandError(str(e)) from None


def _sensor_config(args, profile, sensor_config):
    """Sensor options: the ideal world's defaults, or the profile's figures (IMU and mocap rates, mocap noise,
    latency and dropout); the fault options add to them. Returns (SensorConfig, thrust noise). The fault options
    are checked as given (the sum with the profile's figures is the sensor model's to check)."""
    from tools.errors import CommandError
    if not 0.0 <= args.mocap_dropout <= 1.0:
        raise CommandError(f"--mocap-dropout {args.mocap_dropout:g}: must be a probability in [0, 1]")
    if not 0.0 <= args.mocap_latency <= 1.0:
        raise CommandError(f"--mocap-latency {args.mocap_latency:g}: must be in [0, 1] s")
    if profile is None:
        return (sensor_config(imu_hz=200.0 if args.imu_hz is None else args.imu_hz,
                              mocap_latency=args.mocap_latency, mocap_dropout_prob=args.mocap_dropout),
                0.1 if args.thrust_noise is None else args.thrust_noise)
    imu, mocap = profile["imu"], profile["mocap"]
    lost = 1.0 - (1.0 - mocap["dropout_prob"]) * (1.0 - args.mocap_dropout)
    sensors = sensor_config(imu_hz=imu["rate_hz"] if args.imu_hz is None else args.imu_hz,
                            gyro_noise=0.0, gyro_bias=0.0, accel_noise=0.0, accel_bias=0.0,  # BoardImu's own
                            mocap_hz=mocap["rate_hz"], mocap_position_noise=mocap["position_noise_m"],
                            mocap_attitude_noise=mocap["attitude_noise_rad"],
                            mocap_latency=mocap["latency_s"] + args.mocap_latency, mocap_dropout_prob=lost)
    return sensors, profile["rotor"]["force_noise_n"] if args.thrust_noise is None else args.thrust_noise


def run(args) -> int:
    from tools import lifecycle
    from tools.errors import CommandError

    lifecycle.raise_on_termination()     # SIGTERM / SIGHUP end the run like Ctrl-C: the summary is still printed

    if args.duration is not None and not args.duration > 0:
        raise CommandError("--duration must be positive")
    if not args.speed > 0:
        raise CommandError("--speed must be positive")
    check_port("--port", args.port)
    check_port("--control-port", args.control_port)
    if not args.timeout > 0:
        raise CommandError(f"--timeout {args.timeout:g}: must be a positive number of seconds")
    if args.render and not 0 < args.render_fps <= 240:
        raise CommandError(f"--render-fps {args.render_fps:g}: must be in (0, 240]")
    if args.render:
        import os
        os.environ.setdefault("MUJOCO_GL", "egl")  # read when mujoco is first imported (below)
        if not args.render.lower().endswith((".mp4", ".png")):
            raise CommandError(f"--render {args.render}: the file must end in .mp4 or .png")
        from tools.out_paths import check_output_file
        check_output_file(args.render, "--render")
    if args.render and args.physics != "mujoco":
        raise CommandError("--render draws the MuJoCo model: it needs --physics mujoco")
    if args.timeline:
        if not args.lockstep:
            raise CommandError("--timeline records the lockstep exchange: it needs --lockstep")
        from tools.out_paths import check_output_file
        check_output_file(args.timeline, "--timeline")
    sim = build_simulator(args)
    if sim.backend.limitations():
        print(f"dragon sim: {sim.backend.limitations()}", file=sys.stderr, flush=True)
    if args.hil:
        from tools.cmd_hil import run_sim
        return run_sim(args, sim)
    hooks = []
    recorder = None
    if args.render:
        from sim_bridge.render import FrameRecorder, RenderError
        try:
            recorder = FrameRecorder(sim, args.render, fps=args.render_fps)
        except RenderError as e:
            raise CommandError(str(e)) from None
        hooks.append(recorder.on_frame)
    from sim_bridge.server import BridgeServer
    server = BridgeServer(sim, port=args.port, lockstep=args.lockstep, control_port=args.control_port or None,
                          duration=args.duration, timeout=args.timeout, speed=args.speed, frame_hooks=hooks,
                          timeline=bool(args.timeline))
    try:
        port = server.bind()
    except OSError as e:
        raise CommandError(f"cannot listen on 127.0.0.1:{args.port}: {e.strerror}") from None
    # the compiled period kernel is ready before "listening" (which says it serves): numba's start-up ~1 s, a cold
    # cache's compile 20-60 s; a signal meanwhile ends the process by the shell's convention, without a summary
    try:
        sim.prepare_kernel()
    except KeyboardInterrupt:
        return 128 + int(lifecycle.received or signal.SIGINT)
    print(f"dragon sim: listening on 127.0.0.1:{port} (scene {args.scene}, "
          f"{'lockstep' if args.lockstep else 'free-running'})", file=sys.stderr, flush=True)
    summary = server.serve()
    if server.timeline is not None:
        with open(args.timeline, "w") as f:
            json.dump(server.timeline, f)
    if recorder is not None:
        summary["render"] = recorder.close()
    summary["scene"] = args.scene
    summary["world"] = sim.world_summary()
    signum = None
    if summary["reason"] == "interrupted":
        signum = lifecycle.received or signal.SIGINT
        summary["reason"] = f"interrupted by {signal.Signals(signum).name}"
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"dragon sim: {summary['frames']} frames, {summary['sim_time_s']} s simulated in "
              f"{summary['wall_time_s']} s ({summary['reason']})", file=sys.stderr)
        print(f"dragon sim: world {json.dumps(summary['world'])}", file=sys.stderr)  # read by dragon sitl
    if signum is not None:
        return 128 + int(signum)             # the shell's convention for "ended by this signal"
    return 0 if summary["reason"] in ("duration", "client disconnected") else 1
