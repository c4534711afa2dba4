"""Fixed-rate loop: PM-style statistics (windows, long loops, overruns, percentiles) and the two pacers (absolute
real-time deadlines with a spin tail and slot skipping on a fake clock; lockstep on frames)."""
import tracemalloc

import numpy as np
import pytest

from flightstack.runtime.loop import LockstepPacer, RealtimePacer, busy_clock, run_loop
from flightstack.runtime.stats import LoopStats


def test_window_counts_long_loops_overruns_and_percentiles():
    st = LoopStats(100.0)                      # period 10 ms, long loop > 12 ms
    st.roll(0.0)                               # opens the first window
    busy = [1000 + 10 * k for k in range(100)]  # us
    for k, b in enumerate(busy):
        interval = 13_000_000 if k in (5, 50) else 10_000_000
        st.record(interval, b * 1000, skipped=1 if k == 70 else 0)
    assert st.roll(0.5) is None                 # not a whole window yet
    w = st.roll(1.0)
    assert (w.ticks, w.long_loops, w.overruns) == (100, 2, 1)
    s = np.sort(busy)
    assert w.tick_us_p50 == s[49] and w.tick_us_p99 == s[98] and w.tick_us_max == s[-1]
    assert w.load == pytest.approx(sum(busy) * 1e3 / (98 * 10e6 + 2 * 13e6))
    # a tick longer than the period is an overrun; the next window starts from zero
    st.record(10_000_000, 11_000_000)
    st.record(10_000_000, 2_000_000)
    w2 = st.roll(2.0)
    assert (w2.ticks, w2.long_loops, w2.overruns) == (2, 0, 1)
    assert (st.ticks_total, st.overruns_total, st.long_loops_total) == (102, 2, 2)


def test_whole_run_percentiles_from_the_histogram():
    st = LoopStats(400.0)
    rng = np.random.default_rng(1)
    us = rng.integers(100, 900, 5000)
    for u in us:
        st.record(2_500_000, int(u) * 1000 + 400)   # sub-us part truncated into the 1-us bin
    s = np.sort(us)
    assert st.percentile_us(50) == s[int(np.ceil(0.5 * len(s))) - 1]
    assert st.percentile_us(99) == s[int(np.ceil(0.99 * len(s))) - 1]
    summary = st.summary()
    assert summary["ticks"] == 5000 and summary["overruns"] == 0 and summary["rate_hz"] == 400.0
    assert summary["tick_us_max"] == pytest.approx(s[-1] + 0.4)


def test_record_does_not_grow_memory():
    st = LoopStats(100.0)
    st.roll(0.0)
    for _ in range(200):
        st.record(10_000_000, 500_000)
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for _ in range(5000):
        st.record(10_000_000, 500_000)
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = sum(d.size_diff for d in after.compare_to(before, "filename") if d.size_diff > 0)
    assert grown < 2048, f"LoopStats.record grew memory by {grown} bytes over 5000 ticks"


class FakeClock:
    """perf_counter_ns / sleep pair: sleeping advances time by what was asked plus a wake-up latency, spinning
    advances it by 1 us per reading."""

    def __init__(self, latency_ns=80_000):
        self.t = 1_000_000_000
        self.latency = latency_ns
        self.sleeps = []

    def clock(self):
        self.t += 1_000
        return self.t

    def sleep(self, s):
        self.sleeps.append(s)
        self.t += int(s * 1e9) + self.latency


def test_realtime_pacer_hits_absolute_deadlines_with_a_spin_tail():
    fc = FakeClock()
    p = RealtimePacer(0.0025, poll=lambda: [], now_of=lambda f: 0.0, clock=fc.clock, sleep=fc.sleep,
                      spin_ns=300_000)
    p.wait_deadline()
    t0 = p._next - p.period_ns
    starts = []
    for k in range(1, 200):
        fc.t += 700_000                          # the tick's work
        interval, skipped = p.wait_deadline()
        starts.append(fc.t)
        assert skipped == 0
        assert 0 <= fc.t - (t0 + k * p.period_ns) <= 3_000   # on the deadline, within the spin resolution
    # it slept until the spin tail (not to the deadline), so the wake-up latency (< tail) costs nothing
    assert all(abs(s - (2.5e-3 - 0.7e-3 - 0.3e-3)) < 5e-6 for s in fc.sleeps[1:])
    assert np.all(np.abs(np.diff(starts) - p.period_ns) <= 3_000)   # no accumulated drift


def test_realtime_pacer_skips_missed_slots_instead_of_bursting():
    fc = FakeClock()
    p = RealtimePacer(0.0025, poll=lambda: [], now_of=lambda f: 0.0, clock=fc.clock, sleep=fc.sleep)
    p.wait_deadline()
    t0 = p._next - p.period_ns
    fc.t += 8_000_000          # one tick ran 8 ms: the deadlines at 2.5 and 5 ms passed with no tick at all
    interval, skipped = p.wait_deadline()
    assert skipped == 2 and p.skipped_total == 2   # the 7.5 ms slot runs (late), the next deadline is 10 ms
    assert p._next == t0 + 4 * p.period_ns
    fc.t += 500_000
    interval, skipped = p.wait_deadline()        # back on the grid, no catch-up burst
    assert skipped == 0 and 0 <= fc.t - (t0 + 4 * p.period_ns) <= 3_000


class Frame:
    def __init__(self, t):
        self.t = t


def test_lockstep_pacer_and_loop_run_one_tick_per_frame():
    frames = iter([Frame(0.01 * k) for k in range(1, 6)])
    pacer = LockstepPacer(lambda: next(frames), first=Frame(0.0))
    assert pacer.lockstep and busy_clock(pacer) is not None
    seen, between, idle = [], [], []
    st = LoopStats(100.0)
    run_loop(pacer, lambda fr, now: seen.append((len(fr), now)), between.append, st,
             running=lambda: len(seen) < 6, idle=idle.append)
    assert [n for n, _ in seen] == [1] * 6
    assert [round(t, 6) for _, t in seen] == [round(0.01 * k, 6) for k in range(6)]
    assert between == idle == [t for _, t in seen]
    assert st.ticks_total == 6 and st.long_loops_total == 0
