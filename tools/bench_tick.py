"""`dragon bench tick`: where the flight stack's 100 Hz tick spends its time (issue 11 item 4).

One in-process lockstep hover (tools.sitl.inprocess: the bridge's Simulator with the bench's profile and the
Vehicle on loopback TCP, one thread) takes off, settles for a second, then times `--ticks` ticks: the whole
Vehicle.tick, Vehicle.between, and each stage of the tick (wall time per call, p50 and mean in us, the stage's
share of the tick's p50). Stages nest: failsafes.check runs inside commander.update. As in `dragon sitl`, the
vehicle accumulates a scenario driver's sync window while timed (its per-tick instrumentation, stage
vehicle.sync_window: the control and truth errors, roll rates and gyro samples, is flight-process work of every
SITL hover; no marker is sent; before it was named vehicle.truth_errors and held the truth part only). Outside the tick:
`next_frame` (hal.next_frame: the frame's framing and decoding, the bytes already there, no wait) and
`between`; `period_us_p50` is the three p50s summed, the flight process's work per period but for the
lockstep hand-off itself; `frame_to_command_us_p50` is next_frame's start to the end of hal.write (the command
out), the flight process's part of the lockstep's critical path (the rest of the tick and `between` overlap the
bridge's step in a two-process hover). In-process the simulator's
step runs between two ticks (cold caches), so stages cost more here than alone in a loop; on a shared machine
compare runs of the same session only (the `uptime` load is recorded)."""
from __future__ import annotations

import os
import time

import numpy as np

# (object path on the vehicle, method, stage name), in the order the tick runs them
STAGES = (("estimator", "step", "estimator.step"), ("controller", "update_model", "controller.update_model"),
          ("controller", "cog_state", "controller.cog_state"), ("", "_observe_thrust", "vehicle.observe_thrust"),
          ("commander", "update", "commander.update"), ("failsafes", "check", "failsafes.check"),
          ("grasp", "step", "grasp.step"), ("controller", "step", "controller.step"),
          ("grasp", "observe", "grasp.observe"), ("hal", "write", "hal.write"),
          ("", "_sync_window", "vehicle.sync_window"))


def _timed(samples: list, f):
    clock = time.perf_counter

    def wrapper(*a, **k):
        t0 = clock()
        r = f(*a, **k)
        samples.append(clock() - t0)
        return r
    return wrapper


def _time_frame_to_command(transport, hal, samples: list) -> None:
    """Wall time from the start of next_frame to the end of the tick's hal.write (the command is out): the flight
    process's share of the lockstep's critical path; what runs after it overlaps the bridge's step."""
    clock = time.perf_counter
    start = [None]
    next_frame, write = transport.next_frame, hal.write

    def frame(*a, **k):
        start[0] = clock()
        return next_frame(*a, **k)

    def command(*a, **k):
        r = write(*a, **k)
        if start[0] is not None:
            samples.append(clock() - start[0])
            start[0] = None
        return r
    transport.next_frame, hal.write = frame, command


def tick_breakdown(ticks: int = 1000, seed: int = 0, profile: str = "realistic") -> dict:
    from flightstack.link.modes import FlightMode
    from flightstack.link.transport import open_transport
    from flightstack.parameters import ParameterRegistry
    from flightstack.runtime.sync import SyncPoint, SyncTransport
    from params.robot_description import load_description
    from tools import bench_sitl
    from tools.sitl.inprocess import InProcessSitl
    if ticks < 100:
        raise ValueError(f"bench tick: --ticks {ticks}; allowed: >= 100")
    bench_sitl.PROFILE[0] = profile
    desc, reg = load_description(), ParameterRegistry()
    s = InProcessSitl(desc, reg, sim_config=bench_sitl._config(rate_hz=float(reg.get("LOOP_RATE_HZ"))), seed=seed)
    sync_transport = None
    try:
        v, c = s.vehicle, s.vehicle.commander
        s.run_for(0.5)
        c.arm(False)
        s.run_for(0.1)
        c.takeoff(1.0)
        if not s.run_for(20.0, until=lambda: c.mode == FlightMode.HOVER):
            raise RuntimeError("bench tick: the hover was not reached within 20 s")
        s.run_for(1.0)
        # the scenario driver's window (never flushed: idle() does not run in process)
        sync_transport = SyncTransport(open_transport("udpout:127.0.0.1:9"))
        v.sync = SyncPoint(sync_transport, 0.1)
        samples: dict[str, list] = {}
        for path, method, name in STAGES + (("", "tick", "TICK"), ("", "between", "between")):
            obj = getattr(v, path) if path else v
            samples[name] = []
            setattr(obj, method, _timed(samples[name], getattr(obj, method)))
        samples["next_frame"] = []
        s.transport.next_frame = _timed(samples["next_frame"], s.transport.next_frame)
        samples["frame_to_command"] = []
        _time_frame_to_command(s.transport, v.hal, samples["frame_to_command"])
        load = os.getloadavg()[0]
        s.run_for(ticks / float(reg.get("LOOP_RATE_HZ")))
    finally:
        s.close()
        if sync_transport is not None:
            sync_transport.inner.close()
    tick_p50 = float(np.median(samples["TICK"])) * 1e6
    between_p50 = float(np.median(samples["between"])) * 1e6
    frame_p50 = float(np.median(samples["next_frame"])) * 1e6
    f2c = float(np.median(samples["frame_to_command"])) * 1e6
    out = {"tick_us_p50": round(tick_p50, 1), "frame_to_command_us_p50": round(f2c, 1), "tick_us_mean": round(float(np.mean(samples["TICK"])) * 1e6, 1),
           "between_us_p50": round(between_p50, 1), "next_frame_us_p50": round(frame_p50, 1),
           "period_us_p50": round(tick_p50 + between_p50 + frame_p50, 1), "ticks": len(samples["TICK"]),
           "profile": profile, "load_1min": round(load, 2)}
    for _, _, name in STAGES:
        x = samples[name]
        if x:
            p50 = float(np.median(x)) * 1e6
            out[f"{name}_us_p50"] = round(p50, 1)
            out[f"{name}_share"] = round(p50 / tick_p50, 3)
    return out


def bench_tick(args) -> dict:
    return tick_breakdown(int(args.ticks), int(args.seed), args.profile)
