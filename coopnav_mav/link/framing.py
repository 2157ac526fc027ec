"""MAVLink frame layer: split received bytes into checked frames, and build frames to send.

MAVLink 2 frame: ``FD len incompat compat seq sysid compid msgid[3] payload[len] crc[2]
[signature 13]``; MAVLink 1: ``FE len seq sysid compid msgid payload crc``.  The CRC is
CRC-16/MCRF4XX over everything after the magic byte plus the message's ``CRC_EXTRA``.

Written here (pymavlink's parser is one stateful byte stream) because a datagram is a unit:
a frame cut off at the end of a UDP datagram is dropped and counted, not glued to the next
datagram, and every rejection has a named counter.  Unknown ids, bad CRCs and garbage are
counted and skipped; parsing resynchronises on the next magic byte.  MAVLink 2 payloads have
trailing zero bytes stripped when sent and zero-filled when read (the spec's truncation).

The CRC comes from ``fastcrc`` when present (as pymavlink does), else pymavlink's x25crc.
"""

from __future__ import annotations

import struct
from collections import Counter

from coopnav_mav.link.signing import IFLAG_SIGNED, SIGNATURE_LEN, Signer, Verifier

try:  # the C implementation pymavlink itself prefers
    from fastcrc.crc16 import mcrf4xx as _mcrf4xx

    def crc16(data: bytes | bytearray | memoryview, initial: int = 0xFFFF) -> int:
        return _mcrf4xx(data, initial)

except ImportError:  # pragma: no cover - fastcrc ships with pymavlink's deps
    from pymavlink.generator.mavcrc import x25crc_slow

    def crc16(data: bytes | bytearray | memoryview, initial: int = 0xFFFF) -> int:
        c = x25crc_slow()
        c.crc = initial
        c.accumulate(bytes(data))
        return c.crc


MAGIC_V2 = 0xFD
MAGIC_V1 = 0xFE
HEADER_LEN_V2 = 10
HEADER_LEN_V1 = 6
MAX_FRAME_LEN = HEADER_LEN_V2 + 255 + 2 + SIGNATURE_LEN
_HDR2 = struct.Struct("<BBBBBBBHB")
_CRC_BYTES = tuple(bytes((i,)) for i in range(256))


class Frame:
    """One frame that passed the CRC (and, if a key is set, the signature) check."""

    __slots__ = ("msgid", "sysid", "compid", "seq", "payload", "raw", "signed")

    def __init__(self, msgid, sysid, compid, seq, payload, raw, signed):
        self.msgid: int = msgid
        self.sysid: int = sysid
        self.compid: int = compid
        self.seq: int = seq
        self.payload: bytes = payload  # as sent (MAVLink 2: trailing zeros stripped)
        self.raw: bytes = raw  # the whole frame, for the tlog
        self.signed: bool = signed

    def __repr__(self) -> str:
        return f"Frame(id={self.msgid}, sys={self.sysid}, comp={self.compid}, seq={self.seq})"


class FrameParser:
    """Splits bytes into :class:`Frame` objects.

    ``crc_extra``: ``{msgid: CRC_EXTRA}`` of the dialect.  ``stream=False`` (UDP): each
    :meth:`feed` is one datagram and a partial frame at its end is dropped;
    ``stream=True`` (TCP, serial): a partial frame waits for the next bytes.
    ``verifier``: if given, frames that fail :meth:`Verifier.check` are dropped.
    ``counters`` counts every rejection by reason.  ``check_crc=False``: the bytes are
    frames whose CRC the caller has checked already (a tlog's records, which
    ``coopnav_tools.logread.TlogReader`` accepts only whole and CRC-checked): not again,
    so each frame's CRC is computed once; ids the dialect does not know are still skipped."""

    def __init__(
        self,
        crc_extra: dict[int, int],
        *,
        stream: bool = False,
        verifier: Verifier | None = None,
        counters: Counter | None = None,
        check_crc: bool = True,
    ):
        self.crc_extra = crc_extra
        self.check_crc = check_crc
        self.stream = stream
        self.verifier = verifier
        self.counters: Counter = Counter() if counters is None else counters
        self._pending = b""

    def feed(self, data: bytes) -> list[Frame]:
        buf = self._pending + bytes(data) if self._pending else bytes(data)
        self._pending = b""
        n = len(buf)
        out: list[Frame] = []
        cnt = self.counters
        crcs = self.crc_extra
        check = self.check_crc
        i = 0
        while i < n:
            magic = buf[i]
            if magic != MAGIC_V2 and magic != MAGIC_V1:
                j2 = buf.find(b"\xfd", i)
                j1 = buf.find(b"\xfe", i)
                j = min(j for j in (j1, j2, n) if j >= 0)
                cnt["bad_prefix"] += 1
                i = j
                continue
            if magic == MAGIC_V2:
                if n - i < HEADER_LEN_V2:
                    if self._wait(buf, i):
                        break
                    cnt["truncated"] += 1
                    i += 1
                    continue
                plen = buf[i + 1]
                incompat = buf[i + 2]
                if incompat & ~IFLAG_SIGNED:
                    cnt["bad_incompat"] += 1
                    i += 1
                    continue
                signed = bool(incompat & IFLAG_SIGNED)
                body_end = i + HEADER_LEN_V2 + plen
                flen = HEADER_LEN_V2 + plen + 2 + (SIGNATURE_LEN if signed else 0)
                msgid = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
                sysid = buf[i + 5]
                compid = buf[i + 6]
                seq = buf[i + 4]
                pstart = i + HEADER_LEN_V2
            else:
                if n - i < HEADER_LEN_V1:
                    if self._wait(buf, i):
                        break
                    cnt["truncated"] += 1
                    i += 1
                    continue
                plen = buf[i + 1]
                signed = False
                body_end = i + HEADER_LEN_V1 + plen
                flen = HEADER_LEN_V1 + plen + 2
                seq = buf[i + 2]
                sysid = buf[i + 3]
                compid = buf[i + 4]
                msgid = buf[i + 5]
                pstart = i + HEADER_LEN_V1
            if n - i < flen:
                if self._wait(buf, i):
                    break
                cnt["truncated"] += 1
                i += 1
                continue
            extra = crcs.get(msgid)
            if extra is None:
                # cannot check the CRC of an id we do not know: skip the frame whole, as the
                # MAVLink C parser does
                cnt["unknown_id"] += 1
                i += flen
                continue
            if check and crc16(_CRC_BYTES[extra], crc16(buf[i + 1 : body_end])) != (
                buf[body_end] | (buf[body_end + 1] << 8)
            ):
                cnt["bad_crc"] += 1
                i += 1
                continue
            raw = buf[i : i + flen]
            if self.verifier is not None:
                reason = self.verifier.check(raw, msgid, sysid, compid)
                if reason is not None:
                    cnt[reason] += 1
                    i += flen
                    continue
            if magic == MAGIC_V1:
                cnt["v1"] += 1
            out.append(Frame(msgid, sysid, compid, seq, buf[pstart:body_end], raw, signed))
            i += flen
        return out

    def _wait(self, buf: bytes, i: int) -> bool:
        """Stream mode: keep the incomplete tail for the next feed."""
        if self.stream and len(buf) - i < MAX_FRAME_LEN:
            self._pending = buf[i:]
            return True
        return False


class FrameBuilder:
    """Builds MAVLink 2 frames from one (sysid, compid) with a running sequence number, signed
    when a :class:`Signer` is given."""

    __slots__ = ("sysid", "compid", "seq", "signer")

    def __init__(self, sysid: int, compid: int, signer: Signer | None = None):
        self.sysid = int(sysid) & 0xFF
        self.compid = int(compid) & 0xFF
        self.seq = 0
        self.signer = signer

    def build(self, msgid: int, crc_extra: int, payload: bytes) -> bytes:
        body = payload.rstrip(b"\x00") or b"\x00"  # MAVLink 2 truncation (>= 1 byte kept)
        flags = IFLAG_SIGNED if self.signer is not None else 0
        head = _HDR2.pack(
            MAGIC_V2,
            len(body),
            flags,
            0,
            self.seq,
            self.sysid,
            self.compid,
            msgid & 0xFFFF,
            msgid >> 16,
        )
        self.seq = (self.seq + 1) & 0xFF
        frame = head + body
        crc = crc16(_CRC_BYTES[crc_extra], crc16(frame[1:]))
        frame += bytes((crc & 0xFF, crc >> 8))
        if self.signer is not None:
            frame += self.signer.tail(frame)
        return frame
