"""A MAVLink ground-station connection for the `dragon gcs` / `dragon param` tools, on pymavlink's mavutil.

`GcsClient(url)` opens a link URL as a ground station sees it (`udpout:HOST:PORT` to a vehicle listening on
`udpin:`, `udpin:HOST:PORT` for a vehicle sending to us, `tcp:HOST:PORT`, `tcpin:HOST:PORT`), sends a GCS HEARTBEAT
at 1 Hz while it is polled, and parses with the DRAGON dialect (common.xml + dragon.xml). Every wait is bounded;
failures raise `GcsError` with a message for the operator.

- `connect(timeout)`: wait for the vehicle's HEARTBEAT (the first component that is an autopilot, or the one given
  by target_system/target_component); asks for one at once with MAV_CMD_REQUEST_MESSAGE so this takes one round trip.
- `poll(timeout)`: every message that has arrived (waits up to `timeout` for the first); observers added with
  `add_observer(fn)` see every message, so a dashboard keeps its state while a command waits for its ACK.
- `wait_for(predicate, timeout)`: the first message satisfying `predicate` (None on timeout).
- `command_long(...)` / `command_int(...)` / `transform_request(...)`: send, wait for the matching COMMAND_ACK,
  re-send on silence as the protocol expects (COMMAND_LONG with `confirmation` incremented, so the vehicle replays
  the first answer instead of acting twice), wait through IN_PROGRESS, and return a `CommandOutcome` carrying the
  result and the vehicle's reason (the STATUSTEXT it sends with a refusal).
- `stats`: link health: heartbeat age, packets received and lost (from MAVLink sequence numbers), message rates.
"""
from __future__ import annotations

import math
import time
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass, field

from pymavlink import mavutil

from flightstack.link.api import RESULT_NAMES
from flightstack.link.dialect import mavlink as dialect
from params.mavlink.statustext import TextAssembler, statustext_text

GCS_SYSID = 255
# what a signing client still reads unsigned (MAVProxy's allow-list, plus the HEARTBEAT that names the vehicle)
UNSIGNED_OK = frozenset((dialect.MAVLINK_MSG_ID_HEARTBEAT, dialect.MAVLINK_MSG_ID_RADIO_STATUS, 166))  # 166 RADIO
GCS_COMPID = 190                  # MAV_COMP_ID_MISSIONPLANNER, as QGC and MAVSDK identify
HEARTBEAT_PERIOD_S = 1.0
ACK_TIMEOUT_S = 1.0               # per attempt (MAVProxy and pymavlink re-send after about a second)
ATTEMPTS = 3
IN_PROGRESS_TIMEOUT_S = 30.0      # how long a long-running command may report IN_PROGRESS
REASON_WAIT_S = 0.4               # after a refusal ACK: time for the vehicle's STATUSTEXT with the reason
RATE_WINDOW_S = 5.0

MAV_TYPE_GCS = dialect.MAV_TYPE_GCS
MAV_AUTOPILOT_INVALID = dialect.MAV_AUTOPILOT_INVALID
NOT_VEHICLE_TYPES = {dialect.MAV_TYPE_GCS, dialect.MAV_TYPE_GIMBAL, dialect.MAV_TYPE_ADSB,
                     dialect.MAV_TYPE_ONBOARD_CONTROLLER}
SEVERITY_NAMES = ("EMERGENCY", "ALERT", "CRITICAL", "ERROR", "WARNING", "NOTICE", "INFO", "DEBUG")
ACCEPTED = dialect.MAV_RESULT_ACCEPTED
IN_PROGRESS = dialect.MAV_RESULT_IN_PROGRESS


class GcsError(Exception):
    """A link or protocol failure for the operator: no vehicle, timeout, bad URL."""


@contextmanager
def dragon_dialect():
    """Build mavutil parsers from the DRAGON dialect without leaving mavutil's module global changed (a connection
    keeps the parser it was built with; other users of mavutil in the same process keep theirs)."""
    saved = mavutil.mavlink
    mavutil.mavlink = dialect
    try:
        yield
    finally:
        mavutil.mavlink = saved


def command_name(command: int) -> str:
    entry = dialect.enums["MAV_CMD"].get(int(command)) if "MAV_CMD" in dialect.enums else None
    return entry.name if entry is not None else f"MAV_CMD({command})"


def result_name(result: int | None) -> str:
    return "NO_ANSWER" if result is None else RESULT_NAMES.get(int(result), f"MAV_RESULT({result})")


def check_url(url: str) -> str:
    """`url` if it is a link URL the tools accept; GcsError naming the accepted forms otherwise."""
    text = str(url).strip()
    scheme, sep, rest = text.partition(":")
    host, sep2, port = rest.rpartition(":")
    if not sep or scheme not in ("udpin", "udpout", "udp", "tcp", "tcpin") or not sep2 or not host \
            or not port.isdigit() or not 0 < int(port) < 65536:
        raise GcsError(f"link URL {url!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or "
                       f"tcpin:HOST:PORT (e.g. udpout:127.0.0.1:14550 for a vehicle listening on UDP 14550)")
    return text


@dataclass
class CommandOutcome:
    """What became of one command: the final MAV_RESULT (None: no answer), the vehicle's reason text if it sent
    one, and how many times it was sent."""

    command: int
    result: int | None
    attempts: int
    elapsed_s: float
    text: str | None = None
    progress: list[int] = field(default_factory=list)   # IN_PROGRESS percentages seen

    @property
    def ok(self) -> bool:
        return self.result == ACCEPTED

    @property
    def name(self) -> str:
        return command_name(self.command)

    @property
    def result_name(self) -> str:
        return result_name(self.result)

    def as_dict(self) -> dict:
        return {"command": self.name, "command_id": self.command, "result": self.result_name, "ok": self.ok,
                "text": self.text, "attempts": self.attempts, "elapsed_s": round(self.elapsed_s, 3)}


class LinkStats:
    """Link health from what the vehicle sends: packets received and lost (gaps in its MAVLink sequence numbers),
    per-message rates and heartbeat age, over the whole session and over the last RATE_WINDOW_S seconds.

    The vehicle numbers each link's packets with a sequence of its own (MAVLink's per-channel sequence), so 'lost'
    counts what the vehicle sent on this link and this link dropped; replies to other ground stations are not
    gaps here. Sequences are tracked per source (system, component)."""

    def __init__(self, clock=time.monotonic) -> None:
        self.clock = clock
        self.received = 0
        self.lost = 0
        self._last_seq: dict[tuple[int, int], int] = {}
        self._events: deque[tuple[float, str, int]] = deque()   # (time, type, lost before it)
        self.last_heartbeat_t: float | None = None
        self.started_t = clock()

    def feed(self, msg, now: float | None = None) -> None:
        now = self.clock() if now is None else now
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        seq = msg.get_seq()
        gap = 0
        last = self._last_seq.get(src)
        if last is not None:
            gap = (seq - last - 1) % 256
            # a 255-gap is a duplicate or reordering, not 255 losses
            gap = 0 if gap == 255 else gap
        self._last_seq[src] = seq
        self.received += 1
        self.lost += gap
        self._events.append((now, msg.get_type(), gap))
        if msg.get_type() == "HEARTBEAT":
            self.last_heartbeat_t = now
        self._trim(now)

    def _trim(self, now: float) -> None:
        while self._events and self._events[0][0] < now - RATE_WINDOW_S:
            self._events.popleft()

    def heartbeat_age_s(self, now: float | None = None) -> float | None:
        now = self.clock() if now is None else now
        return None if self.last_heartbeat_t is None else max(0.0, now - self.last_heartbeat_t)

    def summary(self, now: float | None = None) -> dict:
        now = self.clock() if now is None else now
        self._trim(now)
        span = max(1e-3, min(RATE_WINDOW_S, now - self.started_t))
        counts: dict[str, int] = {}
        lost_recent = 0
        for _, mtype, gap in self._events:
            counts[mtype] = counts.get(mtype, 0) + 1
            lost_recent += gap
        recent = len(self._events)
        total = self.received + self.lost
        age = self.heartbeat_age_s(now)
        return {
            "received": self.received,
            "lost": self.lost,
            "loss_pct": round(100.0 * self.lost / total, 3) if total else 0.0,
            "recent_loss_pct": round(100.0 * lost_recent / (recent + lost_recent), 3) if recent else 0.0,
            "rate_msgs_per_s": round(recent / span, 1),
            "heartbeat_age_s": None if age is None else round(age, 3),
            "rates_hz": {k: round(v / span, 2) for k, v in sorted(counts.items())},
        }


class GcsClient:
    """Ground-station side of one MAVLink link (see the module docstring)."""

    def __init__(self, url: str, *, sysid: int = GCS_SYSID, compid: int = GCS_COMPID,
                 target_system: int | None = None, target_component: int | None = None,
                 send_heartbeats: bool = True, signing_key: bytes | None = None) -> None:
        self.url = check_url(url)
        for label, v in (("sysid", sysid), ("compid", compid)):
            if not 1 <= int(v) <= 255:
                raise GcsError(f"ground station {label} {v} must be 1..255")
        try:
            with dragon_dialect():
                self.conn = mavutil.mavlink_connection(self.url, source_system=int(sysid),
                                                       source_component=int(compid), retries=1)
        except (OSError, ValueError) as e:
            raise GcsError(f"cannot open {self.url}: {getattr(e, 'strerror', None) or e}") from None
        self.mav = self.conn.mav
        self.signing = signing_key is not None
        if self.signing:
            # pymavlink's signing (mavutil.setup_signing): sign everything; of the vehicle's packets accept
            # unsigned only HEARTBEAT (so a vehicle without the key is recognised and named) and radio status
            self.conn.setup_signing(bytes(signing_key), sign_outgoing=True,
                                    allow_unsigned_callback=lambda mav, msg_id: msg_id in UNSIGNED_OK)
        self.sysid, self.compid = int(sysid), int(compid)
        self.target_system = target_system
        self.target_component = target_component
        self.send_heartbeats = send_heartbeats
        self.stats = LinkStats()
        self.vehicle_heartbeat = None        # last HEARTBEAT of the target vehicle
        self._observers: list = []
        self._pending: deque = deque()       # received and observed, not yet returned by poll()
        self._texts = TextAssembler()
        self._next_heartbeat = 0.0
        self._closed = False

    # ------------------------------------------------------------------ plumbing
    def add_observer(self, fn) -> None:
        """Call `fn(msg)` for every message received from the vehicle (in arrival order)."""
        self._observers.append(fn)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            try:
                self.conn.close()
            except OSError:
                pass

    def __enter__(self) -> "GcsClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def target(self) -> tuple[int, int]:
        return (self.target_system or 1, self.target_component or 1)

    def _heartbeat_if_due(self) -> None:
        now = time.monotonic()
        if self.send_heartbeats and now >= self._next_heartbeat:
            self._next_heartbeat = now + HEARTBEAT_PERIOD_S
            self.mav.heartbeat_send(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, dialect.MAV_STATE_ACTIVE)

    def _from_vehicle(self, msg) -> bool:
        if self.target_system is None:
            return True
        return msg.get_srcSystem() == self.target_system and (
            self.target_component is None or msg.get_srcComponent() == self.target_component)

    def _for_us(self, msg) -> bool:
        """Messages with target fields addressed to us or broadcast (others are replies to another GCS)."""
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.sysid) and tc in (0, self.compid)

    def _drain(self) -> list:
        out = []
        for _ in range(100000):   # bounded: a flood cannot keep us here forever
            try:
                msg = self.conn.recv_msg()
            except (OSError, ConnectionError) as e:
                raise GcsError(f"link {self.url} failed: {e}") from None
            if msg is None:
                break
            if msg.get_msgId() < 0 or not self._from_vehicle(msg):
                continue
            if msg.get_srcSystem() == self.sysid and msg.get_srcComponent() == self.compid:
                continue  # our own packets echoed (e.g. a udpin shared with another tool)
            self.stats.feed(msg)
            if msg.get_type() == "STATUSTEXT":
                msg = self._texts.feed(msg)
                if msg is None:
                    continue
            if msg.get_type() == "HEARTBEAT" and self._is_vehicle_heartbeat(msg):
                self.vehicle_heartbeat = msg
            for fn in self._observers:
                fn(msg)
            out.append(msg)
        return out

    def poll(self, timeout: float = 0.0) -> list:
        """All messages that have arrived, waiting up to `timeout` seconds for the first one."""
        self._heartbeat_if_due()
        msgs = list(self._pending) + self._drain()
        self._pending.clear()
        if msgs or timeout <= 0:
            return msgs
        deadline = time.monotonic() + timeout
        while not msgs:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            self.conn.select(min(remaining, 0.05))
            self._heartbeat_if_due()
            msgs = self._drain()
        return msgs

    def wait_for(self, predicate, timeout: float):
        """First message received within `timeout` s for which `predicate(msg)` holds, else None."""
        deadline = time.monotonic() + max(0.0, timeout)
        while True:
            remaining = deadline - time.monotonic()
            msgs = self.poll(max(0.0, min(remaining, 0.05)))
            for i, msg in enumerate(msgs):
                if predicate(msg):
                    # what came after the match stays for the next poll (e.g. the STATUSTEXT behind an ACK)
                    self._pending.extendleft(reversed(msgs[i + 1:]))
                    return msg
            if remaining <= 0:
                return None

    def collect(self, duration: float) -> list:
        """Everything received during `duration` seconds."""
        out = []
        deadline = time.monotonic() + max(0.0, duration)
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return out + self.poll(0.0)
            out += self.poll(min(remaining, 0.05))

    # ------------------------------------------------------------------ connection
    def _is_vehicle_heartbeat(self, msg) -> bool:
        if msg.type in NOT_VEHICLE_TYPES or msg.autopilot == MAV_AUTOPILOT_INVALID:
            return False
        if self.target_system is not None and msg.get_srcSystem() != self.target_system:
            return False
        if self.target_component is not None and msg.get_srcComponent() != self.target_component:
            return False
        return True

    def connect(self, timeout: float = 5.0):
        """Wait for the vehicle's HEARTBEAT and lock onto its sysid/compid; GcsError if none comes in time."""
        deadline = time.monotonic() + timeout
        next_request = 0.0
        while True:
            now = time.monotonic()
            if now >= next_request:
                # announce ourselves (a udpin vehicle learns our address from it) and ask for a heartbeat at once
                self._next_heartbeat = 0.0
                self._heartbeat_if_due()
                ts, tc = self.target_system or 0, self.target_component or 0
                self.mav.command_long_send(ts, tc, dialect.MAV_CMD_REQUEST_MESSAGE, 0,
                                           dialect.MAVLINK_MSG_ID_HEARTBEAT, 0, 0, 0, 0, 0, 0)
                next_request = now + 0.5
            for msg in self.poll(max(0.0, min(deadline - now, 0.05))):
                if msg.get_type() == "HEARTBEAT" and self._is_vehicle_heartbeat(msg):
                    if self.signing and not getattr(msg, "_signed", False):
                        raise GcsError(f"the vehicle's HEARTBEAT on {self.url} is not signed with this --key "
                                       "(another key, or the vehicle has none: start it with --key FILE)")
                    self.target_system = msg.get_srcSystem()
                    self.target_component = msg.get_srcComponent()
                    self.vehicle_heartbeat = msg
                    return msg
            if time.monotonic() >= deadline:
                raise GcsError(f"no vehicle HEARTBEAT on {self.url} within {timeout:g} s "
                               f"(is the vehicle running, and is the URL the ground-station side of its link?)")

    # ------------------------------------------------------------------ commands
    def _await_ack(self, command: int, timeout: float, texts: list):
        """COMMAND_ACK for `command` addressed to us within `timeout` s (collecting STATUSTEXTs), else None."""
        def match(msg):
            if msg.get_type() == "STATUSTEXT":
                texts.append(msg)
                return False
            return msg.get_type() == "COMMAND_ACK" and msg.command == command and self._for_us(msg)
        return self.wait_for(match, timeout)

    def _run_command(self, command: int, send, *, timeout: float, attempts: int, reason_prefixes=()) -> CommandOutcome:
        if attempts < 1:
            raise GcsError("attempts must be at least 1")
        start = time.monotonic()
        texts: list = []
        ack = None
        sent = 0
        progress: list[int] = []
        while sent < attempts:
            send(sent)
            sent += 1
            ack = self._await_ack(command, timeout, texts)
            if ack is not None:
                break
        if ack is not None and ack.result == IN_PROGRESS:
            deadline = time.monotonic() + IN_PROGRESS_TIMEOUT_S
            while ack is not None and ack.result == IN_PROGRESS:
                progress.append(int(ack.progress))
                ack = self._await_ack(command, max(0.0, deadline - time.monotonic()), texts)
        result = None if ack is None else int(ack.result)
        if result is not None and result != ACCEPTED:
            # the vehicle explains a refusal in a STATUSTEXT sent right after the ACK
            # (wait for the command's own text, the first prefix; any warning will do when it has none)
            end = time.monotonic() + REASON_WAIT_S
            while time.monotonic() < end and not _has_own_reason(texts, reason_prefixes):
                for msg in self.poll(0.05):
                    if msg.get_type() == "STATUSTEXT":
                        texts.append(msg)
        return CommandOutcome(command, result, sent, time.monotonic() - start,
                              _reason(texts, reason_prefixes) if result != ACCEPTED else None, progress)

    def command_long(self, command: int, *params: float, timeout: float = ACK_TIMEOUT_S, attempts: int = ATTEMPTS,
                     reason_prefixes=()) -> CommandOutcome:
        """COMMAND_LONG to the vehicle; see the module docstring."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        if len(p) != 7:
            raise GcsError(f"{command_name(command)}: at most 7 parameters")
        ts, tc = self.target

        def send(confirmation):
            self.mav.command_long_send(ts, tc, command, confirmation, *p)
        return self._run_command(command, send, timeout=timeout, attempts=attempts, reason_prefixes=reason_prefixes)

    def command_int(self, command: int, frame: int, p1: float, p2: float, p3: float, p4: float, x: int, y: int,
                    z: float, *, timeout: float = ACK_TIMEOUT_S, attempts: int = ATTEMPTS,
                    reason_prefixes=()) -> CommandOutcome:
        """COMMAND_INT (re-sent unchanged: the message has no confirmation counter, so only idempotent commands
        should go this way)."""
        ts, tc = self.target

        def send(_):
            self.mav.command_int_send(ts, tc, frame, command, 0, 0, p1, p2, p3, p4, int(x), int(y), float(z))
        return self._run_command(command, send, timeout=timeout, attempts=attempts, reason_prefixes=reason_prefixes)

    def transform_request(self, pose: str, duration: float, *, timeout: float = ACK_TIMEOUT_S,
                          attempts: int = ATTEMPTS) -> CommandOutcome:
        """DRAGON_TRANSFORM_REQUEST by pose name, ACKed as MAV_CMD_DRAGON_TRANSFORM.

        The message has no confirmation counter, so a re-sent request after a lost ACK reaches a vehicle that is
        already transforming and is answered TEMPORARILY_REJECTED. When that happens and the vehicle's HEARTBEAT
        shows it transforming since our first request, the first one was accepted and this returns ACCEPTED."""
        ts, tc = self.target
        name = pose.encode("ascii")
        if len(name) > 16:
            raise GcsError(f"pose name {pose!r} is longer than 16 characters")
        saw_transform = []

        def watch(msg):
            if msg.get_type() == "HEARTBEAT" and self._is_vehicle_heartbeat(msg) and msg.custom_mode == 4:
                saw_transform.append(True)

        def send(_):
            self.mav.dragon_transform_request_send(ts, tc, name, float(duration))

        self.add_observer(watch)
        try:
            out = self._run_command(dialect.MAV_CMD_DRAGON_TRANSFORM, send, timeout=timeout, attempts=attempts,
                                    reason_prefixes=("Transform",))
        finally:
            self._observers.remove(watch)
        if out.attempts > 1 and out.result == dialect.MAV_RESULT_TEMPORARILY_REJECTED and saw_transform:
            out.result = ACCEPTED
            out.text = "accepted by the first request (its ACK was lost; the vehicle is transforming)"
        return out


def _has_own_reason(texts: list, prefixes) -> bool:
    """A warning starting with the command's own prefix (the first) has arrived; without prefixes, any warning."""
    warnings = [statustext_text(t) for t in texts if t.severity <= 4]
    if not prefixes:
        return bool(warnings)
    return any(text.startswith(prefixes[0]) for text in warnings)


def _reason(texts: list, prefixes) -> str | None:
    """The vehicle's explanation among the STATUSTEXTs: a WARNING or worse, preferring one whose text starts with
    the earliest of `prefixes` (e.g. 'Arm' before 'PreArm' for MAV_CMD_COMPONENT_ARM_DISARM): the periodic
    'PreArm: ...' announcements may arrive around any refusal and must not mask the command's own reason."""
    warnings = [statustext_text(t) for t in texts if t.severity <= 4]
    for p in prefixes:
        for text in warnings:
            if text.startswith(p):
                return text
    return warnings[0] if warnings else None


def severity_name(severity: int) -> str:
    return SEVERITY_NAMES[severity] if 0 <= int(severity) < len(SEVERITY_NAMES) else str(severity)


def finite_or_none(value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None
