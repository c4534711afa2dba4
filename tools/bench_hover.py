"""SITL flight benchmarks of the onboard runtime (for `dragon bench sitl`; speed is measured, never asserted).

hover_rtf(seconds): the lockstep real-time factor of the hover scenario, both processes (bridge and flight stack)
and the scenario driver included: simulated time / wall time from the first sync marker to the end of the flight
(takeoff, `seconds` of hover, landing; process start and kernel loading excluded, reported as startup_s).

loop_timing(rate_hz, seconds, realtime): the flight stack's tick time at LOOP_RATE_HZ = rate_hz over the same
hover flight: lockstep (thread CPU time per tick, i.e. what the tick would take on this machine without the bridge)
or real time (free-running bridge at that frame rate, the loop on its own absolute deadlines: wall time, overruns
and long loops as they happen).
"""
from __future__ import annotations


def _hover(seconds: float, seed: int, sets: list[str], realtime: bool = False) -> dict:
    from tools.sitl.runner import SitlOptions, run_scenario
    return run_scenario(SitlOptions("hover", duration=seconds, seed=seed, sets=sets, realtime=realtime))


def hover_rtf(seconds: float = 10.0, seed: int = 0, repeats: int = 1) -> dict:
    """Best of `repeats` hover flights (the machine is shared; the best run is the least disturbed one)."""
    best = None
    for _ in range(max(1, repeats)):
        r = _hover(seconds, seed, [])
        if not r["completed"]:
            raise RuntimeError(f"hover scenario failed: {r['error']}")
        if best is None or r["realtime_factor"] > best["realtime_factor"]:
            best = r
    return {"hover_rtf": best["realtime_factor"], "hover_sim_s": best["sim_time_s"],
            "hover_wall_s": best["wall_time_s"], "hover_startup_s": best["startup_s"],
            "hover_tick_us_p50": best["loop"]["tick_us_p50"], "hover_tick_us_p99": best["loop"]["tick_us_p99"]}


def loop_timing(rate_hz: float, seconds: float = 10.0, realtime: bool = False, seed: int = 0) -> dict:
    r = _hover(seconds, seed, [f"LOOP_RATE_HZ={rate_hz:g}"], realtime=realtime)
    loop = r["loop"]
    key = f"loop{int(rate_hz)}_{'rt' if realtime else 'lockstep'}"
    return {f"{key}_ticks": loop["ticks"], f"{key}_overruns": loop["overruns"],
            f"{key}_long_loops": loop["long_loops"], f"{key}_tick_us_p50": loop["tick_us_p50"],
            f"{key}_tick_us_p99": loop["tick_us_p99"], f"{key}_tick_us_max": loop["tick_us_max"],
            f"{key}_flight_ok": r["passed"]}


def bench_runtime(seconds: float = 10.0) -> dict:
    """Everything above: hover_rtf, and the tick times at 100 and 400 Hz, lockstep and real time."""
    out = hover_rtf(seconds)
    for rate in (100.0, 400.0):
        for rt in (False, True):
            out.update(loop_timing(rate, seconds, rt))
    return out


if __name__ == "__main__":
    import json
    import sys
    print(json.dumps(bench_runtime(float(sys.argv[1]) if len(sys.argv) > 1 else 10.0), indent=2))
