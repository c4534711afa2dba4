"""STATUSTEXT past 50 characters (MAVLink 2: `id` shared by the chunks of one message, `chunk_seq` their order, the
last chunk shorter than 50 or empty): split by whoever sends (the vehicle's link, the bridges), joined by whoever reads
(the ground tools, the HAL's bridge link, the scenario driver)."""
from __future__ import annotations

from dataclasses import dataclass

TEXT_LEN = 50          # STATUSTEXT.text is char[50]


@dataclass(frozen=True)
class TextChunk:
    severity: int
    text: bytes      # at most 50 bytes; shorter means NUL-terminated on the wire
    id: int          # 0 for a single-chunk message, else shared by all chunks of one message
    chunk_seq: int


def chunk_text(severity: int, text: str, message_id: int) -> list[TextChunk]:
    """Split `text` into STATUSTEXT chunks. Longer than 50 chars: chunks of 50 under `message_id`, and an empty
    final chunk when the length is a multiple of 50, so that a NUL always ends the last chunk."""
    raw = text.encode("ascii", "replace")
    if len(raw) <= TEXT_LEN:
        return [TextChunk(severity, raw, 0, 0)]
    pieces = [raw[i:i + TEXT_LEN] for i in range(0, len(raw), TEXT_LEN)]
    if len(pieces[-1]) == TEXT_LEN:
        pieces.append(b"")
    return [TextChunk(severity, p, message_id, seq) for seq, p in enumerate(pieces)]


def statustext_text(msg) -> str:
    text = msg.text
    if isinstance(text, (bytes, bytearray)):
        text = bytes(text).split(b"\0", 1)[0].decode("ascii", "replace")
    return str(text).split("\0", 1)[0]


class TextAssembler:
    """Joins chunked STATUSTEXT (MAVLink 2 `id` != 0, 50-character chunks, the last one shorter) into one message:
    `feed(msg)` returns the message to pass on (the final chunk, its `text` replaced by the whole text) or None
    while chunks are still missing. Single-chunk messages pass unchanged. Incomplete sets are dropped after
    `max_pending` other ids."""

    def __init__(self, max_pending: int = 16) -> None:
        self._parts: dict[tuple, dict[int, str]] = {}
        self.max_pending = max_pending

    def join(self, msg) -> str | None:
        """The whole text once `msg` completes it, None while chunks are missing (`msg` is not changed)."""
        text = statustext_text(msg)
        sid = int(getattr(msg, "id", 0) or 0)
        if not sid:
            return text
        key = (msg.get_srcSystem(), msg.get_srcComponent(), sid)
        parts = self._parts.setdefault(key, {})
        parts[int(msg.chunk_seq)] = text
        if len(text) >= 50:
            while len(self._parts) > self.max_pending:
                self._parts.pop(next(iter(self._parts)))
            return None
        del self._parts[key]
        return "".join(parts[i] for i in sorted(parts))

    def feed(self, msg):
        """`msg` with its `text` replaced by the whole text when it completes one, else None."""
        text = self.join(msg)
        if text is None:
            return None
        msg.text = text
        return msg
