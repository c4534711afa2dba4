"""`dragon sitl`'s options and everything it refuses before any process starts: SitlOptions, the world options
passed through to the bridge (BRIDGE_FAULTS, world_argv, world_report), the parameter settings of a flight
(METHOD_SETS, flight_sets, board_sets), the physics rate (physics_hz_for) and the checks (check_flight, one
CommandError naming what is wrong; validate_world, check_seed, check_control_port, sitl_capacity_problem).
tools/sitl/runner.py starts the processes and flies."""
from __future__ import annotations

import math
from dataclasses import dataclass, field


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
    # a folder for the lockstep's per-period wall-clock stamps of the three parties (bridge.json, fly.json,
    # driver.json; tools/bench_lockstep.py reads them); lockstep through the SITL HAL only
    timeline: str | None = None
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
    if opt.timeline:
        if opt.realtime or opt.hal != "sitl":
            raise CommandError("a timeline records the lockstep exchange: not with --realtime or --hal hardware")
        check_output_dir(opt.timeline, "timeline")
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
