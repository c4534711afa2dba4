"""The SITL link's fast decode: the bridge's frame messages straight from the wire into the drivers (issue 11 item 4).

Every 10 ms frame brings HIGHRES_IMU x2, ODOMETRY, DRAGON_SERVO_STATE, DRAGON_GROUND_TRUTH and DRAGON_SIM_FRAME;
the shared wire layer (params/mavlink/wire.py) turns each into a WireMessage object and the drivers then read its
attributes, ~7 objects of up to 100 attributes per frame. `split_fast` frames the same bytes with the same checks
(MAVLink 2 header, length, CRC-16/MCRF4XX with the message's CRC_EXTRA, trailing-zero truncation) and gives those
messages as (msg_id, unpacked wire tuple); the drivers' `*_fields` decoders take the fields from the tuple at the
positions `field_positions` computes from the dialect's own metadata. Everything that is not a complete, valid,
unsigned MAVLink 2 packet of that set goes the shared path at the same byte: other messages as WireMessages
(decode_packet), and from the first irregular byte on (garbage, a bad CRC, a signed or v1 packet, an incomplete
packet at the end) the rest of the buffer through split_packets, so resynchronisation and the counts
(packets, bad_packets, garbage_bytes) are exactly the shared layer's (tests/test_sitl_wire_fast.py compares).
"""
from __future__ import annotations

import struct

from params.mavlink import dragon as mavlink
from params.mavlink.wire import FramingStats, PacketError, crc_x25, decode_packet, split_packets

STX_V2 = mavlink.PROTOCOL_MARKER_V2
_CRC = struct.Struct("<H")

FAST_IDS = (mavlink.MAVLINK_MSG_ID_HIGHRES_IMU, mavlink.MAVLINK_MSG_ID_ODOMETRY,
            mavlink.MAVLINK_MSG_ID_DRAGON_SERVO_STATE, mavlink.MAVLINK_MSG_ID_DRAGON_GROUND_TRUTH,
            mavlink.MAVLINK_MSG_ID_DRAGON_SIM_FRAME)


def field_positions(msg_id: int) -> dict:
    """Field name -> its place in the message's unpacked wire tuple: an index for a scalar (or a char array), a
    slice for an array (the dialect's struct layout: fields in wire order, arrays flattened)."""
    t = mavlink.mavlink_map[msg_id]
    counts = list(t.lengths)              # wire index -> struct items
    offsets, pos = [], 0
    for n in counts:
        offsets.append(pos)
        pos += n
    out = {}
    for name, w in zip(t.fieldnames, t.orders):
        o, n = offsets[w], counts[w]
        out[name] = slice(o, o + n) if t.array_lengths[w] and n > 1 else o
    return out


class _Spec:
    __slots__ = ("unpack_from", "unpack", "size", "crc_byte")

    def __init__(self, msg_id: int) -> None:
        t = mavlink.mavlink_map[msg_id]
        s = t.unpacker
        self.unpack_from, self.unpack, self.size, self.crc_byte = s.unpack_from, s.unpack, s.size, bytes([t.crc_extra])


SPECS = {mid: _Spec(mid) for mid in FAST_IDS}


def split_fast(buf: bytearray, stats: FramingStats, specs: dict = SPECS) -> list:
    """Every complete packet at the front of `buf`, in order, and the bytes consumed removed (split_packets'
    contract): the messages of `specs` as (msg_id, wire tuple), any other as split_packets gives it."""
    out = []
    i, n = 0, len(buf)
    crc_of, crc_from = crc_x25, _CRC.unpack_from
    while n - i >= 3 and buf[i] == STX_V2 and not buf[i + 2]:    # unsigned v2, no other incompat flag
        mlen = buf[i + 1]
        size = 12 + mlen
        if n - i < size:
            break
        msg_id = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
        spec = specs.get(msg_id)
        end = i + 10 + mlen
        if spec is None:
            try:
                out.append(decode_packet(buf, i, size))
            except (PacketError, struct.error):
                break                         # split_packets counts it and resynchronises from here
            stats.packets += 1
            i += size
            continue
        if crc_of(buf[i + 1:end] + spec.crc_byte, 0xFFFF) != crc_from(buf, end)[0]:
            break
        if mlen >= spec.size:
            t = spec.unpack_from(buf, i + 10)
        else:                                 # MAVLink 2 truncates trailing zero bytes
            t = spec.unpack(bytes(buf[i + 10:end]) + bytes(spec.size - mlen))
        out.append((msg_id, t))
        stats.packets += 1
        i += size
    del buf[:i]
    if buf:
        out += split_packets(buf, stats)
    return out


class FastStreamDecoder:
    """StreamDecoder (params/mavlink/wire.py) with `split_fast`: `feed(data)` returns the messages completed by
    `data`, the fast set as (msg_id, wire tuple)."""

    def __init__(self, stats: FramingStats | None = None, specs: dict = SPECS):
        self.buf = bytearray()
        self.stats = stats if stats is not None else FramingStats()
        self.specs = specs

    def feed(self, data) -> list:
        self.buf += data
        return split_fast(self.buf, self.stats, self.specs)

    def reset(self) -> None:
        """Forget any partial packet (a new connection)."""
        self.buf.clear()
