"""STATUSTEXT queue: thread-safe pushes from anywhere, rate-limited draining from the link, chunking past 50 chars.

Any thread may `push()` (the deque append is atomic), e.g. a HAL driver reporting "PreArm: mocap unhealthy"; only
the link's `service()` drains. Sending is limited to about 10 messages per second with a small burst, as the MAVLink
spec suggests; when more than `maxlen` messages wait, the oldest are dropped and counted.
"""
from __future__ import annotations

from collections import deque

from params.mavlink.statustext import TEXT_LEN, TextChunk, chunk_text  # noqa: F401 (this module's names too)

SEVERITY_NAMES = ("EMERGENCY", "ALERT", "CRITICAL", "ERROR", "WARNING", "NOTICE", "INFO", "DEBUG")
SEVERITY_WARNING = 4
SEVERITY_NOTICE = 5
SEVERITY_INFO = 6


def check_severity(severity: int) -> int:
    """`severity` as a MAV_SEVERITY int; ValueError if it is not 0..7."""
    if isinstance(severity, bool) or not isinstance(severity, int) or not 0 <= severity <= 7:
        raise ValueError(f"STATUSTEXT severity {severity!r} is not a MAV_SEVERITY (0 EMERGENCY .. 7 DEBUG)")
    return severity


class StatusTextQueue:
    """Pending operator messages, drained at a bounded rate."""

    def __init__(self, rate_hz: float = 10.0, burst: int = 5, maxlen: int = 64) -> None:
        self._pending: deque[tuple[int, str]] = deque()
        self._maxlen = maxlen
        self._rate = rate_hz
        self._burst = burst
        self._tokens = float(burst)
        self._last_s: float | None = None
        self._next_id = 1
        self.dropped = 0

    def push(self, severity: int, text: str) -> None:
        """Queue one message (any thread). ValueError for a bad severity or an empty text."""
        check_severity(severity)
        text = str(text).strip()
        if not text:
            raise ValueError("STATUSTEXT text is empty")
        self._pending.append((severity, text))
        while len(self._pending) > self._maxlen:
            self._pending.popleft()
            self.dropped += 1

    def __len__(self) -> int:
        return len(self._pending)

    def due(self, now_s: float) -> list[TextChunk]:
        """Chunks to send now, one whole message per token."""
        if self._last_s is None or now_s < self._last_s:  # first call, or the vehicle clock was reset
            self._last_s = now_s
        self._tokens = min(self._burst, self._tokens + (now_s - self._last_s) * self._rate)
        self._last_s = now_s
        out: list[TextChunk] = []
        while self._pending and self._tokens >= 1.0:
            severity, text = self._pending.popleft()
            self._tokens -= 1.0
            chunks = chunk_text(severity, text, self._next_id)
            if chunks[0].id:
                self._next_id = self._next_id % 65535 + 1
            out.extend(chunks)
        return out
