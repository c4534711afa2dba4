"""DRAGON_ACTUATOR_COMMAND packed by one compiled kernel (issue 11 item 4): the SITL write's wire bytes.

The shared packer (params/mavlink/wire.py: Packer.pack) builds the packet from ~50 Python values every tick;
`pack_actuator_command` writes the same bytes into a preallocated buffer: the MAVLink 2 header, the payload in
the dialect's wire order (uint64 time_usec, uint32 frame_seq, uint32 servo_torque_enable, float esc_duty[16],
int16 servo_target[24], uint8 n_esc, n_servo, armed; little-endian, unused slots zero) truncated after its last
non-zero byte (at least one byte, as pymavlink), and CRC-16/MCRF4XX over the bytes after STX plus CRC_EXTRA.
Doubles become floats by round-to-nearest, as struct's 'f' does. tests/test_sitl_command.py compares it byte for
byte with the shared packer; tests/test_hal_replay.py hashes every command of a recorded flight.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from params.mavlink import dragon as mavlink

ACTUATOR_COMMAND_ID = mavlink.MAVLINK_MSG_ID_DRAGON_ACTUATOR_COMMAND
_T = mavlink.mavlink_map[ACTUATOR_COMMAND_ID]
CRC_EXTRA = _T.crc_extra
PAYLOAD_SIZE = _T.unpacker.size                   # 131
MAX_ESC, MAX_SERVO = 16, 24
PACKET_MAX = 12 + PAYLOAD_SIZE
# the layout the kernel writes; an edited dialect must fail here, not on the wire
assert _T.unpacker.format == "<QII16f24hBBB" and list(_T.fieldnames) == [
    "time_usec", "frame_seq", "n_esc", "n_servo", "armed", "servo_torque_enable", "esc_duty", "servo_target"]


@njit(cache=True)
def crc_mcrf4xx(buf, start, end, crc_extra):
    """CRC-16/MCRF4XX (MAVLink's X.25 accumulate) of buf[start:end] and then the byte crc_extra."""
    crc = 0xFFFF
    for i in range(start, end + 1):
        b = buf[i] if i < end else crc_extra
        tmp = (b ^ (crc & 0xFF)) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


@njit(cache=True)
def _put(buf, pos, value, nbytes):
    for k in range(nbytes):
        buf[pos + k] = (value >> (8 * k)) & 0xFF


@njit(cache=True)
def pack_actuator_command(buf, seq, sysid, compid, time_usec, frame_seq, mask, armed, duty, counts):
    """The packet into buf[0:length]; returns length. duty: the fans' duties (<= 16, float64), counts: the servo
    targets (<= 24, int64 within int16), every value already in its wire range (SitlTransport.write checks)."""
    p = 10
    buf[p:p + PAYLOAD_SIZE] = 0
    _put(buf, p, time_usec, 8)                      # int64 (the caller keeps it below 2^63)
    _put(buf, p + 8, frame_seq, 4)
    _put(buf, p + 12, mask, 4)
    f = np.empty(1, np.float32)
    bits = f.view(np.uint32)
    for i in range(duty.shape[0]):
        f[0] = duty[i]                              # double -> float, round to nearest
        _put(buf, p + 16 + 4 * i, np.int64(bits[0]), 4)
    for i in range(counts.shape[0]):
        _put(buf, p + 80 + 2 * i, counts[i] & 0xFFFF, 2)
    buf[p + 128] = duty.shape[0]
    buf[p + 129] = counts.shape[0]
    buf[p + 130] = 1 if armed else 0
    n = PAYLOAD_SIZE
    while n > 1 and buf[p + n - 1] == 0:           # MAVLink 2 truncation (pymavlink keeps one byte)
        n -= 1
    buf[0] = 0xFD
    buf[1] = n
    buf[2] = 0
    buf[3] = 0
    buf[4] = seq
    buf[5] = sysid
    buf[6] = compid
    _put(buf, 7, ACTUATOR_COMMAND_ID, 3)
    crc = crc_mcrf4xx(buf, 1, p + n, CRC_EXTRA)
    buf[p + n] = crc & 0xFF
    buf[p + n + 1] = crc >> 8
    return p + n + 2
