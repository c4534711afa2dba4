"""A watchdog for the HIL simulator's frame loop: when a frame is overdue, say where the process was.

The loop calls `beat()` after every frame. A daemon thread wakes every `period_s`; when the last beat is older
than `threshold_s` it records, once per stall, the Python stack of every thread (sys._current_frames) and each
thread's CPU time since the last beat (per-thread CPU clocks), and when the stall ends, its length and how late the
watchdog itself woke. A stall the watchdog slept through too (it is as late as the loop) is the whole process
stopped: not scheduled, or the GIL held in C code; one where the loop thread burned CPU is the frame's own work;
one where some other thread burned it is that thread.
"""
from __future__ import annotations

import resource
import sys
import threading
import time
import traceback


def _cpu_clock(ident: int) -> int | None:
    try:
        return time.pthread_getcpuclockid(ident)
    except (OSError, AttributeError):
        return None


class StallWatch:
    def __init__(self, threshold_s: float = 0.05, period_s: float = 0.01, keep: int = 8):
        self.threshold_s, self.period_s, self.keep = float(threshold_s), float(period_s), int(keep)
        self.stalls: list[dict] = []
        self.count = 0
        self._last_beat = time.perf_counter()
        self._beat_cpu: dict[int, float] = {}
        self._clocks: dict[int, int] = {}
        self._open: dict | None = None
        self._max_watch_late_s = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _thread_cpu(self) -> dict[int, float]:
        out = {}
        for t in threading.enumerate():
            if t.ident is None or t is self._thread:
                continue
            clk = self._clocks.get(t.ident)
            if clk is None:
                clk = self._clocks[t.ident] = _cpu_clock(t.ident)
            if clk is not None:
                try:
                    out[t.ident] = time.clock_gettime(clk)
                except OSError:
                    pass
        return out

    def start(self) -> None:
        self._beat_cpu = self._thread_cpu()
        self._last_beat = time.perf_counter()
        self._thread = threading.Thread(target=self._run, name="hil-stall-watch", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(1.0)

    def beat(self) -> None:
        """The loop finished a frame (cheap: the clocks of a few threads).

        The new beat time is stored before the open stall is closed: the watchdog may wake while this method
        reads the clocks (threading.enumerate waits on a lock, so another thread can run), and seeing no stall
        open with the old beat time it recorded a second, spurious stall whose stack was this bookkeeping."""
        now = time.perf_counter()
        rec, last = self._open, self._last_beat
        self._last_beat = now
        if rec is not None:
            rec["length_s"] = round(now - last, 4)
            rec["cpu_during_s"] = {name: round(v, 4) for name, v in self._cpu_since(self._beat_cpu).items()}
            ru = resource.getrusage(resource.RUSAGE_SELF)
            rec["involuntary_switches"] = ru.ru_nivcsw - rec.pop("_nivcsw")
            self._open = None
        self._beat_cpu = self._thread_cpu()

    def _cpu_since(self, base: dict[int, float]) -> dict[str, float]:
        names = {t.ident: t.name for t in threading.enumerate()}
        now = self._thread_cpu()
        return {names.get(i, str(i)): now[i] - base.get(i, 0.0) for i in now}

    def _run(self) -> None:
        expect = time.perf_counter() + self.period_s
        while not self._stop.wait(self.period_s):
            now = time.perf_counter()
            self._max_watch_late_s = max(self._max_watch_late_s, now - expect)
            self._check(now, now - expect)
            expect = now + self.period_s

    def _check(self, now: float, watch_late: float = 0.0) -> None:
        """One wake of the watchdog: open a stall record when the last beat is older than the threshold and no
        stall is open."""
        overdue = now - self._last_beat
        if overdue < self.threshold_s or self._open is not None:
            return
        self.count += 1
        names = {t.ident: t.name for t in threading.enumerate()}
        stacks = {names.get(i, str(i)): "".join(traceback.format_stack(f, limit=6))
                  for i, f in sys._current_frames().items() if i != threading.get_ident()}
        rec = {"at_overdue_s": round(overdue, 4), "watch_late_s": round(watch_late, 4),
               "cpu_so_far_s": {n: round(v, 4) for n, v in self._cpu_since(self._beat_cpu).items()},
               "stacks": stacks, "_nivcsw": resource.getrusage(resource.RUSAGE_SELF).ru_nivcsw}
        if len(self.stalls) < self.keep:
            self.stalls.append(rec)
        self._open = rec

    def summary(self) -> dict:
        return {"stalls": self.count, "max_watch_late_s": round(self._max_watch_late_s, 4),
                "threshold_s": self.threshold_s,
                "first": [{k: v for k, v in r.items() if not k.startswith("_")} for r in self.stalls]}
