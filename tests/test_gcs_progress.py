"""tools/progress.py: a live status line on a terminal (label, phase, simulated time, real-time factor, done/total),
throttled, and nothing at all when the stream is not a terminal."""
import io

import pytest

from tools.progress import Progress, progress_enabled


class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


class Tty(io.StringIO):
    def isatty(self):
        return True


def test_silent_when_not_on_a_terminal(monkeypatch):
    monkeypatch.delenv("DRAGON_PROGRESS", raising=False)
    stream = io.StringIO()
    assert not progress_enabled(stream)
    with Progress("sitl hover", stream=stream) as prog:
        for k in range(50):
            prog.update(sim_time=k * 0.1, phase="hover")
        prog.note("a note")
    assert stream.getvalue() == "" and prog.draws == 0


def test_environment_switch(monkeypatch):
    monkeypatch.setenv("DRAGON_PROGRESS", "0")
    assert not progress_enabled(Tty())
    monkeypatch.setenv("DRAGON_PROGRESS", "1")
    assert progress_enabled(io.StringIO())
    monkeypatch.delenv("DRAGON_PROGRESS")
    monkeypatch.setenv("TERM", "xterm")
    assert progress_enabled(Tty())


def test_status_line_and_realtime_factor():
    clock = FakeClock()
    prog = Progress("sitl transform", stream=Tty(), enabled=False, clock=clock)
    prog.update(sim_time=2.0, phase="takeoff", mode="TAKEOFF")
    clock.t += 0.2
    assert "real time" not in prog.text()          # too early for a real-time factor
    clock.t += 0.8
    prog.update(sim_time=6.0)                      # 4 simulated seconds in 1 wall second
    assert prog.realtime_factor() == pytest.approx(4.0)
    text = prog.text()
    assert text.startswith("sitl transform  takeoff  TAKEOFF  t=6.00 s  x4.0 real time")
    assert text.endswith("wall 1.0 s")
    fetch = Progress("param fetch", unit="params", enabled=False, clock=clock)
    fetch.update(done=20, total=80)
    assert "[#####---------------]  25% 20/80 params" in fetch.text()
    fetch.update(rtf=2.5, sim_time=1.0, speed="fast")
    assert "x2.5 real time" in fetch.text() and "speed=fast" in fetch.text()


def test_on_a_terminal_draws_throttled_and_leaves_no_line_behind():
    clock = FakeClock()
    stream = Tty()
    with Progress("sitl hover", stream=stream, enabled=True, min_interval=0.2, clock=clock) as prog:
        for k in range(100):                       # 100 updates over 1 s of wall time
            clock.t += 0.01
            prog.update(sim_time=k * 0.04, phase="hover")
        prog.note("transform complete")
    out = stream.getvalue()
    assert 4 <= prog.draws <= 6
    assert "sitl hover  hover  t=" in out and "transform complete" in out
    assert out.endswith("\r\x1b[1A\x1b[2K")                # transient: the status line is erased at the end
