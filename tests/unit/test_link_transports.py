"""Links over real UDP on 127.0.0.1 (those tests are marked integration): connection strings, exchange, signing, garbage."""

from __future__ import annotations

import socket

import numpy as np
import pytest

from coopnav_mav.core.types import ImuSample
from coopnav_mav.link.messages import EpochAck
from coopnav_mav.link.transports import Link, LinkError, parse_url

from testkit import free_udp_port

KEY = bytes(range(32))
T0 = 2200 * 604800.0


def _drain(link, want, timeout_s=5.0):
    got = []
    for _ in range(int(timeout_s / 0.05)):
        got += link.poll(0.05)
        if len(got) >= want:
            break
    return got


@pytest.mark.parametrize(
    ("url", "scheme", "host", "port"),
    [
        ("udpin:127.0.0.1:14550", "udpin", "127.0.0.1", 14550),
        ("udp:0.0.0.0:14550", "udpin", "0.0.0.0", 14550),
        ("udpout:localhost:14540", "udpout", "localhost", 14540),
        ("tcp:127.0.0.1:5760", "tcp", "127.0.0.1", 5760),
        ("tcpin:0.0.0.0:5760", "tcpin", "0.0.0.0", 5760),
    ],
)
def test_parse_url_accepts_mavutil_strings(url, scheme, host, port):
    ep = parse_url(url)
    assert (ep.scheme, ep.host, ep.port) == (scheme, host, port)


def test_parse_url_serial():
    ep = parse_url("/dev/ttyUSB0,921600")
    assert (ep.scheme, ep.device, ep.baud) == ("serial", "/dev/ttyUSB0", 921600)
    assert parse_url("/dev/ttyACM0").baud == 57600


@pytest.mark.parametrize(
    "url", ["", "udpin", "udpin:127.0.0.1", "udpin:127.0.0.1:0", "udpin:1.2.3.4:99999",
            "http://x:1", "udpout:host:port", "/dev/ttyUSB0,fast", "127.0.0.1:14550"],
)  # fmt: skip
def test_parse_url_rejects_bad_strings(url):
    with pytest.raises(LinkError):
        parse_url(url)


@pytest.mark.integration
def test_udpin_udpout_exchange_both_ways():
    port = free_udp_port()
    with (
        Link(f"udpin:127.0.0.1:{port}", sysid=1) as server,
        Link(f"udpout:127.0.0.1:{port}", sysid=250, compid=191) as client,
    ):
        client.send(EpochAck(T0, 1, "hold"))  # the server learns the client's address
        (ack,) = _drain(server, 1)
        assert ack == EpochAck(T0, 1, "hold", 2, 1)
        assert server.peers.keys() == {250}
        for k in range(20):
            server.send(ImuSample(T0 + 0.01 * k, 0.01, np.zeros(3), np.zeros(3)))
        got = _drain(client, 20)
        assert [round(g.t_gps_s - T0, 4) for g in got] == [round(0.01 * k, 4) for k in range(20)]
        assert server.counters["tx_frames"] == 20 and client.counters["rx_frames"] == 20


@pytest.mark.integration
def test_signed_link_rejects_unsigned_and_foreign_keys():
    port = free_udp_port()
    with (
        Link(f"udpin:127.0.0.1:{port}", sysid=2, signing_key=KEY) as server,
        Link(f"udpout:127.0.0.1:{port}", sysid=250, signing_key=KEY) as good,
        Link(f"udpout:127.0.0.1:{port}", sysid=251) as plain,
        Link(f"udpout:127.0.0.1:{port}", sysid=252, signing_key=bytes(32)) as wrong,
    ):
        plain.send(EpochAck(T0, 1, "hold"))
        wrong.send(EpochAck(T0, 2, "hold"))
        good.send(EpochAck(T0, 3, "hold"))
        got = _drain(server, 1)
        got += server.poll(0.2)
        assert [g.epoch_seq for g in got] == [3]
        assert server.counters["unsigned"] == 1 and server.counters["bad_signature"] == 1


@pytest.mark.integration
def test_garbage_datagrams_are_counted_and_the_link_keeps_working():
    port = free_udp_port()
    rng = np.random.default_rng(5)
    with (
        Link(f"udpin:127.0.0.1:{port}", sysid=1) as server,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw,
        Link(f"udpout:127.0.0.1:{port}", sysid=250) as client,
    ):
        for _ in range(50):
            raw.sendto(rng.bytes(int(rng.integers(1, 300))), ("127.0.0.1", port))
        raw.sendto(b"\xfd\x09", ("127.0.0.1", port))  # a truncated header
        client.send(EpochAck(T0, 9, "goto"))
        got = _drain(server, 1)
        assert [g.epoch_seq for g in got] == [9]
        bad = sum(server.counters[k] for k in ("bad_prefix", "bad_crc", "truncated", "unknown_id"))
        assert bad >= 50


@pytest.mark.integration
def test_cannot_open_is_a_link_error():
    port = free_udp_port()
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", port))  # bound, not listening: connection refused
        with pytest.raises(LinkError):
            Link(f"tcp:127.0.0.1:{port}", sysid=1, retries=0)


def test_mavlink2_without_the_environment_variable():
    """Importing the link sets no MAVLINK20 (global state at import); a Link's port still
    speaks MAVLink 2 through its own dialect object."""
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}
    code = (
        "import os, coopnav_mav.link.transports as t; "
        f"lk = t.Link('udpout:127.0.0.1:{free_udp_port()}', sysid=7); "
        "hb = lk.conn.mav.heartbeat_encode(6, 8, 0, 0, 4); "
        "print('MAVLINK20' in os.environ, hb.pack(lk.conn.mav)[0]); lk.close()"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", str(0xFD)]  # no env change; a MAVLink 2 frame
