"""``Link(lock_peer=True)``: locked onto the first address that sent a valid frame; others
dropped and never answered; a new address taken only after the lock lapses; with a key,
only a signed frame locks."""

from __future__ import annotations

import socket
import time

import pytest

from coopnav_mav.link.codec import Codec
from coopnav_mav.link.framing import FrameBuilder
from coopnav_mav.link.signing import Signer, parse_key
from coopnav_mav.link.transports import Link

from testkit import free_udp_port

pytestmark = pytest.mark.integration
KEY = parse_key("11" * 32)


def _sock() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.2)
    return s


def _hb(builder: FrameBuilder) -> bytes:
    c = Codec()
    return builder.build(*c.encode_message(c.m.MAVLink_heartbeat_message(2, 0, 0, 0, 4, 3)))


def _got(s: socket.socket) -> bool:
    try:
        s.recv(4096)
        return True
    except (TimeoutError, BlockingIOError):
        return False


def _recv(link: Link, n_tries: int = 20) -> list:
    for _ in range(n_tries):
        link.wait(0.05)
        frames = link.recv_frames()
        if frames:
            return frames
    return []


def test_the_lock_holds_against_other_addresses_and_lapses():
    port = free_udp_port()
    a, b = _sock(), _sock()
    with Link(f"udpin:127.0.0.1:{port}", sysid=250, compid=191, lock_peer=True,
              peer_timeout_s=0.5) as lk:  # fmt: skip
        lk.send(lk.codec.m.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
        assert lk.counters["tx_no_peer"] == 1  # nobody to answer yet
        a.sendto(b"\xfd garbage", ("127.0.0.1", port))
        assert _recv(lk, 3) == [] and lk.peer_addr is None  # garbage locks nothing
        a.sendto(_hb(FrameBuilder(1, 1)), ("127.0.0.1", port))
        assert len(_recv(lk)) == 1 and lk.peer_addr == a.getsockname()
        b.sendto(_hb(FrameBuilder(1, 1)), ("127.0.0.1", port))  # a spoofer
        assert _recv(lk, 5) == [] and lk.counters["foreign_address"] == 1
        lk.send(lk.codec.m.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
        assert _got(a) and not _got(b)  # replies go to the vehicle only
        time.sleep(0.6)  # the vehicle silent: the lock lapses
        b.sendto(_hb(FrameBuilder(1, 1)), ("127.0.0.1", port))
        assert len(_recv(lk)) == 1 and lk.peer_addr == b.getsockname()
        assert lk.counters["peer_changed"] == 1
    a.close()
    b.close()


def test_with_a_key_only_a_signed_frame_locks():
    port = free_udp_port()
    a, b = _sock(), _sock()
    with Link(f"udpin:127.0.0.1:{port}", sysid=250, compid=191, signing_key=KEY,
              lock_peer=True) as lk:  # fmt: skip
        a.sendto(_hb(FrameBuilder(1, 1)), ("127.0.0.1", port))  # unsigned HEARTBEAT: taken...
        assert len(_recv(lk)) == 1 and lk.peer_addr is None  # ... but it locks nothing
        b.sendto(_hb(FrameBuilder(1, 1, Signer(KEY))), ("127.0.0.1", port))
        assert len(_recv(lk)) == 1 and lk.peer_addr == b.getsockname()
    a.close()
    b.close()
