"""The fixed-rate loop: what starts a tick and what clock it runs on.

One code path, two pacers:

- `LockstepPacer` (SITL, lockstep bridge): a tick starts when the bridge's sensor frame arrives; the loop clock is
  the frame's simulation time. The bridge waits for our actuator command before it steps, so the loop runs as fast
  as both processes can go and wall-clock jitter does not exist for the controller.
- `RealtimePacer` (free-running bridge, hardware): ticks at absolute deadlines `t0 + k T` on the monotonic clock.
  It sleeps until `spin_ns` before the deadline and busy-waits the rest (the sleep-only lateness of ~100 us on
  this kind of VM is Linux timer slack plus wake-up latency; the spin tail removes it, reference mavlink.md 6.3).
  The vehicle passes LOOP_SPIN_US, by default longer than any period: the loop then never sleeps, because an
  idling vCPU of this VM wakes with cold caches and its ticks take ~3x longer (400 Hz alone: tick p50 480 us and
  5-10 overruns in 10 s sleeping, 160 us and 0-2 busy-waiting). When a
  tick overran so far that deadlines were missed, the missed slots are skipped (counted, never bursted through).
  Then the sensor source is polled without blocking for everything that arrived.

Either way the loop calls `tick(frames, now)` and `between(now)` of the vehicle and records the tick's busy time;
see `run_loop`. Busy time is wall time in real time. In lockstep it is the loop thread's CPU time: the bridge, our
lockstep partner, runs exactly while we wait and, woken by our actuator command, may preempt the end of our tick
on the same core; that time is the bridge's work, not the tick's (on the robot there is no bridge).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import time
from typing import Callable, Protocol

SPIN_NS = 300_000              # busy-wait tail before each real-time deadline
PR_SET_TIMERSLACK = 29
MCL_CURRENT, MCL_FUTURE = 1, 2


class Pacer(Protocol):
    lockstep: bool

    def wait(self) -> tuple[list, float, int, int]:
        """Block until the next tick is due; (frames, loop-clock now s, interval ns since the previous tick on
        the loop clock, deadlines skipped)."""


def reduce_timer_slack() -> bool:
    """prctl(PR_SET_TIMERSLACK, 1 ns) for this thread (best effort; SCHED_FIFO threads have none anyway)."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(PR_SET_TIMERSLACK, 1, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def set_realtime_priority(priority: int) -> str:
    """SCHED_FIFO at `priority` and mlockall (ArduPilot's Linux HAL runs its main loop at FIFO 12), best effort:
    returns what was done or why not (needs root, CAP_SYS_NICE or RLIMIT_RTPRIO)."""
    done = []
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
        done.append(f"SCHED_FIFO {priority}")
    except (OSError, AttributeError) as e:
        done.append(f"no SCHED_FIFO ({e})")
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        done.append("memory locked" if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0 else "no mlockall")
    except (OSError, AttributeError):
        done.append("no mlockall")
    return ", ".join(done)


LOCKSTEP_SPIN_S = 0.003      # lockstep: poll this long for the bridge's frame (it comes within ~0.5 ms) before blocking


def lockstep_spin_s() -> float:
    """How long the lockstep loop polls for the next frame before it blocks: LOCKSTEP_SPIN_S with a CPU to spare
    for the bridge, else 0. Blocking lets this vCPU halt, and on this kind of VM a halted vCPU comes back with
    cold caches: ~40 % more work per frame, measured in-process with a 0.5 ms sleep against a 0.5 ms spin. The
    SITL transport polls only while no other task wants the CPUs (params/lockstep_spin.py)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cpus = os.cpu_count() or 1
    return LOCKSTEP_SPIN_S if cpus >= 2 else 0.0


class LockstepPacer:
    """Ticks on the bridge's frames. `first` is the frame that was read while connecting (ticked first)."""

    lockstep = True

    def __init__(self, next_frame: Callable[[], object], first=None):
        self._next_frame = next_frame
        self._pending = first
        self._last_t: float | None = None

    def wait(self):
        frame = self._pending if self._pending is not None else self._next_frame()
        self._pending = None
        interval = 0 if self._last_t is None else int(round((frame.t - self._last_t) * 1e9))
        self._last_t = frame.t
        return [frame], frame.t, interval, 0


class RealtimePacer:
    """Absolute deadlines every `period_s` on `clock` (ns); `poll()` returns the frames that arrived (maybe none)
    and `now_of(frames)` the loop time to use (the sensor clock of the newest data)."""

    lockstep = False

    def __init__(self, period_s: float, poll: Callable[[], list], now_of: Callable[[list], float],
                 clock: Callable[[], int] = time.perf_counter_ns, sleep: Callable[[float], None] = time.sleep,
                 spin_ns: int = SPIN_NS):
        self.period_ns = int(round(period_s * 1e9))
        self._poll, self._now_of = poll, now_of
        self._clock, self._sleep, self._spin = clock, sleep, spin_ns
        self._next: int | None = None
        self._last_start: int | None = None
        self.skipped_total = 0

    def wait_deadline(self) -> tuple[int, int]:
        """Sleep/spin to the next deadline; (interval ns since the previous tick start, deadlines skipped)."""
        clock = self._clock
        now = clock()
        if self._next is None:
            self._next = now
        remaining = self._next - now
        if remaining > self._spin:
            self._sleep((remaining - self._spin) * 1e-9)
        while clock() < self._next:
            pass
        start = clock()
        skipped = 0
        late = start - self._next
        if late >= self.period_ns:          # missed whole slots: resynchronise instead of bursting
            skipped = late // self.period_ns
            self._next += skipped * self.period_ns
            self.skipped_total += skipped
        self._next += self.period_ns
        interval = 0 if self._last_start is None else start - self._last_start
        self._last_start = start
        return interval, skipped

    def wait(self):
        interval, skipped = self.wait_deadline()
        frames = self._poll()
        return frames, self._now_of(frames), interval, skipped


def busy_clock(pacer) -> Callable[[], int]:
    """The clock (ns) that measures a tick's busy time with this pacer (see the module docstring)."""
    return time.thread_time_ns if pacer.lockstep else time.perf_counter_ns


def run_loop(pacer, tick: Callable[[list, float], None], between: Callable[[float], None], stats,
             running: Callable[[], bool], idle: Callable[[float], None] | None = None,
             clock: Callable[[], int] | None = None) -> None:
    """The loop: wait for the tick, run it, service everything else, record the busy time in `stats`.

    `tick(frames, now)` is the control tick (no IO but the actuator command, no allocation to speak of, no
    logging); `between(now)` services the GCS link, the statistics window and anything slow; `idle(now)`, if
    given, runs after the tick's busy time is recorded (waits that are not loop work, like the SITL scenario
    driver's sync). The garbage collector is frozen for the long-lived objects built before the loop, so a
    collection only scans what the loop itself allocated."""
    clock = clock or busy_clock(pacer)
    gc.collect()
    gc.freeze()
    while running():
        frames, now, interval, skipped = pacer.wait()
        t0 = clock()
        tick(frames, now)
        between(now)
        stats.record(interval, clock() - t0, skipped)
        if idle is not None:
            idle(now)
