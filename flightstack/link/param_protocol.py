"""MAVLink parameter protocol on top of the flight ParameterRegistry.

- PARAM_REQUEST_LIST: a paced stream of PARAM_VALUE in registry (= param_index) order to the requesting link.
- PARAM_REQUEST_READ by name (param_index -1) or by index: one PARAM_VALUE, or PARAM_ERROR(DOES_NOT_EXIST).
- PARAM_SET: the registry validates; the resulting value is echoed as PARAM_VALUE to every link even when the write
  was rejected (then the old value), which is the protocol's acknowledgement. A rejection also sends PARAM_ERROR to
  the requester and a STATUSTEXT naming the allowed range.
- Values changed by someone else (a file load, the commander) are broadcast as PARAM_VALUE when noticed.

Everything travels as MAV_PARAM_TYPE_REAL32 (identical under C-cast and byte-wise encodings). A REAL32 from the
wire is turned into the shortest decimal that is the same float32 before it is stored, so a GCS writing 0.1 stores
0.1 rather than 0.10000000149.
"""
from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from .dialect import mavlink as m
from .statustext import SEVERITY_NOTICE, SEVERITY_WARNING

MAV_PARAM_TYPE_REAL32 = m.MAV_PARAM_TYPE_REAL32


class Outbox(Protocol):
    """How protocol handlers send: to the link a request came from, to every link, or as operator text."""

    def reply(self, route, msg) -> None: ...

    def broadcast(self, msg) -> None: ...

    def statustext(self, severity: int, text: str) -> None: ...


def decimal_from_real32(value: float) -> float:
    """Shortest decimal with the same float32 as `value` (NaN and infinities pass through)."""
    v = float(value)
    if not math.isfinite(v):
        return v
    return float(str(np.float32(v)))


def f32(value: float) -> float:
    """`value` rounded to float32 (what a REAL32 field carries)."""
    with np.errstate(over="ignore"):
        return float(np.float32(value))


def param_id_text(raw) -> str:
    """param_id as text: pymavlink gives str (char[16] up to the first NUL); be strict about anything else."""
    if isinstance(raw, bytes):
        raw = raw.split(b"\0", 1)[0].decode("ascii", "replace")
    return str(raw).split("\0", 1)[0]


class ParamService:
    """Parameter protocol state: list streams in progress per route and the last values announced."""

    def __init__(self, mav, registry, outbox: Outbox, *, rate_hz: float = 200.0, max_per_call: int = 4) -> None:
        self.mav = mav
        self.registry = registry
        self.outbox = outbox
        self.rate_hz = rate_hz
        self.max_per_call = max_per_call
        self._streams: dict[object, int] = {}          # route -> next index to send
        self._tokens = float(max_per_call)
        self._last_s: float | None = None
        self._version = registry.version
        self._announced = {n: f32(v) for n, v in registry.values().items()}

    # ------------------------------------------------------------------ encoding
    def value_message(self, name: str):
        """PARAM_VALUE for `name` with its current value."""
        return self.mav.param_value_encode(name.encode("ascii"), f32(self.registry.get(name)), MAV_PARAM_TYPE_REAL32,
                                      len(self.registry), self.registry.index_of(name))

    def _error(self, route, msg, param_id: str, index: int, error: int) -> None:
        self.outbox.reply(route, self.mav.param_error_encode(msg.get_srcSystem(), msg.get_srcComponent(),
                                                        param_id.encode("ascii", "replace")[:16],
                                                        max(-32768, min(32767, int(index))), error))

    # ------------------------------------------------------------------ requests
    def handle_request_list(self, route, msg) -> None:
        """Start (or restart) the full list stream to `route`."""
        if len(self.registry):
            self._streams[route] = 0

    def handle_request_read(self, route, msg) -> None:
        index = int(msg.param_index)
        name = param_id_text(msg.param_id)
        if index >= 0:
            if index >= len(self.registry):
                self._error(route, msg, name, index, m.MAV_PARAM_ERROR_DOES_NOT_EXIST)
                return
            name = self.registry.name_at(index)
        elif name not in self.registry:
            self._error(route, msg, name, index, m.MAV_PARAM_ERROR_DOES_NOT_EXIST)
            return
        self.outbox.reply(route, self.value_message(name))

    def handle_set(self, route, msg) -> None:
        name = param_id_text(msg.param_id)
        if name not in self.registry:
            self._error(route, msg, name, -1, m.MAV_PARAM_ERROR_DOES_NOT_EXIST)
            self.outbox.statustext(SEVERITY_WARNING, f"Param: unknown parameter {name}")
            return
        value = decimal_from_real32(msg.param_value)
        reason = self.registry.check(name, value)
        if reason is None:
            try:
                self.registry.set(name, value)
            except ValueError as e:  # ParameterError is a ValueError; validation beyond check() counts as rejected
                reason = str(e)
        if reason is not None:
            self._error(route, msg, name, self.registry.index_of(name), m.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)
            self.outbox.statustext(SEVERITY_WARNING, f"Param rejected: {reason}")
        elif self.registry.definition(name).reboot_required:
            self.outbox.statustext(SEVERITY_NOTICE, f"Param {name}: reboot required to take effect")
        self._announce(name)

    def refuse_set(self, route, msg) -> None:
        """A PARAM_SET this sender may not make: PARAM_ERROR(PERMISSION_DENIED) to it, and the unchanged value as
        the protocol's acknowledgement (to it only: nothing changed for anyone else)."""
        name = param_id_text(msg.param_id)
        known = name in self.registry
        self._error(route, msg, name, self.registry.index_of(name) if known else -1,
                    m.MAV_PARAM_ERROR_PERMISSION_DENIED)
        if known:
            self.outbox.reply(route, self.value_message(name))

    def _announce(self, name: str) -> None:
        """Broadcast the stored value of `name` (the PARAM_SET acknowledgement, or a change made elsewhere)."""
        self._announced[name] = f32(self.registry.get(name))
        self.outbox.broadcast(self.value_message(name))

    # ------------------------------------------------------------------ periodic work
    def service(self, now_s: float) -> None:
        """Announce changes made outside the link, then send the next few values of the list streams."""
        if self.registry.version != self._version:
            self._version = self.registry.version
            for name, value in self.registry.values().items():
                if f32(value) != self._announced.get(name):
                    self._announce(name)
        if not self._streams:
            self._last_s = now_s
            return
        if self._last_s is None or now_s < self._last_s:
            self._last_s = now_s
        self._tokens = min(float(self.max_per_call), self._tokens + (now_s - self._last_s) * self.rate_hz)
        self._last_s = now_s
        count = len(self.registry)
        while self._tokens >= 1.0 and self._streams:
            for route in list(self._streams):
                if self._tokens < 1.0:
                    break
                index = self._streams[route]
                self.outbox.reply(route, self.value_message(self.registry.name_at(index)))
                self._tokens -= 1.0
                if index + 1 >= count:
                    del self._streams[route]
                else:
                    self._streams[route] = index + 1

    def streaming(self) -> bool:
        """True while a list stream is in progress."""
        return bool(self._streams)
