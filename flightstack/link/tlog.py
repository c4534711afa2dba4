"""Telemetry log (.tlog) of every packet the GCS link sends or receives, written off the control loop.

Format (what pymavlink's mavlogfile and mavlogdump.py read): records of an 8-byte big-endian unsigned timestamp in
microseconds since the Unix epoch, followed by one raw MAVLink packet; no header. pymavlink's own writer clears the
low two bits of the timestamp (its reader keeps them as a link id), and so do we.

`record()` only puts bytes on a bounded queue; a daemon thread does the disk writes. If the disk cannot keep up the
queue overflows and records are dropped and counted (`dropped`), never blocking the loop.
"""
from __future__ import annotations

import queue
import struct
import threading
import time
from pathlib import Path

_STAMP = struct.Struct(">Q")
_STOP = object()


def tlog_record(timestamp_us: int, packet: bytes) -> bytes:
    """One .tlog record: the timestamp (low 2 bits cleared) as big-endian uint64, then the packet."""
    return _STAMP.pack(int(timestamp_us) & ~3) + bytes(packet)


class TlogWriter:
    """Appends records to `path` from a writer thread fed by a bounded queue."""

    def __init__(self, path: str | Path, *, max_queue: int = 20000, clock=time.time) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "ab")
        self._clock = clock
        self._queue: queue.Queue = queue.Queue(maxsize=max_queue)
        self.dropped = 0
        self.written = 0
        self.error: OSError | None = None
        self._thread = threading.Thread(target=self._run, name="tlog-writer", daemon=True)
        self._thread.start()

    def record(self, packet: bytes) -> None:
        """Queue one packet with the current wall-clock time; never blocks."""
        try:
            self._queue.put_nowait(tlog_record(int(self._clock() * 1e6), packet))
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is _STOP:
                break
            batch = [item]
            # write whatever else is already waiting in one go
            stop = False
            while True:
                try:
                    nxt = self._queue.get_nowait()
                except queue.Empty:
                    break
                if nxt is _STOP:
                    stop = True
                    break
                batch.append(nxt)
            self._write(batch)
            if stop:
                break
        self._file.close()

    def _write(self, batch: list[bytes]) -> None:
        if self.error is not None:
            self.dropped += len(batch)
            return
        try:
            self._file.write(b"".join(batch))
            self._file.flush()
            self.written += len(batch)
        except OSError as e:  # disk full or gone: stop writing, keep counting
            self.error = e
            self.dropped += len(batch)

    def close(self, timeout_s: float = 5.0) -> None:
        """Write what is queued, close the file and stop the thread (waits at most `timeout_s`)."""
        if not self._thread.is_alive():
            return
        try:
            self._queue.put(_STOP, timeout=timeout_s)
        except queue.Full:
            return
        self._thread.join(timeout_s)
