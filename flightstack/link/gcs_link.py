"""GcsLink: the vehicle's MAVLink endpoint towards ground stations, serviced by the control loop between ticks.

`service(now_s, telemetry)` drains every transport without blocking, dispatches what arrived (commands, parameter
protocol, FTP NAK, TIMESYNC, PING, missions), and sends what is due: HEARTBEAT at 1 Hz, the telemetry streams at
their intervals, a few values of any parameter list stream, and queued STATUSTEXT. Replies go to the link and peer
a request came from; telemetry, PARAM_SET echoes and STATUSTEXT go to every link. Every packet in or out is
recorded in the .tlog by a writer thread. No other thread touches the handler or controller state.

Every link has its own packet sequence (MAVLink numbers packets per channel), so a ground station sees a gap in
`seq` only for a packet lost on its own link; telemetry payloads are packed once and framed per link.

Who may do what (checked here, before anything reaches a handler or the commander):
- signing (signing.py): with a key, every packet sent is signed; a received packet with a wrong or replayed
  signature is dropped, and with LINK_SIGN_REQ = 1 so is every unsigned one, except HEARTBEAT, RADIO and
  RADIO_STATUS (a radio modem injects those unsigned); SETUP_SIGNING sets, changes or clears the key;
- SYSID_ENFORCE = 1: commands, setpoints, PARAM_SET and SETUP_SIGNING only from system id SYSID_MYGCS; others get
  a DENIED COMMAND_ACK or a PARAM_ERROR (PERMISSION_DENIED) and change nothing;
- the telemetry peer table of a udpin link keeps the configured GCS (SYSID_MYGCS, and signed when signing is on)
  however many other senders appear.
Each refusal is counted and announced by a STATUSTEXT at most every REFUSAL_TEXT_INTERVAL_S per kind.
"""
from __future__ import annotations

import logging
from importlib import metadata

from params.mavlink.wire import Packer, message_payload

from .api import CommandHandler
from .commands import Command, CommandDispatcher
from .dialect import PacketEncoder, mavlink as m
from .encode import DEFAULT_STREAM_HZ, TELEMETRY_ENCODERS, encode_autopilot_version, encode_heartbeat, encode_sys_status
from .mission_protocol import MissionService
from .modes import VEHICLE_MAV_TYPE
from .param_protocol import ParamService
from .signing import LinkSigning
from .statustext import SEVERITY_WARNING, StatusTextQueue
from .streams import StreamSchedule
from .telemetry import VehicleTelemetry
from .tlog import TlogWriter
from .transport import Transport, open_transport

log = logging.getLogger(__name__)

HEARTBEAT_PERIOD_S = 1.0
PREARM_REPEAT_S = 30.0               # re-announce failing pre-arm checks while disarmed, like ArduPilot
MAV_TYPE_GCS = 6
FTP_OP_ACK, FTP_OP_NAK = 128, 129
FTP_ERR_UNKNOWN_COMMAND = 7
REFUSAL_TEXT_INTERVAL_S = 5.0
# read even unsigned while signing is required (MAVProxy's allow-list plus HEARTBEAT, which changes nothing)
UNSIGNED_ALLOWED = frozenset((m.MAVLINK_MSG_ID_HEARTBEAT, m.MAVLINK_MSG_ID_RADIO_STATUS, 166))  # 166 = RADIO
# messages that command the vehicle or change its state: only from the configured GCS (SYSID_ENFORCE)
GCS_ONLY = frozenset(("COMMAND_LONG", "COMMAND_INT", "SET_MODE", "PARAM_SET", "DRAGON_TRANSFORM_REQUEST",
                      "SET_POSITION_TARGET_LOCAL_NED", "SETUP_SIGNING"))


def _package_version() -> tuple[int, int, int]:
    """(major, minor, patch) of the installed dragon-flightstack package, (0, 0, 0) when not installed."""
    try:
        parts = metadata.version("dragon-flightstack").split(".")
        return tuple((int(p) if p.isdigit() else 0) for p in (parts + ["0", "0", "0"])[:3])
    except (metadata.PackageNotFoundError, ValueError):
        return (0, 0, 0)


def ftp_nak_payload(request: bytes | list[int]) -> list[int] | None:
    """The 251-byte FILE_TRANSFER_PROTOCOL payload that NAKs `request` with ERR_UnknownCommand, or None if the
    request is itself a reply (ACK/NAK) or too short to be one. This vehicle has no MAVLink-FTP server; an immediate
    NAK makes MAVProxy fall back to PARAM_REQUEST_LIST at once instead of timing out."""
    req = bytes(bytearray(request))
    if len(req) < 12:
        return None
    seq = req[0] | (req[1] << 8)
    session, opcode = req[2], req[3]
    if opcode in (FTP_OP_ACK, FTP_OP_NAK):
        return None
    nxt = (seq + 1) & 0xFFFF
    header = [nxt & 0xFF, nxt >> 8, session, FTP_OP_NAK, 1, opcode, 0, 0, 0, 0, 0, 0]
    return header + [FTP_ERR_UNKNOWN_COMMAND] + [0] * (251 - 13)


# the streams whose default rate a parameter sets (the parameter descriptions name them)
RATE_PARAM_STREAMS = {
    "TELEM_RATE_HZ": (m.MAVLINK_MSG_ID_ATTITUDE, m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
                      m.MAVLINK_MSG_ID_LOCAL_POSITION_NED, m.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS,
                      m.MAVLINK_MSG_ID_DRAGON_JOINT_STATUS),
    "TELEM_STAT_HZ": (m.MAVLINK_MSG_ID_DRAGON_CONTROL_STATUS, m.MAVLINK_MSG_ID_DRAGON_WRENCH_ESTIMATE,
                      m.MAVLINK_MSG_ID_DRAGON_GRASP_STATUS, m.MAVLINK_MSG_ID_DRAGON_MANIPULATION_STATUS),
}


class GcsLink:
    """MAVLink vehicle endpoint (sysid/compid, default 1/1) on one or more links; see the module docstring.

    `urls`: link URLs (see transport.py) or open Transport objects. `stream_hz` overrides default rates per
    message id (0 = on request only). `mav_type` is the HEARTBEAT type (MAV_TYPE_GENERIC_MULTIROTOR by default,
    see modes.py). Raises ValueError for bad arguments and OSError if a port cannot be opened (nothing stays open).
    """

    def __init__(self, urls, registry, handler: CommandHandler, *, sysid: int = 1, compid: int = 1,
                 tlog_path=None, mav_type: int = VEHICLE_MAV_TYPE, stream_hz: dict[int, float] | None = None,
                 param_rate_hz: float = 200.0, announce_prearm: bool = True,
                 sw_version: tuple[int, int, int] | None = None, uid: int = 0,
                 signing_key: bytes | None = None) -> None:
        if isinstance(urls, str):
            urls = [urls]
        if not urls:
            raise ValueError("GcsLink needs at least one link URL")
        for name, value in (("sysid", sysid), ("compid", compid)):
            if not isinstance(value, int) or not 1 <= value <= 255:
                raise ValueError(f"GcsLink {name} {value!r} must be 1..255")
        unknown = set(stream_hz or {}) - set(TELEMETRY_ENCODERS)
        if unknown:
            raise ValueError(f"GcsLink stream_hz: message ids {sorted(unknown)} cannot be streamed")
        self.sysid, self.compid, self.mav_type = sysid, compid, mav_type
        self.signing = LinkSigning(signing_key)     # ValueError for a key that is not 32 bytes
        self._encoder = PacketEncoder(sysid, compid)
        self.mav = self._encoder.mav
        self._packers: dict[int, Packer] = {}      # MAVLink sequence numbers are per link (channel)
        self.transports: list[Transport] = []
        try:
            for url in urls:
                self.transports.append(url if isinstance(url, Transport) else open_transport(url))
            self.tlog = TlogWriter(tlog_path) if tlog_path else None
        except (OSError, ValueError):
            self._close_transports()
            raise
        self.telemetry = VehicleTelemetry()
        self.schedule = StreamSchedule({**DEFAULT_STREAM_HZ, **(stream_hz or {})})
        self.registry = registry
        self._rate_groups = {name: [mid for mid in ids if mid not in (stream_hz or {})]    # explicit rates win
                             for name, ids in RATE_PARAM_STREAMS.items() if name in registry}
        self._rates_version = None
        self._apply_rate_params()
        self.texts = StatusTextQueue()
        self.params = ParamService(self.mav, registry, self, rate_hz=param_rate_hz)
        self.commands = CommandDispatcher(self.mav, handler, self, self.schedule, self._build_message,
                                          lambda: list(self.telemetry.prearm_reasons))
        self.missions = MissionService(self.mav, handler, self)
        self.announce_prearm = announce_prearm
        self.sw_version = sw_version or _package_version()
        self.uid = uid
        self.last_gcs_heartbeat_s: float | None = None   # vehicle clock time of the last GCS HEARTBEAT
        self.rx_messages = 0
        self.rx_ignored = 0          # valid packets not for us (other target, our own echo)
        self.handler_errors = 0
        self.rx_bad_signature = 0    # wrong key, mangled or replayed signature: dropped
        self.rx_unsigned_refused = 0  # unsigned while LINK_SIGN_REQ = 1: dropped
        self.rx_not_gcs = 0          # commands / writes from another system id than SYSID_MYGCS: refused
        self._refusal_said: dict[str, float] = {}
        self._verdict = "unsigned"
        self._next_heartbeat_s: float | None = None
        self._sent_mode: int | None = None
        self._prearm_said: tuple[frozenset, float] | None = None
        self._encode_failed: set[int] = set()
        self._closed = False
        self._refresh = None          # service()'s telemetry refresh, until it has been called
        self._dispatch = {
            "HEARTBEAT": self._on_heartbeat,
            "PARAM_REQUEST_LIST": lambda r, msg, now: self.params.handle_request_list(r, msg),
            "PARAM_REQUEST_READ": lambda r, msg, now: self.params.handle_request_read(r, msg),
            "PARAM_SET": lambda r, msg, now: self.params.handle_set(r, msg),
            "COMMAND_LONG": lambda r, msg, now: self.commands.handle_command(r, Command.from_long(msg), now),
            "COMMAND_INT": lambda r, msg, now: self.commands.handle_command(r, Command.from_int(msg), now),
            "SET_MODE": lambda r, msg, now: self.commands.handle_set_mode_message(r, msg),
            "DRAGON_TRANSFORM_REQUEST": lambda r, msg, now: self.commands.handle_transform_request(r, msg),
            "SET_POSITION_TARGET_LOCAL_NED": lambda r, msg, now: self.commands.handle_position_target(r, msg, now),
            "MISSION_REQUEST_LIST": self.missions.handle_request_list,
            "MISSION_COUNT": self.missions.handle_count,
            "MISSION_ITEM_INT": lambda r, msg, now: self.missions.handle_item(r, msg, now, True),
            "MISSION_ITEM": lambda r, msg, now: self.missions.handle_item(r, msg, now, False),
            "MISSION_REQUEST_INT": lambda r, msg, now: self.missions.handle_request(r, msg, now, True),
            "MISSION_REQUEST": lambda r, msg, now: self.missions.handle_request(r, msg, now, False),
            "MISSION_ACK": self.missions.handle_ack,
            "MISSION_CLEAR_ALL": self.missions.handle_clear_all,
            "MISSION_SET_CURRENT": self.missions.handle_set_current,
            "FILE_TRANSFER_PROTOCOL": self._on_ftp,
            "TIMESYNC": self._on_timesync,
            "PING": self._on_ping,
            "SETUP_SIGNING": self._on_setup_signing,
            # REQUEST_DATA_STREAM (MAVProxy sends ALL at 4 Hz every ~15 s) is deliberately ignored: our rates are
            # set per message with SET_MESSAGE_INTERVAL, and the legacy request would throttle everything to 4 Hz
        }

    # ------------------------------------------------------------------ public API
    def service(self, now_s: float, telemetry: VehicleTelemetry | None = None, refresh=None) -> None:
        """Handle all pending input and send what is due at vehicle time `now_s`; never blocks, never raises
        because of what a ground station sent.

        `refresh`, if given, completes the telemetry snapshot and is called at most once, just before the first
        thing of this call that reads more of it than the mode, arming, pre-arm and mission fields (a message
        to handle, the heartbeat, a telemetry message to encode); most ticks need none of that, and filling the
        whole snapshot every tick cost the loop ~20-40 us (issue 11 item 4)."""
        if self._closed:
            return
        if telemetry is not None:
            self.telemetry = telemetry
        self._refresh = refresh
        try:
            self._service(now_s)
        finally:
            self._refresh = None

    def _fresh(self) -> None:
        """The telemetry snapshot complete (see `service`'s `refresh`)."""
        refresh = self._refresh
        if refresh is not None:
            self._refresh = None
            refresh()

    def _service(self, now_s: float) -> None:
        if self.registry.version != self._rates_version:
            self._apply_rate_params()
        for transport in self.transports:
            for peer, msg in transport.receive():
                self._record(msg.get_msgbuf())
                self._handle((transport, peer), msg, now_s)
        self._send_heartbeat_if_due(now_s)
        if self.telemetry.custom_mode != self._sent_mode:     # CURRENT_MODE at every mode change (standard modes)
            if self._sent_mode is not None:
                msg = self._encode(m.MAVLINK_MSG_ID_CURRENT_MODE)
                if msg is not None:
                    self.broadcast(msg)
            self._sent_mode = self.telemetry.custom_mode
        for msg_id in self.schedule.due(now_s):
            msg = self._encode(msg_id)
            if msg is not None:
                self.broadcast(msg)
        self.params.service(now_s)
        self.missions.service(now_s, self.telemetry)
        if self.announce_prearm:
            self._announce_prearm(now_s)
        for chunk in self.texts.due(now_s):
            self.broadcast(self.mav.statustext_encode(chunk.severity, chunk.text, chunk.id, chunk.chunk_seq))

    def statustext(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT for every ground station (thread-safe; ValueError for a bad severity or empty text)."""
        self.texts.push(severity, text)

    def local_addresses(self) -> list[tuple[str, int]]:
        """(host, port) each transport is bound to, in URL order (useful with port 0)."""
        return [t.local_address() for t in self.transports]

    def close(self) -> None:
        """Close every transport and flush the .tlog (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._close_transports()
        if self.tlog is not None:
            self.tlog.close()

    def __enter__(self) -> "GcsLink":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ Outbox (used by the protocol handlers)
    def _packer(self, transport) -> Packer:
        packer = self._packers.get(id(transport))
        if packer is None:
            packer = self._packers[id(transport)] = Packer(self.sysid, self.compid)
        return packer

    def reply(self, route, msg) -> None:
        """Send `msg` to the transport and peer a request came from."""
        transport, peer = route
        data = self.signing.sign(self._packer(transport).pack_message(msg))
        self._record(data)
        transport.send(data, peer)

    def broadcast(self, msg) -> None:
        """Send `msg` to every peer of every transport: the payload packed once, framed with each link's own
        sequence number (so a ground station's loss figure counts only what was sent on its link), and signed per
        link when a key is set."""
        msg_id, payload = message_payload(msg)
        for k, transport in enumerate(self.transports):
            data = self.signing.sign(self._packer(transport).frame(msg_id, payload))
            if k == 0:
                self._record(data)
            transport.send(data)

    # ------------------------------------------------------------------ input
    def _handle(self, route, msg, now_s: float) -> None:
        self._fresh()
        if not self._for_us(msg):
            self.rx_ignored += 1
            return
        verdict = self._authenticate(msg, now_s)
        if verdict is None:
            return
        self.rx_messages += 1
        mtype = msg.get_type()
        from_gcs = msg.get_srcSystem() == self._param("SYSID_MYGCS", 255)
        route[0].note_peer(route[1], from_gcs and (verdict == "good" or not self.signing.active))
        fn = self._dispatch.get(mtype)
        if fn is None:
            return
        try:
            if mtype in GCS_ONLY and not from_gcs and self._param("SYSID_ENFORCE", 0):
                self._refuse_not_gcs(route, msg, now_s)
                return
            self._verdict = verdict     # of the message being handled (SETUP_SIGNING reads it)
            fn(route, msg, now_s)
        except Exception:  # hostile or odd input must never reach the control loop as an exception
            self.handler_errors += 1
            log.exception("GCS link: error handling %s", msg.get_type())

    def _param(self, name: str, default: float) -> int:
        return int(self.registry.get(name)) if name in self.registry else int(default)

    def _authenticate(self, msg, now_s: float) -> str | None:
        """The signing verdict of an accepted packet ('good', or 'unsigned'), None (counted) if it is refused."""
        if not self.signing.active:
            return "unsigned"
        verdict = self.signing.verify(bytes(msg.get_msgbuf()))
        if verdict == "good" or msg.get_msgId() in UNSIGNED_ALLOWED:
            return verdict
        if verdict == "unsigned" and not self._param("LINK_SIGN_REQ", 1):
            return verdict
        if verdict == "unsigned":
            self.rx_unsigned_refused += 1
            self._say_refusal("unsigned", now_s, f"Link: unsigned {msg.get_type()} refused")
        else:
            self.rx_bad_signature += 1
            self._say_refusal("badsig", now_s, f"Link: {'replayed' if verdict == 'replay' else 'bad'} signature"
                              f" on {msg.get_type()}")
        return None

    def _refuse_not_gcs(self, route, msg, now_s: float) -> None:
        """A command or write from another system id than SYSID_MYGCS: DENIED / PERMISSION_DENIED, no change."""
        self.rx_not_gcs += 1
        src, comp, mtype = msg.get_srcSystem(), msg.get_srcComponent(), msg.get_type()
        if mtype in ("COMMAND_LONG", "COMMAND_INT"):
            self.reply(route, self.mav.command_ack_encode(int(msg.command) & 0xFFFF, m.MAV_RESULT_DENIED, 0, 0,
                                                          src, comp))
        elif mtype == "SET_MODE":
            self.reply(route, self.mav.command_ack_encode(m.MAVLINK_MSG_ID_SET_MODE, m.MAV_RESULT_DENIED, 0, 0,
                                                          src, comp))
        elif mtype == "DRAGON_TRANSFORM_REQUEST":
            self.reply(route, self.mav.command_ack_encode(m.MAV_CMD_DRAGON_TRANSFORM, m.MAV_RESULT_DENIED, 0, 0,
                                                          src, comp))
        elif mtype == "PARAM_SET":
            self.params.refuse_set(route, msg)
        self._say_refusal("not_gcs", now_s, f"Link: {mtype} from sys {src} refused")

    def _say_refusal(self, kind: str, now_s: float, text: str) -> None:
        last = self._refusal_said.get(kind)
        if last is None or not 0 <= now_s - last < REFUSAL_TEXT_INTERVAL_S:
            self._refusal_said[kind] = now_s
            self.texts.push(SEVERITY_WARNING, text)

    def _on_setup_signing(self, route, msg, now_s: float) -> None:
        """SETUP_SIGNING (from SYSID_MYGCS, checked before): a first key only while disarmed; a change of key, or
        all zeros to switch signing off, only when signed with the current key."""
        if self.signing.active and self._verdict != "good":
            self._say_refusal("setup", now_s, "Link: SETUP_SIGNING refused: not signed")
            return
        if not self.signing.active and self.telemetry.armed:
            self._say_refusal("setup", now_s, "Link: SETUP_SIGNING refused while armed")
            return
        key = bytes(bytearray(msg.secret_key))
        self.signing.set_key(key, int(msg.initial_timestamp))
        self.texts.push(SEVERITY_WARNING, "Link: signing key set" if self.signing.active
                        else "Link: signing disabled")

    def _for_us(self, msg) -> bool:
        """Not our own echo, and addressed to us or broadcast (0) where the message has target fields."""
        if msg.get_srcSystem() == self.sysid and msg.get_srcComponent() == self.compid:
            return False
        target_system = getattr(msg, "target_system", 0)
        target_component = getattr(msg, "target_component", 0)
        return target_system in (0, self.sysid) and target_component in (0, self.compid)

    def _on_heartbeat(self, route, msg, now_s: float) -> None:
        if msg.type == MAV_TYPE_GCS:
            self.last_gcs_heartbeat_s = now_s

    def _on_ftp(self, route, msg, now_s: float) -> None:
        payload = ftp_nak_payload(msg.payload)
        if payload is not None:
            self.reply(route, self.mav.file_transfer_protocol_encode(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                                     payload))

    def _on_timesync(self, route, msg, now_s: float) -> None:
        if msg.tc1 == 0:  # a request; tc1 != 0 is someone's reply
            now_ns = max(1, int(now_s * 1e9))  # tc1 = 0 would read as a request
            self.reply(route, self.mav.timesync_encode(now_ns, msg.ts1))

    def _on_ping(self, route, msg, now_s: float) -> None:
        if msg.target_system == 0 and msg.target_component == 0:  # a request; targeted pings are replies
            self.reply(route, self.mav.ping_encode(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                                   msg.get_srcComponent()))

    # ------------------------------------------------------------------ output
    def _apply_rate_params(self) -> None:
        """TELEM_RATE_HZ and TELEM_STAT_HZ are the default rates of their streams (RATE_PARAM_STREAMS), applied
        at start and whenever they change; SET_MESSAGE_INTERVAL still overrides per message. A registry without
        them leaves the built-in rates (DEFAULT_STREAM_HZ)."""
        self._rates_version = self.registry.version
        for name, ids in self._rate_groups.items():
            hz = float(self.registry.get(name))
            for mid in ids:
                self.schedule.set_default_hz(mid, hz)

    def _send_heartbeat_if_due(self, now_s: float) -> None:
        nxt = self._next_heartbeat_s
        clock_went_back = nxt is not None and now_s < nxt - HEARTBEAT_PERIOD_S  # earlier than the last send
        if nxt is not None and now_s < nxt and not clock_went_back:
            return
        self._fresh()
        self.broadcast(encode_heartbeat(self.mav, self.telemetry, self.mav_type))
        if nxt is None or clock_went_back or now_s >= nxt + HEARTBEAT_PERIOD_S:
            self._next_heartbeat_s = now_s + HEARTBEAT_PERIOD_S  # (re)start the phase instead of bursting
        else:
            self._next_heartbeat_s = nxt + HEARTBEAT_PERIOD_S

    def _encode(self, msg_id: int):
        """Telemetry message `msg_id` from the latest snapshot, or None (logged once) if the snapshot is unusable."""
        self._fresh()
        try:
            if msg_id == m.MAVLINK_MSG_ID_SYS_STATUS:
                errors = sum(t.rx_dropped for t in self.transports)
                return encode_sys_status(self.mav, self.telemetry, errors)
            return TELEMETRY_ENCODERS[msg_id](self.mav, self.telemetry)
        except Exception:  # a malformed telemetry field must not stop the other streams
            if msg_id not in self._encode_failed:
                self._encode_failed.add(msg_id)
                log.exception("GCS link: cannot encode message %d from the telemetry snapshot", msg_id)
            return None

    def _build_message(self, msg_id: int):
        """Answer to MAV_CMD_REQUEST_MESSAGE: the message, None if not available now (no home yet, or the snapshot
        cannot be encoded), LookupError if this vehicle never sends it."""
        self._fresh()
        if msg_id == m.MAVLINK_MSG_ID_HEARTBEAT:
            return encode_heartbeat(self.mav, self.telemetry, self.mav_type)
        if msg_id == m.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return encode_autopilot_version(self.mav, self.sw_version, self.uid)
        if msg_id == m.MAVLINK_MSG_ID_HOME_POSITION and self.telemetry.home_position_enu is None:
            return None
        if msg_id in TELEMETRY_ENCODERS:
            return self._encode(msg_id)
        raise LookupError(msg_id)

    def _announce_prearm(self, now_s: float) -> None:
        """STATUSTEXT "PreArm: <reason>" for each newly failing check, and all of them every PREARM_REPEAT_S while
        disarmed and not ready."""
        t = self.telemetry
        reasons = frozenset(t.prearm_reasons) if not t.armed else frozenset()
        said = self._prearm_said  # (reasons last reported, time of the last full report)
        if said is None or now_s < said[1] or (reasons and now_s - said[1] >= PREARM_REPEAT_S):
            fresh, since = reasons, now_s
        else:
            fresh, since = reasons - said[0], said[1]
        for reason in sorted(fresh):
            self.texts.push(SEVERITY_WARNING, f"PreArm: {reason}")
        self._prearm_said = (reasons, since)

    def _record(self, packet: bytes) -> None:
        if self.tlog is not None:
            self.tlog.record(packet)

    def _close_transports(self) -> None:
        for transport in self.transports:
            try:
                transport.close()
            except OSError:
                pass
