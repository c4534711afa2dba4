"""Telemetry stream schedule: one interval per message id, changed at run time by MAV_CMD_SET_MESSAGE_INTERVAL.

Due times are on the vehicle clock (`now_s` of `GcsLink.service`), so in lockstep SITL streams follow simulation
time. First due times are staggered over one interval so that streams of equal rate do not all land in one tick.
"""
from __future__ import annotations

import math

MIN_INTERVAL_US = 10_000          # 100 Hz: the fastest stream a ground station may ask for (loop-rate telemetry
                                  # would cost the loop its time; ArduPilot's fastest stream rate is 50 Hz)
MAX_INTERVAL_US = 60_000_000      # one a minute: slower than this is "off" (-1), and MESSAGE_INTERVAL is int32


class StreamSchedule:
    """Which messages are due; intervals in seconds, 0 = not streamed (still available on request)."""

    def __init__(self, default_hz: dict[int, float]) -> None:
        self._default = {mid: _interval_of(hz) for mid, hz in default_hz.items()}
        self._interval = dict(self._default)
        self._overridden: set[int] = set()     # rates set by SET_MESSAGE_INTERVAL: defaults no longer apply
        self._next: dict[int, float] = {}
        self._last_now: float | None = None
        # the earliest due time of the active streams once every one has its phase (-inf: not known, the full
        # scan runs): most ticks have nothing due, and `due` runs every tick
        self._earliest = -math.inf

    def set_default_hz(self, msg_id: int, hz: float) -> None:
        """A new default rate (e.g. from TELEM_RATE_HZ); it takes effect at once unless SET_MESSAGE_INTERVAL
        set this message's rate. ValueError for an unknown id or a negative / non-finite rate."""
        if msg_id not in self._default:
            raise ValueError(f"message {msg_id} cannot be streamed")
        if not (math.isfinite(hz) and hz >= 0):
            raise ValueError(f"rate {hz} Hz is not a non-negative number")
        self._default[msg_id] = _interval_of(hz)
        if msg_id not in self._overridden and self._interval[msg_id] != self._default[msg_id]:
            self._interval[msg_id] = self._default[msg_id]
            self._next.pop(msg_id, None)  # re-phase from now
            self._earliest = -math.inf

    def known(self, msg_id: int) -> bool:
        return msg_id in self._default

    def interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL.interval_us: -1 disabled, 0 unknown/not available, else the interval."""
        if msg_id not in self._interval:
            return 0
        interval = self._interval[msg_id]
        return -1 if interval == 0 else int(round(interval * 1e6))

    def set_interval_us(self, msg_id: int, interval_us: float) -> None:
        """Apply SET_MESSAGE_INTERVAL semantics: -1 disables, 0 restores the default, > 0 sets the interval.
        ValueError for an unknown id or a value that is none of these, or outside MIN/MAX_INTERVAL_US."""
        if msg_id not in self._default:
            raise ValueError(f"message {msg_id} cannot be streamed")
        if not math.isfinite(interval_us) or (interval_us < 0 and interval_us != -1):
            raise ValueError(f"interval {interval_us} us is not -1, 0 or a positive number")
        if interval_us > 0 and not MIN_INTERVAL_US <= interval_us <= MAX_INTERVAL_US:
            raise ValueError(f"interval {interval_us:g} us is outside {MIN_INTERVAL_US}..{MAX_INTERVAL_US} us "
                             f"(at most {1e6 / MIN_INTERVAL_US:g} Hz)")
        if interval_us == -1:
            self._interval[msg_id] = 0.0
            self._overridden.add(msg_id)
        elif interval_us == 0:
            self._interval[msg_id] = self._default[msg_id]
            self._overridden.discard(msg_id)
        else:
            self._interval[msg_id] = interval_us * 1e-6
            self._overridden.add(msg_id)
        self._next.pop(msg_id, None)  # re-phase from now
        self._earliest = -math.inf

    def due(self, now_s: float) -> list[int]:
        """Message ids due at `now_s`; a stream that fell behind skips the missed slots instead of bursting."""
        if self._last_now is not None and now_s < self._last_now:  # vehicle clock reset (new SITL run)
            self._next.clear()
            self._earliest = -math.inf
        self._last_now = now_s
        if now_s < self._earliest:     # every stream phased, none due: the scan below would find nothing
            return []
        out = []
        active = [mid for mid, iv in self._interval.items() if iv > 0]
        for k, mid in enumerate(active):
            interval = self._interval[mid]
            nxt = self._next.get(mid)
            if nxt is None:
                self._next[mid] = now_s + interval * (k + 1) / (len(active) + 1)
                continue
            if now_s >= nxt:
                out.append(mid)
                nxt += interval
                self._next[mid] = nxt if nxt > now_s else now_s + interval
        nxt = self._next
        self._earliest = min((nxt[mid] for mid in active), default=math.inf)
        return out


def _interval_of(hz: float) -> float:
    return 1.0 / hz if hz > 0 else 0.0
