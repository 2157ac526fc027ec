"""MAVLink 2 message signing (https://mavlink.io/en/guide/message_signing.html).

A signed frame carries 13 more bytes after the CRC: ``link_id`` (1), ``timestamp`` (6,
little-endian, units of 10 us since 2015-01-01T00:00:00Z) and
``signature = SHA-256(secret_key || frame[0 : len-6])[:6]``, i.e. the hash covers the header
(with ``incompat_flags`` bit 0 set), payload, CRC, link id and timestamp.

Written here rather than taken from pymavlink's ``MAVLink.check_signature`` because that one
records a stream's timestamp *before* checking the signature (a forged frame with a future
timestamp would then lock the real sender out) and mixes policy into parsing.  Here:

* :class:`Signer` signs outgoing frames with a timestamp that never goes backwards;
* :class:`Verifier` checks the signature first, then rejects a timestamp not newer than the
  last one accepted on the same (link_id, sysid, compid) stream (a replay) or a new stream
  more than one minute behind our clock, and only then records it.  Unsigned frames are
  rejected except for the ids in ``allow_unsigned`` (HEARTBEAT and RADIO_STATUS by default,
  so an unsigned GCS is still seen but cannot command anything).
"""

from __future__ import annotations

import hashlib
import re
import time
from pathlib import Path

SIGNATURE_LEN = 13
IFLAG_SIGNED = 0x01
EPOCH_2015_UNIX_S = 1420070400  # 2015-01-01T00:00:00Z
TICKS_PER_S = 100_000  # timestamp unit: 10 us
NEW_STREAM_MAX_AGE_TICKS = 60 * TICKS_PER_S  # the spec's one minute
MSG_ID_HEARTBEAT = 0
MSG_ID_RADIO_STATUS = 109
DEFAULT_ALLOW_UNSIGNED = frozenset({MSG_ID_HEARTBEAT, MSG_ID_RADIO_STATUS})

_HEX64 = re.compile(r"^(0x)?[0-9a-fA-F]{64}$")


class SigningKeyError(ValueError):
    """A ``--signing-key`` value that is neither 64 hex digits nor a readable key file."""


def parse_key(spec: str | bytes) -> bytes:
    """A 32-byte secret key from 64 hex digits, or from a file holding either 64 hex digits
    or exactly 32 raw bytes."""
    if isinstance(spec, bytes):
        if len(spec) != 32:
            raise SigningKeyError(f"signing key must be 32 bytes, got {len(spec)}")
        return spec
    s = spec.strip()
    if _HEX64.match(s):
        return bytes.fromhex(s[2:] if s.lower().startswith("0x") else s)
    p = Path(s).expanduser()
    if p.is_file():
        try:
            raw = p.read_bytes()
        except OSError as exc:
            raise SigningKeyError(f"cannot read signing key file {s}: {exc.strerror}") from None
        text = raw.strip()
        try:
            if _HEX64.match(text.decode("ascii")):
                return parse_key(text.decode("ascii"))
        except UnicodeDecodeError:
            pass
        if len(raw) == 32:
            return raw
        raise SigningKeyError(f"signing key file {s}: expected 64 hex digits or 32 raw bytes")
    raise SigningKeyError(f"signing key {s[:16]!r}...: expected 64 hex digits or a key file")


def now_ticks() -> int:
    """The signing clock: 10 us ticks since 2015-01-01 from the wall clock."""
    return int((time.time() - EPOCH_2015_UNIX_S) * TICKS_PER_S)


def signature(key: bytes, frame_to_ts: bytes | bytearray | memoryview) -> bytes:
    """The 6-byte signature of a frame from its magic byte through the timestamp."""
    return hashlib.sha256(key + bytes(frame_to_ts)).digest()[:6]


class Signer:
    """Signs outgoing MAVLink 2 frames (the caller sets ``incompat_flags |= 1`` before the
    CRC and then appends :meth:`tail`)."""

    __slots__ = ("key", "link_id", "timestamp")

    def __init__(self, key: bytes, link_id: int = 0):
        self.key = parse_key(key)
        self.link_id = int(link_id) & 0xFF
        self.timestamp = now_ticks()

    def tail(self, frame_with_crc: bytes | bytearray) -> bytes:
        """The 13 signature bytes for a frame that ends with its CRC."""
        # monotonic: at least one tick per frame, and never behind the wall clock
        self.timestamp = max(self.timestamp + 1, now_ticks())
        head = bytes((self.link_id,)) + self.timestamp.to_bytes(6, "little")
        return head + signature(self.key, bytes(frame_with_crc) + head)

    def observe(self, timestamp: int) -> None:
        """A verified incoming timestamp: ours must not fall behind it (spec section 'timestamp')."""
        if timestamp > self.timestamp:
            self.timestamp = timestamp


class Verifier:
    """Checks incoming frames against a key; see the module docstring for the policy."""

    __slots__ = ("key", "allow_unsigned", "streams", "signer")

    def __init__(
        self,
        key: bytes,
        allow_unsigned: frozenset[int] = DEFAULT_ALLOW_UNSIGNED,
        signer: Signer | None = None,
    ):
        self.key = parse_key(key)
        self.allow_unsigned = frozenset(allow_unsigned)
        self.streams: dict[tuple[int, int, int], int] = {}
        self.signer = signer

    def check(self, frame: bytes | memoryview, msgid: int, sysid: int, compid: int) -> str | None:
        """``None`` if the frame is acceptable, else the rejection reason
        (``"unsigned"``, ``"bad_signature"`` or ``"replay"``)."""
        signed = len(frame) >= 12 + SIGNATURE_LEN and frame[0] == 0xFD and frame[2] & IFLAG_SIGNED
        if not signed:
            return None if msgid in self.allow_unsigned else "unsigned"
        if signature(self.key, frame[:-6]) != bytes(frame[-6:]):
            return "bad_signature"
        link_id = frame[-13]
        ts = int.from_bytes(frame[-12:-6], "little")
        key = (link_id, sysid, compid)
        last = self.streams.get(key)
        if last is not None:
            if ts <= last:
                return "replay"
        else:
            ours = self.signer.timestamp if self.signer is not None else now_ticks()
            if ts + NEW_STREAM_MAX_AGE_TICKS < ours:
                return "replay"
        self.streams[key] = ts
        if self.signer is not None:
            self.signer.observe(ts)
        return None
