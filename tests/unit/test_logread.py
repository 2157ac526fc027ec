"""Reading logs robustly: real tlogs against pymavlink, corrupt chunks, logs cut anywhere,
signed and unknown frames, and format detection by content."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

from coopnav_mav.link.codec import Codec
from coopnav_mav.link.framing import FrameBuilder
from coopnav_mav.link.logformats import message_table
from coopnav_mav.link.signing import Signer
from coopnav_mav.link.tlog import TlogWriter
from coopnav_tools.logread import (
    DATAFLASH,
    TLOG,
    LogError,
    TlogReader,
    detect_format,
    frame_header,
)

from replaykit import write_world_tlog
from testkit import DATA_DIR

MAV = DATA_DIR / "mavlink"
SITL = MAV / "uavlogviewer_vtol_sitl.tlog"
DRONEKIT = MAV / "dronekit_flight_replay.tlog"
DATAFLASH_BIN = MAV / "dronekit_la_log171.bin"


def _read(path) -> tuple[list[tuple[float, bytes]], list[int], TlogReader]:
    """Records, the byte offset where each one ends, and the reader (its stats)."""
    r = TlogReader(path)
    recs, ends = [], []
    for rec in r:
        recs.append(rec)
        ends.append(r.stats.pos_bytes)
    return recs, ends, r


def _pymavlink_types(path) -> list[str]:
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(str(path), robust_parsing=True)
    out = []
    while (m := conn.recv_msg()) is not None:
        out.append(m.get_type())
    conn.close()
    return out


def _names(recs) -> list[str]:
    table = message_table()
    return [table[frame_header(f)[1]].name for _, f in recs]


@pytest.fixture(scope="module")
def own_tlog(tmp_path_factory):
    path = tmp_path_factory.mktemp("own") / "own.tlog"
    write_world_tlog(path, seconds=8.0)
    return path


# ------------------------------------------------------------------------ real tlogs


def test_sitl_tlog_reads_as_pymavlink_reads_it():
    recs, _, r = _read(SITL)
    assert len(recs) == 23894 and r.stats.bad_chunks == 0 and r.stats.torn_tail_bytes == 0
    assert r.stats.v1 == 23894 and r.stats.v2 == 0
    assert _names(recs) == _pymavlink_types(SITL)  # the same messages in the same order
    t = np.array([t for t, _ in recs])
    assert np.all(np.diff(t) >= 0)
    assert t[0] == pytest.approx(1533737161.905, abs=1e-3)  # 2018-08-08 14:06:01.905 UTC


def test_dronekit_radio_log_resynchronises_over_1314_bad_chunks():
    recs, _, r = _read(DRONEKIT)
    py = _pymavlink_types(DRONEKIT)
    assert py.count("BAD_DATA") == 1314
    assert r.stats.bad_chunks == 1314  # as pymavlink counts them
    assert _names(recs) == [x for x in py if x != "BAD_DATA"]  # every good message, in order
    assert len(recs) == 76791 - 1314
    # each chunk is one whole record (8-byte time + a 13-byte MAVLink 1 frame of id 142 whose
    # CRC does not match any definition of 142 we have), and the log ends in a torn record
    assert dict(r.stats.bad_crc_ids) == {142: 1314}
    assert r.stats.bad_bytes == 1314 * 21
    assert r.stats.torn_tail_bytes == 19
    assert r.stats.pos_bytes == os.path.getsize(DRONEKIT)


def test_time_round_trips_to_the_microsecond(own_tlog):
    raw = own_tlog.read_bytes()
    recs, ends, _ = _read(own_tlog)
    for (t, f), end in zip(recs[:50], ends[:50], strict=True):
        us = int.from_bytes(raw[end - len(f) - 8 : end - len(f)], "big")
        assert round(t * 1e6) == us


# ------------------------------------------------------------------ logs cut anywhere


def _cuts(ends: list[int], rng: np.random.Generator, n: int) -> list[int]:
    """Random offsets, plus ones just inside a timestamp and just inside a frame."""
    picks = rng.integers(1, ends[-1], n).tolist()
    for k in rng.integers(1, len(ends) - 1, 8):
        picks += [ends[k] + 3, ends[k] + 8 + 4, ends[k] + 8, ends[k], ends[k] - 1]
    return sorted(set(picks))


@pytest.mark.parametrize("source", ["sitl", "own"])
def test_a_log_cut_anywhere_replays_to_its_last_whole_frame(source, own_tlog, tmp_path):
    path = SITL if source == "sitl" else own_tlog
    recs, ends, _ = _read(path)
    raw = path.read_bytes()
    cut_path = tmp_path / "cut.tlog"
    for cut in _cuts(ends, np.random.default_rng(7), 40):
        cut_path.write_bytes(raw[:cut])
        got, _, r = _read(cut_path)
        k = int(np.searchsorted(ends, cut, side="right"))  # records that end by the cut
        assert got == recs[:k], cut
        assert r.stats.bad_chunks == 0, cut
        assert r.stats.torn_tail_bytes == cut - (ends[k - 1] if k else 0), cut


def test_a_cut_real_radio_log_still_counts_its_chunks(tmp_path):
    recs, ends, _ = _read(DRONEKIT)
    cut = ends[30000] + 8 + 3  # mid-frame
    p = tmp_path / "cut.tlog"
    p.write_bytes(DRONEKIT.read_bytes()[:cut])
    got, _, r = _read(p)
    assert got == recs[:30001]
    assert 0 < r.stats.bad_chunks < 1314 and r.stats.torn_tail_bytes == 11


# ---------------------------------------------------------------- garbage and odd frames


def test_garbage_between_and_inside_records(own_tlog, tmp_path):
    recs, ends, _ = _read(own_tlog)
    raw = own_tlog.read_bytes()
    rng = np.random.default_rng(3)
    at = sorted(rng.choice(np.arange(10, len(ends) - 10), 25, replace=False).tolist())
    out, prev, inserted = bytearray(), 0, 0
    for k in at:
        junk = rng.integers(0, 256, int(rng.integers(1, 300))).astype(np.uint8).tobytes()
        junk = junk.replace(b"\xfd", b"\x00").replace(b"\xfe", b"\x01")  # only pure noise
        out += raw[prev : ends[k]] + junk
        prev = ends[k]
        inserted += len(junk)
    out += raw[prev:]
    p = tmp_path / "noisy.tlog"
    p.write_bytes(bytes(out))
    got, _, r = _read(p)
    assert got == recs
    assert (r.stats.bad_chunks, r.stats.bad_bytes) == (25, inserted)
    # one flipped byte inside one frame loses that record only, counted as one chunk
    flipped = bytearray(raw)
    k = len(ends) // 2
    flipped[ends[k] - 4] ^= 0x5A
    p.write_bytes(bytes(flipped))
    got, _, r = _read(p)
    assert got == recs[:k] + recs[k + 1 :]
    assert r.stats.bad_chunks == 1


def test_signed_mavlink2_and_unknown_ids(tmp_path):
    c = Codec()
    m = c.m
    signed = FrameBuilder(1, 191, Signer(bytes(range(32)), link_id=1))
    plain = FrameBuilder(2, 1)
    hb = m.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)
    unknown = bytearray(plain.build(0, 0, b"\x01\x02\x03"))
    unknown[7:10] = (44499).to_bytes(3, "little")  # an id no dialect here defines
    p = tmp_path / "s.tlog"
    with TlogWriter(p) as w:
        for k in range(5):
            w.write(signed.build(*c.encode_message(hb)), t_unix_us=1_700_000_000_000_000 + k)
        w.write(bytes(unknown), t_unix_us=1_700_000_000_000_010)
        w.write(plain.build(*c.encode_message(hb)), t_unix_us=1_700_000_000_000_020)
    got, _, r = _read(p)
    assert len(got) == 7
    assert (r.stats.signed, r.stats.v2, r.stats.unknown_id, r.stats.bad_chunks) == (5, 7, 1, 0)
    assert [frame_header(f)[1] for _, f in got] == [0] * 5 + [44499, 0]


# ------------------------------------------------------------------- format detection


def test_formats_are_named_by_content_not_extension(tmp_path):
    assert detect_format(SITL) == TLOG
    assert detect_format(DRONEKIT) == TLOG
    assert detect_format(DATAFLASH_BIN) == DATAFLASH
    shutil.copyfile(DATAFLASH_BIN, tmp_path / "flight.tlog")
    shutil.copyfile(SITL, tmp_path / "flight.bin")
    assert detect_format(tmp_path / "flight.tlog") == DATAFLASH
    assert detect_format(tmp_path / "flight.bin") == TLOG
    # a tlog whose first 100 kB are noise is still a tlog
    noise = np.random.default_rng(1).integers(0, 256, 100_000).astype(np.uint8).tobytes()
    (tmp_path / "late.tlog").write_bytes(noise + SITL.read_bytes()[:50_000])
    assert detect_format(tmp_path / "late.tlog") == TLOG


def _raw_frames() -> bytes:
    c = Codec()
    hb = c.m.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3)
    b = FrameBuilder(1, 1)
    return b"".join(b.build(*c.encode_message(hb)) for _ in range(5))


@pytest.mark.parametrize(
    ("make", "says"),
    [
        (lambda p: None, "no such file"),
        (lambda p: p.mkdir(), "is a directory"),
        (lambda p: p.write_bytes(b""), "empty"),
        (lambda p: p.write_text("lat,lon\n1,2\n" * 100), "text file"),
        (lambda p: p.write_bytes(b"\x00\x01\x02"), "too short"),
        (lambda p: p.write_bytes(os.urandom(0) + bytes(range(256)) * 40), "unknown format"),
        (lambda p: p.write_bytes(_raw_frames()), "without tlog timestamps"),
    ],
)
def test_what_is_not_a_log_is_one_clear_line(tmp_path, make, says):
    p = tmp_path / "x.tlog"
    make(p)
    with pytest.raises(LogError) as exc:
        detect_format(p)
    msg = str(exc.value)
    assert says in msg and "\n" not in msg and str(p) in msg


def test_random_bytes_never_raise_anything_but_log_error(tmp_path):
    rng = np.random.default_rng(11)
    p = tmp_path / "fuzz.tlog"
    for n in (1, 7, 16, 100, 5000, 70_000):
        p.write_bytes(rng.integers(0, 256, n).astype(np.uint8).tobytes())
        with pytest.raises(LogError):
            detect_format(p)
        recs = list(TlogReader(p))  # the reader itself never raises on garbage either
        assert recs == []
