"""MAVLink framing and decoding for the HAL links, with resynchronisation after garbage.

Wire format (MAVLink 2 spec, mavlink.io "Serialization"): v2 packet = STX 0xFD, len, incompat_flags,
compat_flags, seq, sysid, compid, msgid (3 bytes LE), payload (trailing zero bytes truncated), CRC-16/MCRF4XX
over everything after STX plus the message's CRC_EXTRA byte, then 13 signature bytes when incompat bit 0 is set.
v1 = STX 0xFE, len, seq, sysid, compid, msgid (1 byte), payload, CRC.

`decode_packet` builds the same message objects as pymavlink's `MAVLink.decode` (the tests use that as the
oracle) from the dialect's own metadata (struct layout, field order, CRC_EXTRA), with per-type field plans
computed once and no copies, at about half its cost: the SITL link decodes ~10 packets per 10 ms frame.
"""
from __future__ import annotations

import operator
import os
import struct
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")

from params.mavlink import dragon as mavlink  # noqa: E402

STX_V1, STX_V2 = mavlink.PROTOCOL_MARKER_V1, mavlink.PROTOCOL_MARKER_V2
MAX_PACKET = 10 + 255 + 2 + 13
_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_H2 = struct.Struct("<BBBBBBBHB")
_H1 = struct.Struct("<BBBBBB")
_CRC = struct.Struct("<H")

try:  # the C CRC that pymavlink itself prefers; its pure-Python x25crc otherwise
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx
except ImportError:  # pragma: no cover - fastcrc comes with pymavlink
    _mcrf4xx = None


def crc_x25(data: bytes) -> int:
    """CRC-16/MCRF4XX (X.25) as MAVLink uses it, seed 0xFFFF."""
    return _mcrf4xx(data, 0xFFFF) if _mcrf4xx is not None else mavlink.x25crc(data).crc


class PacketError(ValueError):
    """Bytes that are not a valid packet of the dialect (bad CRC, unknown id, malformed payload)."""


@dataclass
class FramingStats:
    packets: int = 0            # packets decoded
    garbage_bytes: int = 0      # bytes skipped while looking for a packet start
    bad_packets: int = 0        # framed packets that failed CRC or decoding
    last_error: str = ""


def _plan(msgtype) -> tuple:
    """Per-type decode plan. `fields`: for each constructor argument (XML field order), its (offset, count)
    in the unpacked wire tuple, count 0 for a scalar or a char array (a bytes item); `pick`: an itemgetter
    doing the same in one call when the type has no arrays (most messages)."""
    offsets, pos = [], 0
    for n in msgtype.lengths:  # wire order
        offsets.append(pos)
        pos += n
    fields = tuple((offsets[o], 0 if msgtype.lengths[o] == 1 else msgtype.lengths[o]) for o in msgtype.orders)
    pick = None
    if all(n == 0 for _, n in fields) and len(fields) > 1:
        pick = operator.itemgetter(*(o for o, _ in fields))
    has_bytes = "s" in msgtype.unpacker.format
    return msgtype, msgtype.unpacker, msgtype.crc_extra, fields, pick, has_bytes


_PLANS: dict[int, tuple] = {}


def packet_size(buf, i: int, n: int) -> int:
    """Length of the packet whose STX is buf[i], from its header; 0 while fewer than 3 bytes are there."""
    if n - i < 3:
        return 0
    if buf[i] == STX_V2:
        return 12 + buf[i + 1] + (13 if buf[i + 2] & _SIGNED else 0)
    return 8 + buf[i + 1]


def decode_packet(buf, i: int, size: int):
    """The message in buf[i:i+size] (a complete packet); PacketError if it is not a valid dialect packet."""
    if buf[i] == STX_V2:
        _, mlen, incompat, compat, seq, sysid, compid, id_lo, id_hi = _H2.unpack_from(buf, i)
        msg_id = id_lo | (id_hi << 16)
        head = 10
        if incompat & ~_SIGNED:
            raise PacketError(f"unsupported incompat_flags 0x{incompat:x}")
    else:
        _, mlen, seq, sysid, compid, msg_id = _H1.unpack_from(buf, i)
        incompat = compat = 0
        head = 6
    plan = _PLANS.get(msg_id)
    if plan is None:
        msgtype = mavlink.mavlink_map.get(msg_id)
        if msgtype is None:  # no CRC_EXTRA known: the CRC cannot be checked, so this is no packet of ours
            raise PacketError(f"unknown message id {msg_id}")
        plan = _PLANS[msg_id] = _plan(msgtype)
    msgtype, unpacker, crc_extra, fields, pick, has_bytes = plan
    end = i + head + mlen
    crc_data = bytearray(buf[i + 1:end])
    crc_data.append(crc_extra)
    if crc_x25(bytes(crc_data)) != _CRC.unpack_from(buf, end)[0]:
        raise PacketError(f"bad CRC in message id {msg_id}")
    need = unpacker.size
    if mlen >= need:
        t = unpacker.unpack_from(buf, i + head)
    else:  # MAVLink 2 truncates trailing zero bytes
        t = unpacker.unpack(bytes(buf[i + head:end]) + bytes(need - mlen))
    if pick is not None:
        args = pick(t)
    else:
        args = [t[o] if n == 0 else list(t[o:o + n]) for o, n in fields]
    if has_bytes:
        args = [a.rstrip(b"\x00") if isinstance(a, bytes) else a for a in args]
    try:
        msg = msgtype(*args)
    except Exception as e:  # noqa: BLE001 - a constructor choking on garbage values
        raise PacketError(f"cannot build message id {msg_id}: {e}") from None
    h = msg._header  # the constructor made it with the id; add what the wire says
    h.mlen, h.seq, h.srcSystem, h.srcComponent = mlen, seq, sysid, compid
    h.incompat_flags, h.compat_flags = incompat, compat
    return msg


def _next_valid_start(buf, i: int, n: int) -> int:
    """Index of the first STX after i at which a complete valid packet starts, or -1."""
    for j in range(i + 1, n):
        if buf[j] == STX_V2 or buf[j] == STX_V1:
            size = packet_size(buf, j, n)
            if size and n - j >= size:
                try:
                    decode_packet(buf, j, size)
                    return j
                except (PacketError, struct.error):
                    pass
    return -1


def split_packets(buf: bytearray, stats: FramingStats) -> list:
    """Decode every complete packet at the front of `buf` (in order) and remove the bytes consumed.

    Resynchronisation: bytes before an STX are skipped; a packet that fails to decode costs one byte and
    parsing restarts at the next STX (so a corrupted length cannot swallow the good packets behind it); an
    incomplete packet at the end stays for the next read, unless a complete valid packet starts inside it,
    which proves it a false start (a real packet cannot contain one), so a false start cannot stall the link."""
    out = []
    i, n = 0, len(buf)
    while i < n:
        b = buf[i]
        if b != STX_V2 and b != STX_V1:
            j = i + 1
            while j < n and buf[j] != STX_V2 and buf[j] != STX_V1:
                j += 1
            stats.garbage_bytes += j - i
            i = j
            continue
        size = packet_size(buf, i, n)
        if not size or n - i < size:
            j = _next_valid_start(buf, i, n)
            if j < 0:
                break  # wait for the rest
            stats.garbage_bytes += j - i
            i = j
            continue
        try:
            out.append(decode_packet(buf, i, size))
            stats.packets += 1
            i += size
        except (PacketError, struct.error) as e:
            stats.bad_packets += 1
            stats.last_error = f"bad packet: {e}"
            i += 1
    del buf[:i]
    return out
