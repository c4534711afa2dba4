"""MAVLink 2 message signing on the GCS link (mavlink.io "Message signing"; the same scheme as pymavlink's
`MAVLink.signing` / `mavutil.setup_signing` and MAVProxy's `signing` module).

A signed packet sets incompat_flags bit 0 and carries 13 more bytes after its CRC: link_id (1), timestamp (6, units
of 10 us since 2015-01-01 00:00 UTC, little endian) and the first 6 bytes of SHA-256(secret_key + header + payload +
CRC + link_id + timestamp). A receiver accepts a signature when the hash matches and the timestamp is newer than the
last one of its stream (link_id, sysid, compid); a stream it has not seen must be at most one minute older than its
own timestamp (replay protection). The CRC covers the header with the signed flag set.

Key file (`--key FILE`): a text file whose first line that is neither empty nor a `#` comment is either 64 hex
digits (the 32-byte key itself) or a passphrase, turned into the key by SHA-256 of its ASCII bytes, MAVProxy's
convention: `signing setup PASSPHRASE` / `signing key PASSPHRASE` in MAVProxy use the same key as a key file
holding PASSPHRASE.
"""
from __future__ import annotations

import hashlib
import hmac
import os
import struct
import time
from pathlib import Path

from params.mavlink.wire import crc_x25, layout

SIGNATURE_LEN = 13
KEY_LEN = 32
EPOCH_2015 = 1420070400                 # 2015-01-01 00:00 UTC, the signing epoch
NEW_STREAM_WINDOW = 60 * 100_000        # a new stream may be at most one minute behind our timestamp (10 us units)
MAX_STREAMS = 256                       # bound the replay table (only holders of the key can add to it)
KEY_FILE_MAX_BYTES = 4096
_IFLAG_SIGNED = 0x01
_TS = struct.Struct("<Q")


class KeyFileError(ValueError):
    """A key file that cannot be used (the message names the file and what is wrong)."""


def passphrase_to_key(passphrase: str) -> bytes:
    """MAVProxy's convention: the 32-byte key is SHA-256 of the passphrase's ASCII bytes."""
    return hashlib.sha256(passphrase.encode("ascii")).digest()


def parse_key_text(text: str, source: str = "key") -> bytes:
    """The 32-byte key of a key file's text (see the module docstring); KeyFileError if there is none."""
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if len(line) == 2 * KEY_LEN and all(c in "0123456789abcdefABCDEF" for c in line):
            return bytes.fromhex(line)
        if any(c.isspace() for c in line) or not line.isascii() or not line.isprintable():
            raise KeyFileError(f"{source}: the passphrase must be one word of printable ASCII characters "
                               "(or 64 hex digits for the key itself)")
        return passphrase_to_key(line)
    raise KeyFileError(f"{source}: no key (expected a passphrase or 64 hex digits on the first line that is not "
                       "empty or a # comment)")


def load_key_file(path) -> bytes:
    """The 32-byte signing key stored in `path`; KeyFileError naming the file if it is missing or unusable."""
    p = Path(path)
    try:
        data = p.read_bytes()[:KEY_FILE_MAX_BYTES + 1]
    except OSError as e:
        raise KeyFileError(f"key file {p}: {e.strerror or e}") from None
    if len(data) > KEY_FILE_MAX_BYTES:
        raise KeyFileError(f"key file {p}: larger than {KEY_FILE_MAX_BYTES} bytes; not a key file")
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        raise KeyFileError(f"key file {p}: not ASCII text (expected a passphrase or 64 hex digits)") from None
    return parse_key_text(text, f"key file {p}")


def signing_timestamp(now_s: float | None = None) -> int:
    """The current time in signing units (10 us since 2015-01-01 UTC)."""
    now = time.time() if now_s is None else now_s
    return int((max(now, EPOCH_2015) - EPOCH_2015) * 100_000)


def signature(key: bytes, signed_packet_head: bytes) -> bytes:
    """The 6-byte signature of a packet: `signed_packet_head` is everything up to and including the timestamp."""
    return hashlib.sha256(key + signed_packet_head).digest()[:6]


def is_signed(packet: bytes) -> bool:
    return len(packet) > 2 and packet[0] == 0xFD and bool(packet[2] & _IFLAG_SIGNED)


class LinkSigning:
    """Signing state of one vehicle endpoint: signs what it sends, checks what it receives.

    `key` None = signing off (nothing signed, every check answers "unsigned"). `link_id` is our outgoing link id.
    """

    def __init__(self, key: bytes | None = None, *, link_id: int = 0, now_s=time.time) -> None:
        self._clock = now_s
        self.link_id = int(link_id) & 0xFF
        self.key: bytes | None = None
        self.timestamp = 0
        self.streams: dict[tuple[int, int, int], int] = {}
        self.good = self.bad = self.replayed = 0
        self.set_key(key)

    @property
    def active(self) -> bool:
        return self.key is not None

    def set_key(self, key: bytes | None, initial_timestamp: int = 0) -> None:
        """A new key (None or all zeros: signing off); forgets every stream, as a new key starts a new epoch."""
        if key is not None:
            key = bytes(key)
            if len(key) != KEY_LEN:
                raise ValueError(f"signing key must be {KEY_LEN} bytes, got {len(key)}")
            if not any(key):
                key = None
        self.key = key
        self.streams.clear()
        self.timestamp = max(int(initial_timestamp), signing_timestamp(self._clock()))

    def sign(self, packet: bytes) -> bytes:
        """The signed form of an unsigned MAVLink 2 packet (unchanged when signing is off or it is MAVLink 1)."""
        if self.key is None or not packet or packet[0] != 0xFD or packet[2] & _IFLAG_SIGNED:
            return packet
        head = bytearray(packet[:-2])
        head[2] |= _IFLAG_SIGNED
        msg_id = head[7] | (head[8] << 8) | (head[9] << 16)
        crc = crc_x25(bytes(head[1:]) + layout(msg_id).crc_byte, 0xFFFF)
        self.timestamp = max(self.timestamp + 1, signing_timestamp(self._clock()))
        body = bytes(head) + struct.pack("<H", crc) + bytes([self.link_id]) + _TS.pack(self.timestamp)[:6]
        return body + signature(self.key, body)

    def verify(self, packet: bytes) -> str:
        """'good', 'unsigned', 'bad' (wrong key or mangled) or 'replay' (timestamp not newer than its stream's)
        for one received packet (its raw bytes, signature included). A good one advances its stream."""
        if not is_signed(packet) or len(packet) < 12 + SIGNATURE_LEN:
            return "unsigned"
        if self.key is None:
            return "bad"            # signed with a key we do not have
        tail = packet[-SIGNATURE_LEN:]
        link_id = tail[0]
        ts = _TS.unpack(bytes(tail[1:7]) + b"\0\0")[0]
        if not hmac.compare_digest(signature(self.key, bytes(packet[:-6])), bytes(tail[7:])):
            self.bad += 1
            return "bad"
        stream = (link_id, packet[5], packet[6])
        last = self.streams.get(stream)
        if (last is not None and ts <= last) or (last is None and ts + NEW_STREAM_WINDOW < self.timestamp):
            self.replayed += 1
            return "replay"
        if last is None and len(self.streams) >= MAX_STREAMS:
            self.streams.pop(min(self.streams, key=self.streams.get))
        self.streams[stream] = ts
        self.timestamp = max(self.timestamp, ts)
        self.good += 1
        return "good"


def write_key_file(path, passphrase: str) -> None:
    """Write a key file holding `passphrase` (mode 0600), for tests and `dragon` users."""
    parse_key_text(passphrase)
    fd = os.open(str(path), os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(passphrase + "\n")
