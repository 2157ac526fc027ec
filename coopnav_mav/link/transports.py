"""MAVLink links: a pymavlink ``mavutil`` port (the connection-string parser and socket/serial
handling) carrying our own framing, codec, signing and tlog.

Connection strings (mavutil's): ``udpin:HOST:PORT`` (listen; replies go to every peer that
has sent to us), ``udpout:HOST:PORT`` (send to; replies come back to our ephemeral port),
``udp:HOST:PORT`` (= udpin), ``tcp:HOST:PORT`` (connect), ``tcpin:HOST:PORT`` (listen), and
a serial device ``/dev/ttyX[,BAUD]`` (default 57600).  Only mavutil's socket/serial object
is used: each UDP datagram is parsed on its own by :class:`framing.FrameParser`, whose
counters (and the codec's) are in :attr:`Link.counters`.
"""

from __future__ import annotations

import re
import select
import socket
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
        """Write bytes as they are (one datagram on UDP) and log them."""
        self.conn.write(frame)
        self.counters["tx_frames"] += 1
        if self.tlog is not None:
            self.tlog.write(frame)

    # ------------------------------------------------------------------ receiving
    def recv_frames(self, max_reads: int = 10_000) -> list[Frame]:
        """All frames available now (non-blocking)."""
        out: list[Frame] = []
        conn = self.conn
        for _ in range(max_reads):
            try:
                data = conn.recv(4096)
            except OSError:
                self.counters["rx_error"] += 1
                break
            if not data:
                break
            if isinstance(data, str):  # pymavlink returns "" or str on some paths
                data = data.encode("latin-1")
            self.counters["rx_datagrams"] += 1
            frames = self.parser.feed(data)
            if frames:
                out.extend(frames)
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
