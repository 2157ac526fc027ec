"""MAVLink links: a pymavlink ``mavutil`` port (the connection-string parser and socket/serial
handling) carrying our own framing, codec, signing and tlog.

Connection strings (mavutil's): ``udpin:HOST:PORT`` (listen; replies go to every peer that
has sent to us), ``udpout:HOST:PORT`` (send to; replies come back to our ephemeral port),
``udp:HOST:PORT`` (= udpin), ``tcp:HOST:PORT`` (connect), ``tcpin:HOST:PORT`` (listen), and
a serial device ``/dev/ttyX[,BAUD]`` (default 57600).  Only mavutil's socket/serial object
is used: each UDP datagram is parsed on its own by :class:`framing.FrameParser`, whose
counters (and the codec's) are in :attr:`Link.counters`.

``lock_peer=True`` (UDP; what a companion wants of its vehicle links) locks the link onto
the address of the first datagram that carried a valid frame from another system (a
signed one when a key is set): datagrams from any other address are then dropped and
counted ``foreign_address``, and replies go to the locked address only (mavutil's
``udpin`` replies to every address that ever sent to it, a spoofer's included).  The lock
lapses after ``peer_timeout_s`` without a valid frame from it, so a vehicle that restarts
on a new port is found again.  On ``udpout`` replies always go to the given address.

``coalesce`` (UDP; the lockstep simulator's bulk of ticks): frames go out several to a
datagram, up to :data:`COALESCE_BYTES`, when the next would not fit or on :meth:`Link.flush`
(the sender's duty before it waits for an answer); every receiver here (and pymavlink's)
parses all frames of a datagram, and the tlog still records each frame.
"""

from __future__ import annotations

import errno
import re
import select
import socket
import struct
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink import mavutil

from coopnav_mav.link.codec import Codec
from coopnav_mav.link.framing import Frame, FrameBuilder, FrameParser
from coopnav_mav.link.signing import DEFAULT_ALLOW_UNSIGNED, Signer, Verifier
from coopnav_mav.link.tlog import TlogWriter

UDP_RCVBUF_BYTES = 4 * 1024 * 1024  # bursts of ~100 datagrams per GNSS epoch in lockstep
UDP_MAX_DATAGRAM = 65535
COALESCE_BYTES = 1472  # several frames per datagram, still one Ethernet frame (no fragments)
PEER_TIMEOUT_S = 5.0
_WOULD_BLOCK = (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED)
# SO_TIMESTAMPNS (== SCM_TIMESTAMPNS) from <asm-generic/socket.h>; Python does not name it
_SCM_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35 if sys.platform.startswith("linux") else 0)
_TIMESPEC = struct.Struct("@qq")
DEFAULT_BAUD = 57600
_HOSTPORT = re.compile(r"^(?P<host>[A-Za-z0-9_.\-]+|\[[0-9a-fA-F:]+\]):(?P<port>\d{1,5})$")
_SCHEMES = ("udpin", "udpout", "udp", "tcp", "tcpin")


class LinkError(ValueError):
    """A bad connection string or a connection that could not be opened (one line)."""


@dataclass(frozen=True, slots=True)
class Endpoint:
    scheme: str  # udpin | udpout | tcp | tcpin | serial
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = DEFAULT_BAUD

    @property
    def is_stream(self) -> bool:
        return self.scheme not in ("udpin", "udpout")

    def mavutil_string(self) -> str:
        if self.scheme == "serial":
            return self.device
        return f"{self.scheme}:{self.host}:{self.port}"


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port on ``host`` that nothing is bound to right now (the OS picks it): for
    the demo's own links, the benchmarks and the tests."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def parse_url(url: str) -> Endpoint:
    """Validate a mavutil connection string (raises :class:`LinkError` with a one-line
    reason)."""
    s = url.strip()
    if s.startswith(("/dev/", "COM")) or (s and Path(s.split(",")[0]).is_char_device()):
        dev, _, baud = s.partition(",")
        if baud and not baud.isdigit():
            raise LinkError(f"bad serial baud rate in {url!r}")
        return Endpoint("serial", device=dev, baud=int(baud) if baud else DEFAULT_BAUD)
    scheme, sep, rest = s.partition(":")
    if not sep or scheme not in _SCHEMES:
        raise LinkError(
            f"bad connection string {url!r}: expected udpin:|udpout:|tcp:|tcpin:HOST:PORT "
            "or a serial device"
        )
    m = _HOSTPORT.match(rest)
    if not m or not 0 < int(m["port"]) < 65536:
        raise LinkError(f"bad connection string {url!r}: expected {scheme}:HOST:PORT")
    return Endpoint("udpin" if scheme == "udp" else scheme, m["host"].strip("[]"), int(m["port"]))


class Link:
    """One MAVLink connection speaking as (``sysid``, ``compid``).

    ``signing_key``: 32 bytes (or hex/file, see :func:`signing.parse_key`); when set every
    frame sent is signed and received frames must be signed with it (except the ids in
    ``allow_unsigned``), with replays rejected.  ``tlog``: a path or a shared
    :class:`TlogWriter` that records every frame in and out."""

    def __init__(
        self,
        url: str,
        *,
        sysid: int,
        compid: int = 1,
        codec: Codec | None = None,
        signing_key: bytes | str | None = None,
        allow_unsigned: frozenset[int] = DEFAULT_ALLOW_UNSIGNED,
        tlog: TlogWriter | str | Path | None = None,
        link_id: int = 0,
        retries: int = 3,
        lock_peer: bool = False,
        peer_timeout_s: float = PEER_TIMEOUT_S,
        kernel_timestamps: bool = False,
        coalesce: bool = False,
    ):
        self.endpoint = parse_url(url)
        self.url = url
        self.counters: Counter = codec.counters if codec is not None else Counter()
        self.codec = codec if codec is not None else Codec(counters=self.counters)
        signer = Signer(signing_key, link_id) if signing_key is not None else None
        verifier = (
            Verifier(signing_key, allow_unsigned, signer) if signing_key is not None else None
        )
        self.signed = signer is not None
        self.builder = FrameBuilder(sysid, compid, signer)
        self.parser = FrameParser(
            self.codec.crc_extra,
            stream=self.endpoint.is_stream,
            verifier=verifier,
            counters=self.counters,
        )
        if self.endpoint.scheme == "udpin":
            _check_port_free(self.endpoint, url)
        self._own_tlog = isinstance(tlog, str | Path)
        self.tlog: TlogWriter | None = TlogWriter(tlog) if self._own_tlog else tlog  # type: ignore[arg-type]
        try:
            self.conn = mavutil.mavlink_connection(
                self.endpoint.mavutil_string(),
                baud=self.endpoint.baud,
                source_system=sysid,
                source_component=compid,
                autoreconnect=True,
                retries=retries,  # tcp: connection attempts, one second apart
            )
        except (OSError, ValueError) as exc:
            raise LinkError(f"cannot open {url}: {exc}") from None
        except Exception as exc:  # serial errors are not OSError subclasses
            raise LinkError(f"cannot open {url}: {exc}") from None
        # mavutil gives its port a MAVLink object of the dialect it picked from the
        # environment at its import (MAVLink 1 unless MAVLINK20 was set).  Framing is ours,
        # but anything using the port's own helpers gets our MAVLink 2 dialect, explicitly.
        self.conn.mav = self.codec.m.MAVLink(self.conn, srcSystem=sysid, srcComponent=compid)
        self.conn.mav.robust_parsing = True
        self.conn.WIRE_PROTOCOL_VERSION = self.codec.m.WIRE_PROTOCOL_VERSION
        self.conn.first_byte = False  # no version auto-switching (it sets MAVLINK20 itself)
        port = getattr(self.conn, "port", None)
        if isinstance(port, socket.socket) and port.type == socket.SOCK_DGRAM:
            try:
                port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, UDP_RCVBUF_BYTES)
            except OSError:
                pass
        self.peers: dict[int, float] = {}  # sysid -> last time a valid frame came from it
        self.closed = False
        self._sock = (
            port if isinstance(port, socket.socket) and port.type == socket.SOCK_DGRAM else None
        )
        self.lock_peer = bool(lock_peer) and self._sock is not None
        self.peer_timeout_s = float(peer_timeout_s)
        self.peer_addr: tuple | None = None  # the locked address (lock_peer)
        self._peer_seen = -1e18
        # kernel_timestamps (UDP with lock_peer): when the last datagram read reached the
        # socket (CLOCK_REALTIME ns), for latency measurements that start at the wire
        self._stamps = bool(kernel_timestamps) and self.lock_peer and _SCM_TIMESTAMPNS > 0
        self.last_rx_unix_ns = 0
        self.rx_unix_ns: list[int] = []  # with the stamps: each frame's of the last read
        self.coalesce = bool(coalesce) and self._sock is not None
        self._out = bytearray()
        if self._stamps:
            self._sock.setsockopt(socket.SOL_SOCKET, _SCM_TIMESTAMPNS, 1)

    # ------------------------------------------------------------------ sending
    @property
    def sysid(self) -> int:
        return self.builder.sysid

    def fileno(self) -> int:
        return self.conn.fd if self.conn.fd is not None else self.conn.port.fileno()

    def send(self, item: Any) -> int:
        """Encode an event/command/link message (or a pymavlink message object) and send
        it; returns the number of frames."""
        if hasattr(item, "pack") and hasattr(item, "get_type"):
            parts = [self.codec.encode_message(item)]
        else:
            parts = self.codec.encode(item)
        for msgid, crc_extra, payload in parts:
            self.send_raw(self.builder.build(msgid, crc_extra, payload))
        return len(parts)

    def send_raw(self, frame: bytes) -> None:
        """Write bytes as they are (one datagram on UDP; with ``coalesce``, into the next
        datagram) and log them."""
        if self.coalesce:
            if len(self._out) + len(frame) > COALESCE_BYTES:
                self.flush()
            self._out += frame
            self.counters["tx_frames"] += 1
            if self.tlog is not None:
                self.tlog.write(frame)
            return
        if not self._write(frame):
            return
        self.counters["tx_frames"] += 1
        if self.tlog is not None:
            self.tlog.write(frame)

    def flush(self) -> None:
        """Send what ``coalesce`` holds (nothing otherwise)."""
        if self._out:
            data, self._out = bytes(self._out), bytearray()
            self._write(data)

    def _write(self, data: bytes) -> bool:
        """One datagram (or the bytes on a stream); False when it could not go."""
        if self.lock_peer and self.endpoint.scheme == "udpin":
            if self.peer_addr is None:  # no vehicle yet: nobody to send to
                self.counters["tx_no_peer"] += 1
                return False
            try:
                self._sock.sendto(data, self.peer_addr)
            except OSError:
                self.counters["tx_error"] += 1
                return False
        else:
            self.conn.write(data)
        return True

    # ------------------------------------------------------------------ receiving
    def recv_frames(self, max_reads: int = 10_000) -> list[Frame]:
        """All frames available now (non-blocking)."""
        out: list[Frame] = []
        conn = self.conn
        locked = self.lock_peer
        stamps = self.rx_unix_ns
        stamps.clear()
        for _ in range(max_reads):
            try:
                if self._stamps:
                    data, anc, _flags, addr = self._sock.recvmsg(UDP_MAX_DATAGRAM, 64)
                    for level, kind, value in anc:
                        if level == socket.SOL_SOCKET and kind == _SCM_TIMESTAMPNS:
                            sec, nsec = _TIMESPEC.unpack_from(value)
                            self.last_rx_unix_ns = sec * 1_000_000_000 + nsec
                elif locked:
                    data, addr = self._sock.recvfrom(UDP_MAX_DATAGRAM)
                else:
                    data = conn.recv(4096)
            except OSError as exc:
                if not (locked and exc.errno in _WOULD_BLOCK):
                    self.counters["rx_error"] += 1
                break
            if not data:
                break
            if isinstance(data, str):  # pymavlink returns "" or str on some paths
                data = data.encode("latin-1")
            self.counters["rx_datagrams"] += 1
            frames = self.parser.feed(data)
            if locked:
                frames = self._admit(addr, frames)
            if frames:
                out.extend(frames)
                if self._stamps:
                    stamps.extend([self.last_rx_unix_ns] * len(frames))
            if self.endpoint.is_stream and len(data) < 4096:
                break
        if out:
            tl = self.tlog
            now = time.monotonic()
            for fr in out:
                self.peers[fr.sysid] = now
                if tl is not None:
                    tl.write(fr.raw)
            self.counters["rx_frames"] += len(out)
        return out

    def _admit(self, addr: tuple, frames: list[Frame]) -> list[Frame]:
        """``lock_peer``: the frames of a datagram from ``addr`` that may be used."""
        now = time.monotonic()
        if addr == self.peer_addr:
            if frames:
                self._peer_seen = now
            return frames
        if self.peer_addr is not None and now - self._peer_seen < self.peer_timeout_s:
            self.counters["foreign_address"] += 1
            return []
        good = [f for f in frames if f.sysid != self.sysid and (f.signed or not self.signed)]
        if not good:
            return frames if self.peer_addr is None else []
        if self.peer_addr is not None:
            self.counters["peer_changed"] += 1
        self.peer_addr = addr
        self._peer_seen = now
        return frames

    def recv(self) -> list:
        """Decoded items of all frames available now (see :meth:`Codec.decode`)."""
        out: list = []
        dec = self.codec.decode
        for fr in self.recv_frames():
            out.extend(dec(fr))
        return out

    def wait(self, timeout_s: float) -> bool:
        """Block until data is readable or ``timeout_s`` passes."""
        try:
            r, _, _ = select.select([self.fileno()], [], [], max(0.0, timeout_s))
        except (OSError, ValueError):
            return False
        return bool(r)

    def poll(self, timeout_s: float = 0.0) -> list:
        """Wait up to ``timeout_s`` for data, then :meth:`recv`."""
        if timeout_s > 0 and not self.wait(timeout_s):
            return []
        return self.recv()

    def close(self) -> None:
        if self.closed:
            return
        try:
            self.flush()
        except OSError:
            pass
        self.closed = True
        try:
            self.conn.close()
        except Exception:
            pass
        if self._own_tlog and self.tlog is not None:
            self.tlog.close()

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _check_port_free(ep: Endpoint, url: str) -> None:
    """mavutil binds ``udpin`` ports with SO_REUSEADDR, so a second process on the same
    port would silently share (and steal) its datagrams: bind once without it first."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.bind((ep.host, ep.port))
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise LinkError(f"cannot open {url}: UDP port {ep.port} is in use") from None
        raise LinkError(f"cannot open {url}: {exc.strerror or exc}") from None


def wait_any(links: list[Link], timeout_s: float) -> list[Link]:
    """The links with readable data within ``timeout_s`` (select over all)."""
    if not links:
        return []
    try:
        r, _, _ = select.select([lk.fileno() for lk in links], [], [], max(0.0, timeout_s))
    except (OSError, ValueError):
        return []
    fds = set(r)
    return [lk for lk in links if lk.fileno() in fds]
