"""Progress for long-running commands: one live status line on a terminal, nothing at all elsewhere.

    from tools.progress import Progress

    with Progress("sitl transform") as prog:              # enabled only when stderr is a terminal
        while running:
            prog.update(sim_time=t, phase="hover", mode="HOVER")   # real-time factor computed from sim_time
        prog.note("transform complete")                  # a line above the status (terminal only)

    with Progress("param fetch", unit="params") as prog:
        prog.update(done=12, total=80)                   # a bar with done/total

`update(done=None, total=None, *, sim_time=None, phase=None, mode=None, rtf=None, **fields)`: any subset; the line
shows label, phase, mode, simulated time and real-time factor (sim_time / wall time since the first sim_time, unless
`rtf` is given), done/total as a bar, any extra `fields` as `key=value`, and the wall time. Redraws are throttled
(`min_interval`, default 0.2 s), so calling it every tick is cheap. `enabled=None` (default) means: only if the
stream is a terminal and DRAGON_PROGRESS is not "0"; DRAGON_PROGRESS=1 forces it on. The line is removed when the
context exits (transient), so the command's own output stays clean.
"""
from __future__ import annotations

import os
import sys
import time


def progress_enabled(stream=None) -> bool:
    """Whether progress should be shown on `stream` (default stderr)."""
    env = os.environ.get("DRAGON_PROGRESS")
    if env == "0":
        return False
    if env == "1":
        return True
    stream = sys.stderr if stream is None else stream
    try:
        return bool(stream.isatty()) and os.environ.get("TERM") != "dumb"
    except (AttributeError, ValueError):
        return False


def _bar(done: float, total: float, width: int = 20) -> str:
    frac = 0.0 if total <= 0 else min(1.0, max(0.0, done / total))
    full = int(round(frac * width))
    return "[" + "#" * full + "-" * (width - full) + f"] {frac * 100:3.0f}%"


class Progress:
    """A transient status line (see the module docstring)."""

    def __init__(self, label: str, *, total: float | None = None, unit: str = "", stream=None,
                 enabled: bool | None = None, min_interval: float = 0.2, clock=time.monotonic) -> None:
        self.label = label
        self.unit = unit
        self.stream = sys.stderr if stream is None else stream
        self.enabled = progress_enabled(self.stream) if enabled is None else bool(enabled)
        self.min_interval = min_interval
        self.clock = clock
        self.start = clock()
        self.fields: dict = {"total": total}
        self._sim0: tuple[float, float] | None = None      # (wall, sim) at the first sim_time
        self._last_draw = -1e9
        self._live = None
        self._console = None
        self.updates = 0
        self.draws = 0

    # ------------------------------------------------------------------ context
    def __enter__(self) -> "Progress":
        if self.enabled:
            from rich.console import Console
            from rich.live import Live
            self._console = Console(file=self.stream, force_terminal=True, highlight=False)
            self._live = Live(self.text(), console=self._console, transient=True, auto_refresh=False)
            self._live.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._live is not None:
            live, self._live = self._live, None
            live.__exit__(None, None, None)

    # ------------------------------------------------------------------ updates
    def update(self, done=None, total=None, *, sim_time=None, phase=None, mode=None, rtf=None, **fields) -> None:
        now = self.clock()
        self.updates += 1
        for key, value in (("done", done), ("total", total), ("phase", phase), ("mode", mode), ("rtf", rtf)):
            if value is not None:
                self.fields[key] = value
        if sim_time is not None:
            self.fields["sim_time"] = float(sim_time)
            if self._sim0 is None:
                self._sim0 = (now, float(sim_time))
        self.fields.update(fields)
        if self._live is not None and now - self._last_draw >= self.min_interval:
            self._last_draw = now
            self.draws += 1
            self._live.update(self.text(), refresh=True)

    def note(self, text: str) -> None:
        """A permanent line above the status line (terminal only; silent otherwise)."""
        if self._console is not None:
            self._console.print(text, markup=False, highlight=False)

    def realtime_factor(self) -> float | None:
        if "rtf" in self.fields:
            return float(self.fields["rtf"])
        if self._sim0 is None or "sim_time" not in self.fields:
            return None
        wall = self.clock() - self._sim0[0]
        return None if wall < 0.5 else (self.fields["sim_time"] - self._sim0[1]) / wall   # too early to tell

    def text(self) -> str:
        """The status line as plain text."""
        f = self.fields
        parts = [self.label]
        if f.get("phase"):
            parts.append(str(f["phase"]))
        if f.get("mode"):
            parts.append(str(f["mode"]))
        if "sim_time" in f:
            parts.append(f"t={f['sim_time']:.2f} s")
            rtf = self.realtime_factor()
            if rtf is not None:
                parts.append(f"x{rtf:.1f} real time")
        if f.get("done") is not None:
            total = f.get("total")
            unit = f" {self.unit}" if self.unit else ""
            if total:
                parts.append(f"{_bar(f['done'], total)} {f['done']:g}/{total:g}{unit}")
            else:
                parts.append(f"{f['done']:g}{unit}")
        for key, value in f.items():
            if key not in ("done", "total", "phase", "mode", "sim_time", "rtf"):
                parts.append(f"{key}={value}")
        parts.append(f"wall {self.clock() - self.start:.1f} s")
        return "  ".join(parts)
