"""The MAVLink parameter protocol from the ground: fetch all, get, set with echo verification, load a file
(apply only what differs, verify each echo, report unknown and rejected names), diff against a file.

The vehicle is the authority on which names exist and which values it accepts: a name is 'unknown' when the vehicle's
own table lacks it, a value is 'rejected' when the vehicle answers PARAM_ERROR or echoes something else. A write
counts as applied only when the vehicle echoes exactly the value sent (as REAL32; integer parameters of our own
registry are compared after the rounding the vehicle applies). Every wait is bounded and re-sent as the protocol
expects (reference mavlink.md 2.6): PARAM_REQUEST_LIST up to three times, missing indices re-requested by index,
PARAM_SET and PARAM_REQUEST_READ up to three times one second apart.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from flightstack.link.dialect import mavlink as dialect
from flightstack.link.param_protocol import decimal_from_real32
from flightstack.parameters import ParameterRegistry, format_number, name_problem, same_on_wire, wire_value
from flightstack.parameters.paramdef import coerce_value

from .client import GcsClient, GcsError, statustext_text

REAL32 = dialect.MAV_PARAM_TYPE_REAL32
READ_TIMEOUT_S = 1.0
READ_ATTEMPTS = 3
LIST_FIRST_VALUE_S = 1.5          # re-send PARAM_REQUEST_LIST when nothing arrives this long
LIST_GAP_S = 0.5                  # a pause this long in the stream: re-request the missing indices
LIST_BATCH = 10                   # missing indices requested at a time
FETCH_TIMEOUT_S = 30.0
PARAM_ERROR_NAMES = {1: "DOES_NOT_EXIST", 2: "VALUE_OUT_OF_RANGE", 3: "PERMISSION_DENIED",
                     4: "COMPONENT_NOT_FOUND", 5: "READ_ONLY"}


class ParamProtocolError(GcsError):
    """A parameter operation that did not complete (no answer, incomplete list)."""


def param_value(msg) -> float:
    """PARAM_VALUE's REAL32 as the shortest decimal with the same float32 (0.03, not 0.029999999329447746)."""
    return decimal_from_real32(msg.param_value)


def param_id(msg) -> str:
    raw = msg.param_id
    if isinstance(raw, (bytes, bytearray)):
        raw = bytes(raw).split(b"\0", 1)[0].decode("ascii", "replace")
    return str(raw).split("\0", 1)[0]


def _local_registry() -> ParameterRegistry:
    return ParameterRegistry()


def expected_stored(name: str, value: float, local: ParameterRegistry | None) -> float:
    """What the vehicle should store for `value`: rounded for integer parameters of our registry, else `value`."""
    if local is not None and name in local:
        stored, reason = coerce_value(local.definition(name), value)
        if reason is None:
            return stored
    return float(value)


# --------------------------------------------------------------------------------------------- reading
@dataclass
class ParamTable:
    """The vehicle's parameters in param_index order."""
    values: dict[str, float]
    count: int
    elapsed_s: float
    requests: int                       # PARAM_REQUEST_LIST + PARAM_REQUEST_READ sent


def fetch_all(client: GcsClient, timeout: float = FETCH_TIMEOUT_S, progress=None) -> ParamTable:
    """Every parameter of the vehicle; ParamProtocolError if the list cannot be completed within `timeout`."""
    ts, tc = client.target
    start = time.monotonic()
    deadline = start + timeout
    by_index: dict[int, tuple[str, float]] = {}
    count: int | None = None
    requests = 0
    list_sends = 0
    last_value_t = None
    next_list_t = start

    def take(msg) -> None:
        nonlocal count, last_value_t
        if msg.get_type() != "PARAM_VALUE":
            return
        last_value_t = time.monotonic()
        if msg.param_count and msg.param_count != 65535:
            count = int(msg.param_count)
        if 0 <= msg.param_index < 65535:
            by_index[int(msg.param_index)] = (param_id(msg), decimal_from_real32(msg.param_value))

    while True:
        now = time.monotonic()
        if count is not None and len([i for i in by_index if i < count]) >= count:
            break
        if now >= deadline:
            have = len(by_index)
            raise ParamProtocolError(f"parameter list incomplete after {timeout:g} s: got {have} of "
                                     f"{count if count is not None else 'unknown'}")
        if count is None and now >= next_list_t:
            if list_sends >= READ_ATTEMPTS and last_value_t is None:
                raise ParamProtocolError(f"no PARAM_VALUE after {list_sends} PARAM_REQUEST_LIST "
                                         f"({time.monotonic() - start:.1f} s)")
            client.mav.param_request_list_send(ts, tc)
            list_sends += 1
            requests += 1
            next_list_t = now + LIST_FIRST_VALUE_S
        elif count is not None and last_value_t is not None and now - last_value_t >= LIST_GAP_S:
            missing = [i for i in range(count) if i not in by_index][:LIST_BATCH]
            for i in missing:
                client.mav.param_request_read_send(ts, tc, b"", i)
                requests += 1
            last_value_t = now
        for msg in client.poll(0.05):
            take(msg)
        if progress is not None and count:
            progress(len(by_index), count)
    values = {by_index[i][0]: by_index[i][1] for i in range(count)}
    return ParamTable(values, count, time.monotonic() - start, requests)


def get(client: GcsClient, name: str, timeout: float = READ_TIMEOUT_S, attempts: int = READ_ATTEMPTS) -> float:
    """Value of `name` on the vehicle; ParamProtocolError if the vehicle does not know it or does not answer."""
    problem = name_problem(name)
    if problem:
        raise GcsError(problem)
    ts, tc = client.target
    for _ in range(attempts):
        client.mav.param_request_read_send(ts, tc, name.encode("ascii"), -1)
        msg = client.wait_for(lambda m: m.get_type() in ("PARAM_VALUE", "PARAM_ERROR") and param_id(m) == name,
                              timeout)
        if msg is None:
            continue
        if msg.get_type() == "PARAM_ERROR":
            raise ParamProtocolError(f"the vehicle has no parameter {name} "
                                     f"({PARAM_ERROR_NAMES.get(msg.error, msg.error)})")
        return decimal_from_real32(msg.param_value)
    raise ParamProtocolError(f"no answer for parameter {name} after {attempts} requests")


# --------------------------------------------------------------------------------------------- writing
@dataclass
class SetResult:
    """Outcome of one PARAM_SET: `ok` when the vehicle echoed the value sent."""
    name: str
    requested: float
    value: float | None           # the value the vehicle reports now, as its shortest decimal (None: no answer)
    ok: bool
    error: str | None = None      # PARAM_ERROR name, 'NO_ANSWER' or 'MISMATCH'
    reason: str | None = None     # the vehicle's STATUSTEXT about it
    attempts: int = 0

    def describe(self) -> str:
        if self.ok:
            return f"{self.name} = {format_number(self.value)}"
        kept = "" if self.value is None else f"; vehicle keeps {format_number(self.value)}"
        why = self.reason or self.error or "rejected"
        return f"{self.name} = {format_number(self.requested)} rejected: {why}{kept}"


def set_value(client: GcsClient, name: str, value: float, *, expected: float | None = None,
              timeout: float = READ_TIMEOUT_S, attempts: int = READ_ATTEMPTS) -> SetResult:
    """PARAM_SET `name` = `value` (REAL32) and verify the echo; see SetResult. Never raises for a refusal."""
    problem = name_problem(name)
    if problem:
        raise GcsError(problem)
    v = float(value)
    if not math.isfinite(v) or not math.isfinite(wire_value(v)):
        raise GcsError(f"{name} = {value!r} is not a finite REAL32 number")
    want = wire_value(v if expected is None else expected)
    ts, tc = client.target
    texts: list[str] = []
    last_value = None
    error = None
    sent = 0
    for _ in range(attempts):
        client.mav.param_set_send(ts, tc, name.encode("ascii"), v, REAL32)
        sent += 1
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for msg in client.poll(0.05):
                mtype = msg.get_type()
                if mtype == "STATUSTEXT":
                    text = statustext_text(msg)
                    if name in text:
                        texts.append(text)
                elif mtype == "PARAM_ERROR" and param_id(msg) == name and client._for_us(msg):
                    error = PARAM_ERROR_NAMES.get(msg.error, str(msg.error))
                elif mtype == "PARAM_VALUE" and param_id(msg) == name:
                    last_value = decimal_from_real32(msg.param_value)
                    if wire_value(last_value) == want and error is None:
                        return SetResult(name, v, last_value, True, attempts=sent)
            if error is not None and (last_value is not None or error == "DOES_NOT_EXIST"):
                # refused: give the vehicle's STATUSTEXT with the reason a moment to arrive
                end = time.monotonic() + 0.3
                while not texts and time.monotonic() < end:
                    for msg in client.poll(0.05):
                        if msg.get_type() == "STATUSTEXT" and name in statustext_text(msg):
                            texts.append(statustext_text(msg))
                return SetResult(name, v, last_value, False, error, texts[0] if texts else None, sent)
        # silence, or an echo with another value and no PARAM_ERROR (a stale broadcast, or the vehicle stored
        # something else): send again
    if last_value is not None:
        return SetResult(name, v, last_value, False, "MISMATCH", texts[0] if texts else None, sent)
    return SetResult(name, v, None, False, "NO_ANSWER", None, sent)


# --------------------------------------------------------------------------------------------- files
@dataclass
class LoadReport:
    """What `load_values` did. A load is all or nothing: with any unknown name or refused value nothing stays
    changed (`applied` is empty; values written before a refusal are restored and listed in `rolled_back`)."""
    applied: list[SetResult] = field(default_factory=list)
    unchanged: list[str] = field(default_factory=list)
    unknown: dict[str, float] = field(default_factory=dict)
    rejected: list[SetResult] = field(default_factory=list)
    rolled_back: dict[str, float] = field(default_factory=dict)   # name -> the value restored
    sent: bool = False          # whether anything was written at all (False: refused before sending)
    restore_failed: list[str] = field(default_factory=list)      # rollbacks the vehicle did not confirm

    @property
    def ok(self) -> bool:
        return not self.unknown and not self.rejected

    def as_dict(self) -> dict:
        return {"ok": self.ok, "sent": self.sent, "rolled_back": dict(self.rolled_back),
                "restore_failed": list(self.restore_failed),
                "applied": {r.name: r.value for r in self.applied},
                "unchanged": list(self.unchanged),
                "unknown": dict(self.unknown),
                "rejected": {r.name: {"requested": r.requested, "vehicle_value": r.value, "error": r.error,
                                      "reason": r.reason} for r in self.rejected}}


def plan_load(current: dict[str, float], values: dict[str, float], local: ParameterRegistry | None = None):
    """(to_send {name: (value, expected)}, unchanged [names], unknown {name: value}) for loading `values` onto a
    vehicle whose table is `current`."""
    to_send, unchanged, unknown = {}, [], {}
    for name, value in values.items():
        if name not in current:
            unknown[name] = value
            continue
        expected = expected_stored(name, value, local)
        if same_on_wire(current[name], expected):
            unchanged.append(name)
        else:
            to_send[name] = (value, expected)
    return to_send, unchanged, unknown


def load_values(client: GcsClient, values: dict[str, float], current: dict[str, float] | None = None,
                local: ParameterRegistry | None = None, on_result=None) -> LoadReport:
    """Apply `values` to the vehicle: only names the vehicle has and values that differ, each write verified."""
    if current is None:
        current = fetch_all(client).values
    if local is None:
        local = _local_registry()
    to_send, unchanged, unknown = plan_load(current, values, local)
    report = LoadReport(unchanged=unchanged, unknown=unknown)
    report.rejected = precheck_load(to_send, current, local)
    if unknown or report.rejected:
        return report                      # refused as a whole before anything was sent
    report.sent = bool(to_send)
    for name, (value, expected) in to_send.items():
        result = set_value(client, name, value, expected=expected)
        if on_result is not None:
            on_result(result)
        if result.ok:
            report.applied.append(result)
            continue
        report.rejected.append(result)
        # the vehicle refused what our registry allows (another version): undo the writes before it
        for done in reversed(report.applied):
            undo = set_value(client, done.name, current[done.name])
            report.rolled_back[done.name] = current[done.name]
            if not undo.ok:
                report.restore_failed.append(done.name)
        report.applied = []
        break
    return report


def precheck_load(to_send: dict, current: dict[str, float], local: ParameterRegistry | None) -> list[SetResult]:
    """The values of a planned load that our own registry already refuses (range, integer), as SetResults with
    error VALUE_OUT_OF_RANGE and the vehicle's current value: found before anything is sent."""
    out = []
    for name, (value, _) in to_send.items():
        if local is not None and name in local:
            reason = local.check(name, value)
            if reason is not None:
                out.append(SetResult(name, value, current[name], False, "VALUE_OUT_OF_RANGE", reason, 0))
    return out


@dataclass
class DiffReport:
    different: dict[str, tuple[float, float]]   # name -> (vehicle, file)
    only_in_file: dict[str, float]
    only_on_vehicle: dict[str, float]
    same: int

    @property
    def identical(self) -> bool:
        return not (self.different or self.only_in_file)

    def as_dict(self) -> dict:
        return {"identical": self.identical, "same": self.same,
                "different": {n: {"vehicle": a, "file": b} for n, (a, b) in self.different.items()},
                "only_in_file": self.only_in_file, "only_on_vehicle": self.only_on_vehicle}


def diff_values(vehicle: dict[str, float], values: dict[str, float],
                local: ParameterRegistry | None = None) -> DiffReport:
    """Compare the vehicle's table with a file's values (as REAL32, integer parameters after rounding)."""
    different, only_file, same = {}, {}, 0
    for name, value in values.items():
        if name not in vehicle:
            only_file[name] = value
        elif same_on_wire(vehicle[name], expected_stored(name, value, local)):
            same += 1
        else:
            different[name] = (vehicle[name], value)
    only_vehicle = {n: v for n, v in vehicle.items() if n not in values}
    return DiffReport(different, only_file, only_vehicle, same)
