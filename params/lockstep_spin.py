"""How long a lockstep partner (the bridge waiting for the flight stack's command, the flight stack waiting for the
bridge's frame) polls before it blocks: only while the CPUs are not wanted by anyone else (issue 11 item 4).

A poll hands over in microseconds and keeps the vCPU from halting (a halted vCPU of this kind of VM comes back
with cold caches), but only while each of the two partners has a CPU to itself. With a third CPU-bound task on
the machine (another flight, a test run) a poll is what the scheduler preempts: a 10 s hover took 7.5 ms of wall
time per 10 ms tick with the bridge polling 10 ms and the flight stack 3 ms, against 1.0-1.8 ms with both
blocking (load 3.3-5.7 on 2 CPUs, the same sitting; the hand-over from the sending to the waiting process was
3.3 ms at the median: a scheduler slice). So the poll is given up while the machine is contended: the number of
runnable tasks the kernel reports (/proc/loadavg, 4th field: running now, the reader itself included) is sampled
every `every` waits (7: not a divisor of the scenario driver's 10-tick sync cadence, which would otherwise be
sampled at the same phase every time), and its running mean above the CPU count means someone else wants a CPU.
"""
from __future__ import annotations

import os

LOADAVG = "/proc/loadavg"
SLACK = 0.75      # runnable tasks above the CPU count tolerated in the mean (kernel threads, the driver waking)


def cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def runnable_tasks(path: str = LOADAVG) -> int | None:
    """Tasks runnable on the machine now (the caller included), or None where the kernel does not say."""
    try:
        with open(path, "rb") as f:
            fields = f.read().split()
        return int(fields[3].split(b"/")[0])
    except (OSError, IndexError, ValueError):
        return None


class LockstepSpin:
    """`spin_s()`: the poll time for the next wait, `spin_s` while the CPUs are free, else 0 (block at once).

    Both partners poll when uncontended, so `cpus` runnable tasks (the two of them on two CPUs) is free; a mean
    above `cpus + SLACK` blocks. The mean is exponential over the samples (weight `alpha`, the last ~5), so one
    busy moment (a kernel thread, the scenario driver waking at a sync marker) does not flip it. Even a nice-10
    CPU hog counts: with one beside a hover, polling took 14-70x the bare physics, blocking 5.9-9.5x. Without
    /proc/loadavg the poll is kept as configured."""

    def __init__(self, spin_s: float, cpus: int | None = None, every: int = 7, alpha: float = 0.2,
                 sample=runnable_tasks):
        self.spin = float(spin_s)
        self.cpus = cpu_count() if cpus is None else int(cpus)
        self.every, self.alpha, self._sample = max(1, int(every)), float(alpha), sample
        self.mean: float | None = None
        self._countdown = 0
        self._current = self.spin if self.cpus >= 2 else 0.0
        self.contended_waits = 0     # waits that blocked at once because the machine was contended

    def spin_s(self) -> float:
        if self.spin <= 0.0 or self.cpus < 2:
            return 0.0
        self._countdown -= 1
        if self._countdown <= 0:
            self._countdown = self.every
            n = self._sample()
            if n is not None:
                self.mean = float(n) if self.mean is None else self.mean + self.alpha * (n - self.mean)
                self._current = self.spin if self.mean <= self.cpus + SLACK else 0.0
        if self._current == 0.0:
            self.contended_waits += 1
        return self._current
