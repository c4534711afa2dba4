"""SITL flight benchmarks of the onboard runtime (for `dragon bench sitl`; speed is measured, never asserted).

hover_rtf(seconds): the lockstep real-time factor of the hover scenario, both processes (bridge and flight stack)
and the scenario driver included: simulated time / wall time from the first sync marker to the end of the flight
(takeoff, `seconds` of hover, landing; process start and kernel loading excluded, reported as startup_s).

loop_timing(rate_hz, seconds, realtime): the flight stack's tick time at LOOP_RATE_HZ = rate_hz over the same
hover flight: lockstep (thread CPU time per tick, i.e. what the tick would take on this machine without the bridge)
or real time (free-running bridge at that frame rate, the loop on its own absolute deadlines: wall time, overruns
and long loops as they happen).

loop_alone(rate_hz, seconds): the loop on its real-time deadlines with no simulator running beside it (replayed
sensor frames of a hover flight): the onboard computer's view.
"""
from __future__ import annotations

import os
import time


def _hover(seconds: float, seed: int, sets: list[str], realtime: bool = False, profile: str = "realistic") -> dict:
    from tools.sitl.runner import SitlOptions, run_scenario
    return run_scenario(SitlOptions("hover", duration=seconds, seed=seed, sets=sets, realtime=realtime,
                                    profile=profile))


def hover_rtf(seconds: float = 10.0, seed: int = 0, repeats: int = 1, profile: str = "realistic",
              mj_floor: float | None = None) -> dict:
    """Best of `repeats` hover flights (the machine is shared; the best run is the least disturbed one), all
    referenced to the least disturbed measurement of MuJoCo's bare step for the robot in the air in this sitting:
    the lowest of those taken before and after each flight and `mj_floor` (the bench's own air runs).
    hover_vs_bare_physics = wall time / (simulated time at 1 kHz x that step), i.e. how many times the bare
    physics of the same simulated time the whole lockstep SITL costs. A per-flight reference let a flight whose
    two reference steps a neighbour had slowed score low (this VM, one sitting: 3.38 against 4.85-7.66, its
    reference 36 us against 20 us); noise only ever slows a measurement, so the lowest is the honest one."""
    from tools.bench_sitl import mj_step_us_air
    from tools.sitl.runner import physics_hz_for
    best, runs = None, []
    for _ in range(max(1, repeats)):
        load = _load_1min()
        before = mj_step_us_air()
        r = _hover(seconds, seed, [], profile=profile)
        if not r["completed"]:
            raise RuntimeError(f"hover scenario failed: {r['error']}")
        runs.append({"r": r, "mj": min(before, mj_step_us_air()), "load": load})
    mj_ref = min([x["mj"] for x in runs] + ([mj_floor] if mj_floor else []))
    for run in runs:
        bare_s = run["r"]["sim_time_s"] * physics_hz_for(100.0) * mj_ref * 1e-6  # the hover flies at 100 Hz
        run["ratio"] = run["r"]["wall_time_s"] / bare_s
        if best is None or run["ratio"] < best["ratio"]:
            best = run
    r = best["r"]
    return {"hover_rtf": max(x["r"]["realtime_factor"] for x in runs), "hover_rtf_runs": [x["r"]["realtime_factor"] for x in runs],
            "hover_mj_step_us_air": round(mj_ref, 2),   # the reference of every run's ratio
            "hover_mj_step_us_air_runs": [round(x["mj"], 2) for x in runs],   # measured around each flight
            "hover_vs_bare_physics": round(best["ratio"], 3),
            "hover_vs_bare_physics_runs": [round(x["ratio"], 3) for x in runs],
            # the machine's state of each run: 1-min load average before it, wall time per loop period
            "hover_load_1min_runs": [x["load"] for x in runs],
            "hover_lockstep_blocked_waits_runs": [x["r"]["loop"].get("lockstep_blocked_waits") for x in runs],
            "hover_wall_us_per_tick_runs": [round(x["r"]["wall_time_s"] / max(1, x["r"]["loop"]["ticks"]) * 1e6)
                                            for x in runs],
            "hover_sim_s": r["sim_time_s"], "hover_wall_s": r["wall_time_s"], "hover_startup_s": r["startup_s"],
            "hover_tick_us_p50": r["loop"]["tick_us_p50"], "hover_tick_us_p99": r["loop"]["tick_us_p99"]}


def _load_1min() -> float | None:
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return None


def loop_timing(rate_hz: float, seconds: float = 10.0, realtime: bool = False, seed: int = 0) -> dict:
    r = _hover(seconds, seed, [f"LOOP_RATE_HZ={rate_hz:g}"], realtime=realtime)
    loop = r["loop"]
    key = f"loop{int(rate_hz)}_{'rt' if realtime else 'lockstep'}"
    return {f"{key}_ticks": loop["ticks"], f"{key}_overruns": loop["overruns"],
            f"{key}_long_loops": loop["long_loops"], f"{key}_tick_us_p50": loop["tick_us_p50"],
            f"{key}_tick_us_p99": loop["tick_us_p99"], f"{key}_tick_us_max": loop["tick_us_max"],
            f"{key}_flight_ok": r["passed"]}


class _ReplayTransport:
    """Sensor frames recorded from a SITL flight, handed out in order; commands are counted, not sent."""

    def __init__(self, frames, servo):
        self.frames, self.servo = frames, servo
        self.i = 0
        self.commands = 0

    def next_frame(self, timeout: float = 1.0):
        if self.i >= len(self.frames):
            raise TimeoutError("replay exhausted")
        self.i += 1
        return self.frames[self.i - 1]

    def send_command(self, *args) -> None:
        self.commands += 1

    def close(self) -> None:
        pass


def loop_alone(rate_hz: float = 400.0, seconds: float = 10.0, seed: int = 0) -> dict:
    """The onboard loop on its own real-time deadlines with nothing else running: the sensor frames of a hover
    flight at `rate_hz` are recorded first (in-process SITL), then replayed to a fresh vehicle whose loop runs on
    the real-time pacer for `seconds` (wall-clock tick times, overruns, long loops; what the loop does on this
    machine without a simulator competing for its two cores)."""
    from flightstack.link.modes import FlightMode
    from flightstack.parameters import ParameterRegistry
    from flightstack.runtime.loop import RealtimePacer, reduce_timer_slack, run_loop
    from flightstack.runtime.vehicle import Vehicle, VehicleConfig
    from params.robot_description import load_description
    from sim_bridge.model import ModelOptions
    from sim_bridge.simulator import SimConfig
    from tools.sitl.inprocess import InProcessSitl
    from tools.sitl.runner import physics_hz_for

    desc = load_description()
    reg = ParameterRegistry()
    reg.set("LOOP_RATE_HZ", rate_hz)
    sim_cfg = SimConfig(rate_hz=rate_hz, model=ModelOptions(physics_hz=physics_hz_for(rate_hz)))
    s = InProcessSitl(desc, reg, sim_config=sim_cfg, seed=seed)
    c = s.vehicle.commander
    try:
        s.run_for(0.5)
        c.arm(False)
        s.run_for(0.1)
        c.takeoff(1.0)
        s.run_for(20.0, until=lambda: c.mode == FlightMode.HOVER)
        frames = []
        n = int(round(seconds * rate_hz)) + 1
        for _ in range(n):
            s.step()
            frames.append(s.frame)
    finally:
        s.close()
    transport = _ReplayTransport(frames, s.transport.servo)
    v = Vehicle(desc, reg, transport, VehicleConfig(gcs_urls=["udpin:127.0.0.1:0"]))
    v.warm_up()
    v.loop_clock0 = frames[0].t
    reduce_timer_slack()

    def poll():
        try:
            return [transport.next_frame()]
        except TimeoutError:
            v.stop()
            return []

    pacer = RealtimePacer(1.0 / rate_hz, poll, lambda fr: fr[-1].t if fr else v._now,
                          spin_ns=int(reg.get("LOOP_SPIN_US")) * 1000)
    run_loop(pacer, v.tick, v.between, v.stats, v.running)
    v.close()
    st = v.stats.summary()
    key = f"loop{int(rate_hz)}_alone"
    return {f"{key}_ticks": st["ticks"], f"{key}_overruns": st["overruns"], f"{key}_long_loops": st["long_loops"],
            f"{key}_tick_us_p50": st["tick_us_p50"], f"{key}_tick_us_p99": st["tick_us_p99"],
            f"{key}_tick_us_max": st["tick_us_max"], f"{key}_skipped": pacer.skipped_total}


def machine_stalls(seconds: float = 10.0, threshold_s: float = 0.0025) -> dict:
    """The machine's own noise floor: a busy loop that only reads the clock for `seconds`, counting the gaps
    longer than `threshold_s` (the 400 Hz period by default), i.e. times the thread was not running at all. A
    loop at that period cannot have fewer overruns than this, whatever it does."""
    clock = time.perf_counter
    end = clock() + seconds
    last = clock()
    stalls, worst = 0, 0.0
    while last < end:
        now = clock()
        gap = now - last
        if gap > threshold_s:
            stalls += 1
        worst = max(worst, gap)
        last = now
    return {"machine_stalls": stalls, "machine_stall_threshold_us": round(threshold_s * 1e6),
            "machine_stall_seconds": seconds, "machine_stall_max_us": round(worst * 1e6, 1)}


def bench_loops(seconds: float = 10.0, rates=(100.0, 400.0)) -> dict:
    """The tick times and overruns at each rate in lockstep and in real time against the bridge, the loop alone
    in real time, and the machine's stall floor over the same time."""
    out = {}
    for rate in rates:
        for rt in (False, True):
            out.update(loop_timing(rate, seconds, rt))
        out.update(loop_alone(rate, seconds))
    out.update(machine_stalls(seconds, 1.0 / max(rates)))
    return out


def bench_runtime(seconds: float = 10.0) -> dict:
    """Everything above: hover_rtf and bench_loops at 100 and 400 Hz."""
    out = hover_rtf(seconds)
    out.update(bench_loops(seconds))
    return out


def bench_loop_command(args) -> dict:
    """`dragon bench loop`."""
    rates = tuple(float(r) for r in args.rates.split(","))
    return bench_loops(args.seconds, rates)


if __name__ == "__main__":
    import json
    import sys
    print(json.dumps(bench_runtime(float(sys.argv[1]) if len(sys.argv) > 1 else 10.0), indent=2))
