"""Loop statistics in the manner of ArduPilot's PM message (reference mavlink.md section 6.2/6.3).

Per tick the loop records two numbers: the interval since the previous tick started, on the loop's clock (wall
clock in real time, simulation clock in lockstep SITL), and the tick's busy time on the wall clock (everything the
loop does for the tick: sensor decode, estimation, control, actuator output and GCS service; not the wait for the
next deadline or frame). From them, per window (1 s of loop time):

- ticks: ticks in the window;
- long loops: intervals longer than 1.2 x the period (ArduPilot's NLon: a late wake-up, skipped frames);
- overruns: ticks whose busy time exceeded the period, or after which the real-time loop had to skip deadlines
  (in lockstep SITL this says "this tick would not have fitted in real time");
- tick time p50 / p99 / max (us) and the load (busy time / loop time).

`record` is the only per-tick call: a few integer operations on preallocated arrays, no allocation, no IO. The
window is closed by `roll`, called between ticks; it sorts the window's samples in a preallocated buffer. Whole-run
percentiles come from a 1-us histogram (exact to 1 us up to HIST_MAX_US), so no sample list grows with the flight.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LONG_LOOP_FACTOR = 1.2
HIST_MAX_US = 50_000            # tick times above 50 ms share the last histogram bin


@dataclass(frozen=True)
class WindowStats:
    """One closed window (what DRAGON_LOOP_STATUS carries)."""
    t_end: float          # loop clock at the close, s
    ticks: int
    long_loops: int
    overruns: int
    tick_us_p50: float
    tick_us_p99: float
    tick_us_max: float
    load: float           # busy time / loop time of the window, 0..1 (can exceed 1 when overrunning)


class LoopStats:
    """Statistics of a fixed-rate loop at `rate_hz`; `window_s` of loop time per window."""

    def __init__(self, rate_hz: float, window_s: float = 1.0):
        if not (rate_hz > 0 and window_s > 0):
            raise ValueError(f"LoopStats: rate_hz {rate_hz!r} and window_s {window_s!r} must be positive")
        self.rate_hz = float(rate_hz)
        self.period_ns = int(round(1e9 / rate_hz))
        self.long_ns = int(round(LONG_LOOP_FACTOR * self.period_ns))
        self.window_s = float(window_s)
        cap = int(np.ceil(rate_hz * window_s * 2)) + 16   # room for a window that runs long before roll()
        self._busy = np.zeros(cap, dtype=np.int64)
        self._sorted = np.zeros(cap, dtype=np.int64)
        self._hist = np.zeros(HIST_MAX_US + 1, dtype=np.int64)
        self.ticks_total = 0
        self.overruns_total = 0
        self.long_loops_total = 0
        self.busy_max_ns = 0
        self.last: WindowStats | None = None
        self._t_window0: float | None = None
        self._reset_window()

    def _reset_window(self) -> None:
        self._n = 0
        self._long = 0
        self._over = 0
        self._busy_sum = 0
        self._interval_sum = 0

    # ------------------------------------------------------------------ per tick (hot path)
    def record(self, interval_ns: int, busy_ns: int, skipped: int = 0) -> None:
        """One tick: `interval_ns` since the previous tick started (0 for the first), `busy_ns` of work, and the
        number of deadlines the real-time loop skipped after it (0 in lockstep)."""
        n = self._n
        if n < self._busy.shape[0]:
            self._busy[n] = busy_ns
            self._n = n + 1
        us = busy_ns // 1000
        self._hist[us if us < HIST_MAX_US else HIST_MAX_US] += 1
        self._busy_sum += busy_ns
        self._interval_sum += interval_ns
        if interval_ns > self.long_ns:
            self._long += 1
            self.long_loops_total += 1
        if busy_ns > self.period_ns or skipped > 0:
            self._over += 1
            self.overruns_total += 1
        if busy_ns > self.busy_max_ns:
            self.busy_max_ns = busy_ns
        self.ticks_total += 1

    # ------------------------------------------------------------------ between ticks
    def roll(self, now_s: float) -> WindowStats | None:
        """Close the window if `window_s` of loop time has passed since it opened; returns the closed window."""
        if self._t_window0 is None:
            self._t_window0 = now_s
            return None
        if now_s - self._t_window0 < self.window_s - 1e-9 or self._n == 0:
            return None
        n = self._n
        s = self._sorted[:n]
        s[:] = self._busy[:n]
        s.sort()
        loop_ns = self._interval_sum if self._interval_sum > 0 else n * self.period_ns
        self.last = WindowStats(now_s, n, self._long, self._over, s[(n - 1) // 2] / 1e3,
                                s[min(n - 1, int(np.ceil(0.99 * n)) - 1)] / 1e3, s[n - 1] / 1e3,
                                self._busy_sum / loop_ns)
        self._t_window0 = now_s
        self._reset_window()
        return self.last

    # ------------------------------------------------------------------ whole run
    def percentile_us(self, p: float) -> float:
        """Tick-time percentile over the whole run (1 us resolution), 0 before any tick."""
        total = int(self._hist.sum())
        if total == 0:
            return 0.0
        rank = max(1, int(np.ceil(p / 100.0 * total)))
        return float(np.searchsorted(np.cumsum(self._hist), rank))

    def summary(self) -> dict:
        """The report's `loop` object: ticks, overruns, long loops and tick-time percentiles of the whole run."""
        return {"rate_hz": self.rate_hz, "ticks": self.ticks_total, "overruns": self.overruns_total,
                "long_loops": self.long_loops_total, "tick_us_p50": self.percentile_us(50),
                "tick_us_p99": self.percentile_us(99), "tick_us_max": round(self.busy_max_ns / 1e3, 1)}
