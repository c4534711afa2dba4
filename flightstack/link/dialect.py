"""The DRAGON MAVLink dialect as the link uses it: MAVLink 2, one encoder for outgoing packets and a fresh parser
per received datagram.

The dialect module is generated (params/mavlink/dragon.py, includes common.xml). pymavlink picks MAVLink 1 unless
MAVLINK20=1 is set before it is imported, so it is set here before anything of pymavlink loads.
"""
from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from params.mavlink import dragon as mavlink  # noqa: E402  (after MAVLINK20)

__all__ = ["mavlink", "PacketEncoder", "new_parser", "parse_datagram"]


class _Capture:
    """File-like sink that keeps the last packet pymavlink 'writes' (so we choose where the bytes go)."""

    def __init__(self) -> None:
        self.last = b""

    def write(self, buf: bytes) -> None:
        self.last = bytes(buf)


class PacketEncoder:
    """Packs messages as (sysid, compid) with one running sequence number for every link."""

    def __init__(self, sysid: int, compid: int) -> None:
        self._sink = _Capture()
        self.mav = mavlink.MAVLink(self._sink, srcSystem=sysid, srcComponent=compid)

    @property
    def sysid(self) -> int:
        return self.mav.srcSystem

    @property
    def compid(self) -> int:
        return self.mav.srcComponent

    def pack(self, msg) -> bytes:
        """Raw MAVLink 2 packet for `msg` (advances the sequence number)."""
        self.mav.send(msg)
        return self._sink.last


def new_parser():
    """A parser that turns malformed input into MAVLink_bad_data instead of raising."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return parser


def parse_datagram(data: bytes) -> list:
    """All valid messages in one datagram, parsed from a clean state so a garbage or truncated datagram can
    neither raise nor leave half a packet behind to corrupt the next one."""
    return parse_stream(new_parser(), data)


def parse_stream(parser, data: bytes) -> list:
    """Valid messages from the next chunk of a byte stream (TCP); the parser keeps partial packets between calls."""
    try:
        msgs = parser.parse_buffer(data) or []
    except Exception:  # noqa: BLE001 - a decoder bug on hostile input must not reach the control loop
        parser.buf = bytearray()
        parser.buf_index = 0
        return []
    # BAD_DATA (-1) and UNKNOWN_<id> (-2: not in our dialect, CRC unverifiable) are dropped
    return [m for m in msgs if m.get_msgId() >= 0]
