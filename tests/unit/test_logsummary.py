"""Log summaries of the real logs (tests/data/README.md gives their contents) and of our
own, what the filter needs from them, and one clear line for everything that is no log."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from coopnav_mav.link.logformats import conflicting_ids, pymavlink_tlog_count
from coopnav_tools import replay
from coopnav_tools.logread import DATAFLASH, TLOG
from coopnav_tools.logsummary import render_text, summarize

from replaykit import write_world_tlog
from testkit import DATA_DIR, REPO

MAV = DATA_DIR / "mavlink"
SITL = MAV / "uavlogviewer_vtol_sitl.tlog"
DRONEKIT = MAV / "dronekit_flight_replay.tlog"
BIN = MAV / "dronekit_la_log171.bin"


def _need(s, what):
    return next(n for n in s.needs if n.what == what)


def test_our_dialect_and_ardupilotmega_agree_on_every_shared_id():
    assert conflicting_ids() == []


def test_ardupilot_sitl_tlog():
    s = summarize(SITL)
    assert s.format == TLOG and not s.companion_ready
    assert s.n_messages == 23894
    assert (s.count("GPS_RAW_INT"), s.count("RAW_IMU"), s.count("SCALED_IMU2")) == (799, 795, 796)
    assert (s.count("HEARTBEAT"), s.count("PARAM_VALUE"), s.count("SIMSTATE")) == (199, 1147, 889)
    assert s.count("HIL_SENSOR") == 0 and s.count("GPS2_RAW") == 0
    assert s.duration_s == pytest.approx(207.6, abs=0.1)
    j = s.to_json()
    assert j["t_first_utc"].startswith("2018-08-08T14:06:01")
    assert j["t_last_utc"].startswith("2018-08-08T14:09:29")
    gps = j["messages"]["GPS_RAW_INT"]
    assert gps["rate_hz"] == pytest.approx(799 / s.duration_s) and gps["systems"] == [1]
    assert dict(s.mavlink_versions) == {"1": 23894} and s.bad_chunks == 0
    assert [(x.sysid, x.compid, x.kind) for x in s.systems] == [(1, 1, "ardupilotmega fixed wing")]
    imu = _need(s, "IMU")
    assert not imu.present and "RAW_IMU 795" in imu.detail and "SCALED_IMU2 796" in imu.detail
    assert "GPS_RAW_INT 799" in _need(s, "raw GNSS").detail
    assert "only from system 1" in _need(s, "UGV state").detail
    assert not _need(s, "UWB ranges").present
    assert any("loosely coupled replay would be possible; not built" in c for c in s.can_do)
    assert "GPS_RAW_INT + RAW_IMU/SCALED_IMU2" in s.can_do[0]
    assert "no UWB: no cooperative part" in s.can_do
    json.dumps(j, allow_nan=False)


def test_real_radio_log_bad_chunks_as_pymavlink_counts_them():
    s = summarize(DRONEKIT)
    py = pymavlink_tlog_count(DRONEKIT)
    assert s.bad_chunks == py["BAD_DATA"] == 1314
    assert s.n_messages == sum(py.values()) - py["BAD_DATA"]
    for name in ("GPS_RAW_INT", "RAW_IMU", "HEARTBEAT", "RADIO_STATUS", "LOCAL_POSITION_NED"):
        assert s.count(name) == py[name], name
    assert (s.count("GPS_RAW_INT"), s.count("HEARTBEAT")) == (2858, 2421)
    assert s.bad_crc_ids == (("RESOURCE_REQUEST", 1314),)
    assert s.torn_tail_bytes == 19
    kinds = {(x.sysid, x.compid): x.kind for x in s.systems}
    assert kinds[1, 1] == "ardupilotmega quadrotor" and kinds[255, 0] == "gcs"
    assert s.duration_s == pytest.approx(1377.0, abs=1.0)
    text = render_text(s)
    assert "bad chunks: 1,314" in text and "torn last record: 19 bytes" in text


def test_dataflash_bin_is_recognised_named_and_read(tmp_path):
    s = summarize(BIN)
    assert s.format == DATAFLASH and s.format_name == "ArduPilot DataFlash log (.bin)"
    assert (s.count("IMU"), s.count("IMU2"), s.count("IMU3")) == (11916, 11916, 11916)
    assert (s.count("GPS"), s.count("PARM")) == (1199, 491)
    assert "V3.3-dev" in s.firmware
    assert s.duration_s == pytest.approx(242.6, abs=0.5)
    assert any("DataFlash" in c for c in s.can_do)
    assert any("GPS + IMU/IMU2/IMU3: a loosely coupled replay" in c for c in s.can_do)
    shutil.copyfile(BIN, tmp_path / "renamed.tlog")  # the content decides, not the name
    assert summarize(tmp_path / "renamed.tlog").format == DATAFLASH
    # a .bin cut short still reads (fewer messages), or fails with one line
    (tmp_path / "cut.bin").write_bytes(BIN.read_bytes()[:1_000_003])
    cut = summarize(tmp_path / "cut.bin")
    assert 0 < cut.n_messages < s.n_messages


def test_our_own_tlog_has_everything_the_companion_needs(tmp_path):
    write_world_tlog(tmp_path / "own.tlog", seconds=6.0)
    s = summarize(tmp_path / "own.tlog")
    assert s.companion_ready and all(n.present for n in s.needs)
    assert dict(s.mavlink_versions) == {"2": s.n_messages}
    assert {(x.sysid, x.compid) for x in s.systems} == {(1, 1), (1, 191), (2, 1)}
    assert s.count("HIL_SENSOR") == 600 and s.count("COOPNAV_GNSS_EPOCH") == 2 * 6
    assert "the companion can run on it" in s.can_do[0]
    assert "the companion can run on this log" in render_text(s)


# --------------------------------------------------------------------- not a log: exit 2


def _cli(argv, capsys) -> tuple[int, str, str]:
    rc = replay.main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


@pytest.mark.parametrize(
    "make",
    [
        lambda p: None,
        lambda p: p.mkdir(),
        lambda p: p.write_bytes(b""),
        lambda p: p.write_text("time,lat,lon\n" + "1,2,3\n" * 50),
        lambda p: p.write_bytes(
            np.random.default_rng(5).integers(0, 256, 3000, np.uint8).tobytes()
        ),
        lambda p: p.write_bytes(b"\xa3\x95\x80" + bytes(range(256)) * 8),  # a broken .bin
    ],
    ids=["missing", "directory", "empty", "text", "random", "broken-bin"],
)
def test_what_is_no_log_exits_2_with_one_line(tmp_path, capsys, make):
    p = tmp_path / "x.tlog"
    make(p)
    rc, out, err = _cli([str(p)], capsys)
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("coopnav replay: error: ") and str(p) in err


def test_fuzz_never_a_traceback(tmp_path, capsys):
    rng = np.random.default_rng(21)
    real = SITL.read_bytes()
    for k in range(30):
        p = tmp_path / f"f{k}.tlog"
        n = int(rng.integers(1, 4000))
        data = rng.integers(0, 256, n, np.uint8).tobytes()
        if k % 3 == 0:  # a real log with noise inside
            at = int(rng.integers(0, 20_000))
            data = real[:at] + data + real[at : at + 20_000]
        p.write_bytes(data)
        rc, _out, err = _cli([str(p)], capsys)
        assert rc in (0, 2) and "Traceback" not in err
        assert rc == 0 or err.count("\n") == 1


def test_a_readable_log_exits_0_even_if_the_filter_cannot_run(capsys):
    rc, out, err = _cli([str(SITL), str(BIN)], capsys)
    assert rc == 0 and err == ""
    assert "the companion cannot run on this log" in out and "DataFlash" in out


def test_one_bad_log_among_good_ones_is_reported_and_exits_2(tmp_path, capsys):
    rc, out, err = _cli([str(SITL), str(tmp_path / "nope.tlog")], capsys)
    assert rc == 2 and "GPS_RAW_INT" in out and "nope.tlog: no such file" in err


@pytest.mark.integration
def test_the_real_entry_point_prints_no_traceback(tmp_path):
    (tmp_path / "r.tlog").write_bytes(bytes(range(256)) * 10)
    r = subprocess.run(
        [sys.executable, "-m", "coopnav_tools.replay", str(tmp_path / "r.tlog")],
        capture_output=True, text=True, cwd=REPO, timeout=120,
    )  # fmt: skip
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr
