"""MAVLink 2 signing: the published vector, pymavlink interop, and the rejection policy."""

from __future__ import annotations

import numpy as np
import pytest

from coopnav_mav.core.types import ImuSample
from coopnav_mav.link.codec import Codec
from coopnav_mav.link.framing import FrameBuilder, FrameParser
from coopnav_mav.link.messages import EpochAck
from coopnav_mav.link.signing import Signer, SigningKeyError, Verifier, parse_key, signature

KEY_HEX = "0001f2e3d4c5b6a79800707634320016224200ccff7a0052757374004d4156b3"
KEY = bytes.fromhex(KEY_HEX)
SIGNED_HB = bytes.fromhex("fd090100ef0102000000050000000203590303c98b00ffffffffffff2718b168ccf5")
T0 = 2200 * 604800.0


def _heartbeat(c):
    return c.encode_message(c.m.MAVLink_heartbeat_message(2, 3, 0x59, 5, 3, 3))


def test_signed_heartbeat_vector_byte_exact():
    """rust-mavlink's signing vector (mavlink_vectors #1): sha256(key || 28 bytes)[:6]."""
    assert signature(KEY, SIGNED_HB[:-6]).hex() == "2718b168ccf5"
    c = Codec()
    signer = Signer(KEY, link_id=0)
    signer.timestamp = 0xFFFFFFFFFFFF - 1  # the next frame gets the vector's timestamp
    b = FrameBuilder(1, 2, signer)
    b.seq = 239
    assert b.build(*_heartbeat(c)) == SIGNED_HB


def test_vector_verifies_and_pymavlink_accepts_our_signed_frames():
    c = Codec()
    v = Verifier(KEY)
    assert v.check(SIGNED_HB, 0, 1, 2) is None
    frame = FrameBuilder(1, 1, Signer(KEY)).build(*c.encode(EpochAck(T0, 3, "hold"))[0])
    mav = c.m.MAVLink(None)
    mav.signing.secret_key = KEY
    mav.signing.allow_unsigned_callback = lambda *_: False
    (msg,) = mav.parse_buffer(frame)
    assert msg.get_type() == "COOPNAV_EPOCH_ACK" and msg._signed


def test_pymavlink_signed_frames_pass_our_verifier():
    c = Codec()
    mav = c.m.MAVLink(None, srcSystem=250, srcComponent=191)
    mav.signing.secret_key = KEY
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = Signer(KEY).timestamp
    cmd = mav.command_long_encode(2, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    p = FrameParser(c.crc_extra, verifier=Verifier(KEY), counters=c.counters)
    (fr,) = p.feed(cmd.pack(mav))
    assert fr.signed and c.message(fr).command == 400


def _parser(allow=None):
    c = Codec()
    v = Verifier(KEY) if allow is None else Verifier(KEY, allow)
    return c, FrameParser(c.crc_extra, verifier=v, counters=c.counters)


def test_unsigned_commands_are_rejected_heartbeats_allowed():
    c, p = _parser()
    plain = FrameBuilder(250, 191)
    cmd = c.encode_message(c.m.MAVLink_command_long_message(2, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    assert p.feed(plain.build(*cmd)) == []
    assert len(p.feed(plain.build(*_heartbeat(c)))) == 1
    assert c.counters["unsigned"] == 1


def test_wrong_key_is_rejected():
    c, p = _parser()
    other = FrameBuilder(250, 191, Signer(bytes(32)))
    assert p.feed(other.build(*c.encode(EpochAck(T0, 1, "hold"))[0])) == []
    assert c.counters["bad_signature"] == 1


def test_replayed_and_old_timestamps_are_rejected():
    c, p = _parser()
    b = FrameBuilder(250, 191, Signer(KEY))
    f1 = b.build(*c.encode(EpochAck(T0, 1, "hold"))[0])
    f2 = b.build(*c.encode(EpochAck(T0, 2, "hold"))[0])
    assert len(p.feed(f2)) == 1
    assert p.feed(f2) == []  # the same frame again
    assert p.feed(f1) == []  # an older timestamp on the same stream
    assert c.counters["replay"] == 2
    # a new stream more than a minute behind our clock is a replay too
    old = bytearray(
        FrameBuilder(250, 191, Signer(KEY, link_id=7)).build(*c.encode(EpochAck(T0, 3, "hold"))[0])
    )
    ts = int.from_bytes(old[-12:-6], "little") - 120 * 100_000
    old[-12:-6] = ts.to_bytes(6, "little")
    old[-6:] = signature(KEY, old[:-6])  # correctly signed, just recorded long ago
    assert p.feed(bytes(old)) == []
    assert c.counters["replay"] == 3


def test_a_forged_future_timestamp_does_not_lock_out_the_real_sender():
    """pymavlink records a stream's timestamp before checking the signature; we do not."""
    c, p = _parser()
    real = FrameBuilder(250, 191, Signer(KEY))
    forged = bytearray(real.build(*c.encode(EpochAck(T0, 1, "hold"))[0]))
    forged[-12:-6] = (0xFFFFFFFFFFFE).to_bytes(6, "little")  # signature now wrong
    assert p.feed(bytes(forged)) == []
    assert c.counters["bad_signature"] == 1
    assert len(p.feed(real.build(*c.encode(EpochAck(T0, 2, "hold"))[0]))) == 1


def test_signed_frames_from_a_keyless_parser_still_decode():
    c = Codec()
    frame = FrameBuilder(1, 1, Signer(KEY)).build(
        *c.encode(ImuSample(T0, 0.01, np.zeros(3), np.zeros(3)))[0]
    )
    (fr,) = FrameParser(c.crc_extra).feed(frame)
    assert fr.signed and len(c.decode(fr)) == 1


def test_parse_key_forms(tmp_path):
    assert parse_key(KEY_HEX) == KEY
    assert parse_key("0x" + KEY_HEX.upper()) == KEY
    (tmp_path / "k.hex").write_text(KEY_HEX + "\n")
    assert parse_key(str(tmp_path / "k.hex")) == KEY
    (tmp_path / "k.bin").write_bytes(KEY)
    assert parse_key(str(tmp_path / "k.bin")) == KEY
    for bad in ("abc", KEY_HEX[:-1], str(tmp_path / "missing"), "zz" * 32):
        with pytest.raises(SigningKeyError):
            parse_key(bad)
    (tmp_path / "short").write_bytes(b"x" * 31)
    with pytest.raises(SigningKeyError):
        parse_key(str(tmp_path / "short"))
