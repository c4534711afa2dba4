"""The HIL simulator's stall watchdog (sim_bridge/hil/stall_watch.py) tells a frame loop busy in Python from one
stopped while holding nothing (a sleep: the GIL released) by the loop thread's CPU time, and names the stack.
The stalls are 0.3 s against a 0.05 s threshold, so scheduling noise on a loaded machine cannot flip them. The
harness's own 5 ms waits before the frame can be stretched past the threshold on a machine loaded 2-3x over (seen
once in CI: a second stall, in `_watched`); those are real stalls of the harness, not of the frame under test, so
the frame's stall is picked by its stack and every other one must be the harness's."""
from __future__ import annotations

import time

from sim_bridge.hil.stall_watch import StallWatch


def _busy_frame(seconds: float) -> None:
    end = time.thread_time() + seconds             # CPU seconds: the same work however loaded the machine
    while time.thread_time() < end:
        pass


def _sleeping_frame(seconds: float) -> None:
    time.sleep(seconds)


def _watched(frame, seconds: float) -> dict:
    watch = StallWatch(threshold_s=0.05, period_s=0.01)
    watch.start()
    try:
        for _ in range(3):
            watch.beat()
            time.sleep(0.005)
        watch.beat()
        frame(seconds)
        watch.beat()
    finally:
        watch.stop()
    return watch.summary()


def _the_frames_stall(s: dict, frame_name: str) -> dict:
    """The one stall recorded inside the frame; any other stall was the harness's own wait (see above)."""
    inside = [r for r in s["first"] if frame_name in r["stacks"]["MainThread"]]
    assert len(inside) == 1
    others = [r for r in s["first"] if r is not inside[0]]
    assert all("_watched" in r["stacks"]["MainThread"] for r in others)
    assert s["stalls"] == len(s["first"])          # all kept (keep > 2), none beyond them
    return inside[0]


def test_a_busy_frame_is_one_stall_with_the_loop_thread_on_cpu():
    s = _watched(_busy_frame, 0.3)
    rec = _the_frames_stall(s, "_busy_frame")
    assert rec["length_s"] >= 0.3
    assert "_busy_frame" in rec["stacks"]["MainThread"]
    assert rec["cpu_during_s"]["MainThread"] >= 0.29      # the loop itself burned the time


def test_a_sleeping_frame_is_a_stall_with_the_loop_thread_off_cpu():
    s = _watched(_sleeping_frame, 0.3)
    rec = _the_frames_stall(s, "_sleeping_frame")
    assert 0.3 <= rec["length_s"] < 5.0
    assert "_sleeping_frame" in rec["stacks"]["MainThread"]
    assert rec["cpu_during_s"]["MainThread"] < 0.05


def test_no_stall_below_the_threshold():
    s = _watched(_sleeping_frame, 0.005)
    assert s["stalls"] == 0 and s["first"] == []


def test_a_watchdog_wake_while_the_closing_beat_reads_the_clocks_is_no_second_stall():
    """beat() reads the threads' CPU clocks while it closes a stall (threading.enumerate waits on a lock, so the
    watchdog thread can run in between). It used to mark the stall closed before storing the new beat time, so a
    watchdog wake there saw no stall open and a beat 0.3 s old, and recorded a second stall whose stack was beat()
    itself (a CI failure of the busy-frame test: two stalls "inside" one frame). The wake is forced here."""
    watch = StallWatch(threshold_s=0.05, period_s=0.01)
    watch._last_beat = time.perf_counter() - 0.3        # a frame 0.3 s overdue
    watch._check(time.perf_counter())                     # the watchdog opens its stall
    assert watch.count == 1 and watch._open is not None
    cpu_since = watch._cpu_since

    def woken_meanwhile(base):
        watch._check(time.perf_counter())
        return cpu_since(base)

    watch._cpu_since = woken_meanwhile
    watch.beat()
    assert watch.count == 1 and watch._open is None
    assert watch.stalls[0]["length_s"] >= 0.3 and "cpu_during_s" in watch.stalls[0]
