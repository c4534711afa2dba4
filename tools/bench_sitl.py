"""`dragon bench sitl`: how fast the SITL bridge's physics runs on this machine (real-time factors).

physics_rtf: robot alone in the air at its hover thrust (normal form), 1 kHz physics, the bridge's whole
per-period work except sockets (ESC inversion, rotor lag, servo models, sensor models) at a 100 Hz frame rate, in
blocks of 1 s from the hover start (open loop, a drawn robot would otherwise fall to the floor within seconds), each
followed by a block of bare MuJoCo steps over the same simulated time (the reference).
physics_contacts_rtf: the same in the plate scene with the robot resting on the floor (robot-floor contacts,
the plate asleep on its frame). Also: the raw MuJoCo step cost, the frame encode cost and, unless --no-link,
a lockstep TCP loopback run against the minimal reference client in a second process.

The machines differ and drift (MuJoCo's own step for the robot took 12, 20 and 37 us on these VMs within days), so
the figures that matter are ratios to `mj_step_us_air`, MuJoCo's bare `mj_step` for the robot hovering in the air,
measured beside every run (in-air bridge runs: after each of its 1 s blocks, the run's figure the median of its
block ratios; the hover: before and after it, the lower): `bridge_vs_mj_step` = the
bridge's whole cost per physics step / mj_step_us_air (`bridge_vs_mj_step_cpu_runs`: the same in CPU time), and `hover_vs_bare_physics` = the lockstep hover's wall
time / (its simulated time in bare physics steps). Every run is listed; the headline figure is the best run."""
from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np


def _hover_fans(sim):
    b = sim.backend
    c = b.d.subtree_com[b.root_body]
    p = b.d.site_xpos[[b.m.site(f"thrust{i + 1}").id for i in range(sim.desc.n_links)]]
    a = np.vstack([np.ones(len(p)), p[:, 1] - c[1], -(p[:, 0] - c[0])])
    lam = np.linalg.lstsq(a, [b.m.body_subtreemass[b.root_body] * sim.desc.gravity, 0, 0], rcond=None)[0]
    return np.repeat(lam / 2, 2)


PROFILE = ["realistic"]  # the simulated world of the in-process runs (`--profile`; `dragon sim`'s default)


def _config(**kw):
    """SimConfig of the bench's profile, as `dragon sim` builds it with its default options."""
    from types import SimpleNamespace

    from sim_bridge.profiles import load_profile
    from sim_bridge.sensors import SensorConfig
    from sim_bridge.simulator import SimConfig
    from tools.cmd_sim import _sensor_config
    profile = load_profile(PROFILE[0])
    opts = SimpleNamespace(imu_hz=None, mocap_latency=0.0, mocap_dropout=0.0, thrust_noise=None)
    sensors, thrust_noise = _sensor_config(opts, profile, SensorConfig)
    return SimConfig(sensors=sensors, thrust_noise=thrust_noise, profile=profile, **kw)


def _hover_start(scene: str = "empty"):
    """A simulator in the air at its hover thrust (normal form) and the hover command."""
    from sim_bridge.hardware import thrust_to_duty
    from sim_bridge.simulator import Simulator
    pos = (0.0, 0.0, 2.0)
    fans = _hover_fans(Simulator(scene=scene, config=_config(initial_position=pos)))
    sim = Simulator(scene=scene, config=_config(initial_position=pos, initial_thrust=tuple(fans)))
    duty = thrust_to_duty(fans, sim.battery.voltage, sim.desc.esc)
    return sim, _as_decoded(sim.command_from_physical(duty, sim.backend.servo_angles()))


def _as_decoded(cmd):
    """The command as the bridge's decoder hands it to the simulator: read-only arrays owning their data (so the
    simulator validates it once, as it does a received command, not in every frame)."""
    for a in (cmd.esc_duty, cmd.servo_target):
        if a.base is not None:
            raise ValueError("bench command arrays must own their data")
        a.flags.writeable = False
    return cmd


_AIR: list = []
AIR_BLOCK_FRAMES = 100


def mj_step_us_air(n: int = 2000) -> float:
    """MuJoCo's bare `mj_step` [us] for the robot in the air at hover thrust (a fresh copy of the hover start
    state every call, so every measurement steps the same flight)."""
    return _mj_step_air(n)[0]


def _mj_step_air(n: int) -> tuple[float, float]:
    """`mj_step_us_air`'s wall time and this thread's CPU time per step [us]."""
    import copy

    import mujoco
    if not _AIR:
        sim, _ = _hover_start()  # its controls are the hover thrusts and the servos' start angles
        _AIR.append((sim.backend.m, copy.copy(sim.backend.d)))
    m, d0 = _AIR[0]
    d = copy.copy(d0)
    step = mujoco.mj_step
    t0, c0 = time.perf_counter(), time.thread_time()
    for _ in range(n):
        step(m, d)
    return (time.perf_counter() - t0) / n * 1e6, (time.thread_time() - c0) / n * 1e6


def _run(scene: str, seconds: float) -> tuple[float, float]:
    """The robot resting on the floor of `scene`, disarmed: real-time factor and the raw step after it."""
    from sim_bridge.simulator import Simulator
    sim = Simulator(scene=scene, config=_config())
    cmd = _as_decoded(sim.command_from_physical(np.zeros(sim.n_fans), sim.backend.servo_angles(), armed=False))
    for _ in range(50):  # warm up (objects fall asleep)
        sim.step(cmd)
    n = int(round(seconds * sim.cfg.rate_hz))
    t0 = time.perf_counter()
    for _ in range(n):
        sim.step(cmd)
    wall = time.perf_counter() - t0
    raw = _raw_step_us(sim)
    return n / sim.cfg.rate_hz / wall, raw


def _air_run(seconds: float) -> dict:
    """One in-air bridge run, its 1 s blocks interleaved with blocks of MuJoCo's bare step over the same
    simulated time (on a loaded machine the load changes within seconds; a reference taken beside each block
    follows it): the run's ratio is the median of its block ratios, its mj_step_us the median bare step. Each
    block's reference is the lower of a bare block just before and one just after it (as hover_rtf's): this VM's
    step time is bimodal (11-12 against 19-21 us within a minute), and one bare block caught in the slow state
    had put the bridge's CPU time per step at 0.96 of MuJoCo's own step, which the bridge contains."""
    sim, cmd = _hover_start()
    for _ in range(50):  # warm up
        sim.step(cmd)
    n_blocks = max(1, int(round(seconds * sim.cfg.rate_hz / AIR_BLOCK_FRAMES)))
    steps = AIR_BLOCK_FRAMES * sim.n_sub
    bridge_us, bare_us, cpu_ratios = [], [], []
    for _ in range(n_blocks):
        sim.reset()
        wall_before, cpu_before = _mj_step_air(steps)
        t0, c0 = time.perf_counter(), time.thread_time()
        for _ in range(AIR_BLOCK_FRAMES):
            sim.step(cmd)
        bridge_us.append((time.perf_counter() - t0) / steps * 1e6)
        cpu_us = (time.thread_time() - c0) / steps * 1e6
        wall, cpu = _mj_step_air(steps)
        bare_us.append(min(wall, wall_before))
        cpu_ratios.append(cpu_us / min(cpu, cpu_before))
    ratios = [b / m for b, m in zip(bridge_us, bare_us)]
    step_us = float(np.median(bridge_us))  # wall time per 1 ms physics step
    return {"rtf": 1e3 / step_us, "mj_step_us": float(np.median(bare_us)), "step_us": step_us,
            "ratio": float(np.median(ratios)), "cpu_ratio": float(np.median(cpu_ratios))}


def _raw_step_us(sim, n: int = 2000) -> float:
    import mujoco
    b = sim.backend
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(b.m, b.d)
    return (time.perf_counter() - t0) / n * 1e6


def _encode_us(n: int = 500) -> float:
    from sim_bridge.codec import FrameEncoder
    from sim_bridge.simulator import Simulator
    sim = Simulator(scene="box")
    frame = sim.step(None)
    enc = FrameEncoder()
    t0 = time.perf_counter()
    for _ in range(n):
        enc.encode(frame)
    return (time.perf_counter() - t0) / n * 1e6


_CLIENT = """
import sys, numpy as np
from sim_bridge.reference_client import ReferenceClient
from sim_bridge.link_types import ActuatorCommand
c = ReferenceClient(int(sys.argv[1]))
tgt = np.array([int(x) for x in sys.argv[2].split(",")])
while True:
    msgs = c.read_frame(timeout=60)
    if msgs is None:
        break
    f = msgs[-1]
    c.send_command(ActuatorCommand(f.frame_seq, f.time_usec, False, np.zeros(8), tgt))
"""


def _link_rtf(seconds: float) -> float:
    from sim_bridge.server import BridgeServer
    from sim_bridge.simulator import Simulator
    sim = Simulator(scene="empty")
    server = BridgeServer(sim, port=0, lockstep=True, control_port=None, duration=seconds, log=lambda m: None)
    port = server.bind()
    tgt = ",".join(str(int(c)) for c in sim.scales.to_counts(sim.backend.servo_angles()))
    from tools.lifecycle import child_preexec
    # the client dies with us (parent-death signal) should the bench be killed
    proc = subprocess.Popen([sys.executable, "-c", _CLIENT, str(port), tgt], preexec_fn=child_preexec(os.getpid()))
    try:
        summary = server.serve()
    finally:
        proc.wait(timeout=60)
    return summary["realtime_factor"]


def bench_sitl(args) -> dict:
    PROFILE[0] = getattr(args, "profile", None) or "realistic"
    seconds = float(getattr(args, "seconds", 5.0))
    repeats = max(1, int(getattr(args, "repeats", 2)))
    air = [_air_run(seconds) for _ in range(repeats)]
    contact = [_run("plate", seconds) for _ in range(repeats)]
    best = min(air, key=lambda r: r["ratio"])
    out = {
        "physics_rtf": round(max(r["rtf"] for r in air), 2),
        "physics_contacts_rtf": round(max(r for r, _ in contact), 2),
        "mj_step_us_air": round(min(r["mj_step_us"] for r in air), 2),
        "bridge_step_us": round(best["step_us"], 2),
        "bridge_vs_mj_step": round(best["ratio"], 3),
        "bridge_vs_mj_step_runs": [round(r["ratio"], 3) for r in air],
        # the same ratio in this thread's CPU time (what the process computes, not the time it waited for a
        # core: steadier on a loaded machine; the headline stays the wall-time one)
        "bridge_vs_mj_step_cpu_runs": [round(r["cpu_ratio"], 3) for r in air],
        "bridge_step_us_runs": [round(r["step_us"], 2) for r in air],
        "mj_step_us_air_runs": [round(r["mj_step_us"], 2) for r in air],
        "mj_step_us_contacts": round(min(u for _, u in contact), 2),
        "frame_encode_us": round(_encode_us(), 1),
        "physics_hz": 1000, "rate_hz": 100, "seconds": seconds, "repeats": repeats, "profile": PROFILE[0],
    }
    if not getattr(args, "no_link", False):
        out["lockstep_link_rtf"] = round(max(_link_rtf(min(seconds, 5.0)) for _ in range(repeats)), 2)
    if not getattr(args, "no_hover", False):
        # the whole SITL: bridge and flight stack processes plus the scenario driver, lockstep (tools.bench_hover)
        from tools.bench_hover import hover_rtf
        out.update(hover_rtf(seconds=float(getattr(args, "hover_seconds", 10.0)), repeats=repeats,
                             profile=PROFILE[0], mj_floor=out["mj_step_us_air"]))
    return out
