"""Codec: dataclass <-> MAVLink round trips, byte-exact vectors, pymavlink cross-checks,
validation counters, and real tlogs."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopnav_mav.core import frames
from coopnav_mav.core.enums import STRATEGIES, NavHealth
from coopnav_mav.core.ins import body_rate_from_euler
from coopnav_mav.core.types import (
    AttitudeReport,
    GnssEpoch,
    ImuSample,
    NavSolution,
    PlannerStatus,
    SimStatus,
    StandaloneFix,
    Truth,
    UgvGoto,
    UgvHold,
    UwbRange,
    VehicleState,
)
from coopnav_mav.link import dialect
from coopnav_mav.link.codec import Codec, gps_from_unix_us, unix_us_from_gps
from coopnav_mav.link.framing import FrameBuilder, FrameParser
from coopnav_mav.link.layouts import FIELDS, Layouts
from coopnav_mav.link.messages import EpochAck
from coopnav_mav.link.tlog import iter_tlog

from testkit import DATA_DIR

MAVLINK_DATA = DATA_DIR / "mavlink"
T0 = 2200 * 604800.0 + 123456.25  # a GPS time in 2022
ORIGIN = frames.LocalFrame(np.radians(39.63), np.radians(-79.95), 300.0)


def _pipe(sysid=1):
    c = Codec()
    return c, FrameBuilder(sysid, 1), FrameParser(c.crc_extra, counters=c.counters)


def roundtrip(item, sysid=1, codec=None):
    c, b, p = _pipe(sysid)
    c = codec or c
    p.crc_extra = c.crc_extra
    p.counters = c.counters
    out = []
    for part in c.encode(item):
        for fr in p.feed(b.build(*part)):
            out.extend(c.decode(fr))
    return out, c


def _epoch(n, rng, seq=7, vehicle="uav"):
    sats = tuple(f"{'GREC'[i % 4]}{1 + i:02d}" for i in range(n))
    sat_pos = rng.normal(size=(n, 3))
    sat_pos *= 2.66e7 / np.linalg.norm(sat_pos, axis=1)[:, None]
    return GnssEpoch(
        t_gps_s=T0,
        vehicle=vehicle,
        epoch_seq=seq,
        sat_ids=sats,
        pseudorange_m=rng.uniform(2.0e7, 2.6e7, n),
        carrier_cycles=rng.uniform(-1e8, 1e8, n),
        doppler_hz=rng.uniform(-4000, 4000, n),
        cn0_dbhz=rng.uniform(25, 50, n),
        wavelength_m=np.full(n, 0.190293672798365),
        lock=rng.uniform(size=n) < 0.8,
        slip=rng.uniform(size=n) < 0.2,
        sat_pos_ecef_m=sat_pos,
        sat_vel_ecef_mps=rng.uniform(-3000, 3000, (n, 3)),
        sat_clock_m=rng.uniform(-3e5, 3e5, n),
    )


# ------------------------------------------------------------------ byte-exact vectors
def test_gps_raw_int_vector_decodes_and_reencodes_byte_exact():
    """mavlink_vectors #2 (pymavlink's javascript test, MAVLink 2, trailing-zero truncation)."""
    raw = bytes.fromhex(
        "fd1e0000052a9618000015cd5b0700000000000ccf0240f47b0050c300009019d611d304d2040309202d"
    )
    c = Codec(vehicles={42: "uav"})
    frs = FrameParser(c.crc_extra, counters=c.counters).feed(raw)
    assert len(frs) == 1 and (frs[0].sysid, frs[0].compid, frs[0].seq) == (42, 150, 5)
    msg = c.message(frs[0])
    assert (msg.lat, msg.lon, msg.alt, msg.eph, msg.epv) == (47123456, 8123456, 50000, 6544, 4566)
    assert (msg.vel, msg.cog, msg.satellites_visible, msg.fix_type) == (1235, 1234, 9, 3)
    (fix,) = c.decode(frs[0])
    lat, lon, h = frames.ecef2lla(fix.pos_ecef_m)
    assert np.degrees(lat) == pytest.approx(4.7123456, abs=1e-9)
    assert np.degrees(lon) == pytest.approx(0.8123456, abs=1e-9)
    assert float(h) == pytest.approx(50.0, abs=1e-6)  # no alt_ellipsoid: alt is used
    assert fix.hdop == pytest.approx(65.44) and fix.fix_type == 3
    assert fix.num_sats == 9 and fix.sat_ids_used == ()
    b = FrameBuilder(42, 150)
    b.seq = 5
    assert b.build(*c.encode_message(msg)) == raw


def test_heartbeat_vector_unsigned_byte_exact():
    c = Codec()
    m = c.m
    hb = m.MAVLink_heartbeat_message(2, 3, 0x59, 5, 3, 3)
    b = FrameBuilder(1, 2)
    b.seq = 239
    assert b.build(*c.encode_message(hb)).hex() == "fd090000ef01020000000500000002035903032e73"


# ------------------------------------------------------------------ round trips
@settings(max_examples=40, deadline=None)
@given(
    f=st.lists(st.floats(-150, 150), min_size=3, max_size=3),
    w=st.lists(st.floats(-30, 30), min_size=3, max_size=3),
    dt_us=st.integers(0, 10**9),
)
def test_imu_roundtrip(f, w, dt_us):
    t = T0 + dt_us * 1e-6
    (out,), _ = roundtrip(ImuSample(t, 0.01, np.array(f), np.array(w)))
    assert isinstance(out, ImuSample) and out.vehicle == "uav"
    assert out.t_gps_s == pytest.approx(t, abs=1e-6)
    np.testing.assert_allclose(out.f_b_mps2, f, rtol=1e-7, atol=1e-30)  # float32 on the wire
    np.testing.assert_allclose(out.w_ib_b_rps, w, rtol=1e-7, atol=1e-30)
    assert out.dt_s == 0.01  # first sample of the stream: the nominal interval


def test_imu_dt_from_consecutive_samples():
    c, b, p = _pipe()
    outs = []
    for k in range(3):
        e = ImuSample(T0 + 0.01 * k, 0.01, np.zeros(3), np.zeros(3))
        for part in c.encode(e):
            for fr in p.feed(b.build(*part)):
                outs += c.decode(fr)
    assert [round(o.dt_s, 6) for o in outs] == [0.01, 0.01, 0.01]
    # an older sample after a newer one is stale: dropped and counted
    for fr in p.feed(b.build(*c.encode(ImuSample(T0, 0.01, np.zeros(3), np.zeros(3)))[0])):
        assert c.decode(fr) == []
    assert c.counters["out_of_range"] == 1


@settings(max_examples=15, deadline=None)
@given(n=st.integers(0, 40), seed=st.integers(0, 2**32 - 1))
def test_gnss_epoch_roundtrip_exact(n, seed):
    e = _epoch(n, np.random.default_rng(seed))
    (out,), c = roundtrip(e)
    assert isinstance(out, GnssEpoch)
    assert (out.t_gps_s, out.vehicle, out.epoch_seq, out.sat_ids) == (T0, "uav", 7, e.sat_ids)
    for name in ("pseudorange_m", "carrier_cycles", "sat_pos_ecef_m", "sat_clock_m"):
        np.testing.assert_array_equal(getattr(out, name), getattr(e, name))  # float64 on wire
    for name in ("doppler_hz", "cn0_dbhz", "wavelength_m", "sat_vel_ecef_mps"):
        np.testing.assert_allclose(getattr(out, name), getattr(e, name), rtol=1e-7)
    np.testing.assert_array_equal(out.lock, e.lock)
    np.testing.assert_array_equal(out.slip, e.slip)
    assert not c.counters


def _dual(e: GnssEpoch, rng, missing=()) -> GnssEpoch:
    """``e`` with a second band (GPS L2's wavelength), absent on the rows ``missing``."""
    n = e.n
    lam = np.full(n, 0.2442102134245683)
    cols = {
        "pseudorange_f2_m": e.pseudorange_m + rng.uniform(0, 10, n),
        "carrier_f2_cycles": rng.uniform(-1e8, 1e8, n),
        "doppler_f2_hz": rng.uniform(-3000, 3000, n),
        "cn0_f2_dbhz": rng.uniform(20, 45, n),
        "wavelength_f2_m": lam,
    }
    for v in cols.values():
        v[list(missing)] = np.nan
    return dataclasses.replace(
        e, **cols, lock_f2=rng.uniform(size=n) < 0.7, slip_f2=rng.uniform(size=n) < 0.3
    )


@settings(max_examples=15, deadline=None)
@given(n=st.integers(1, 40), seed=st.integers(0, 2**32 - 1))
def test_dual_frequency_epoch_roundtrip_exact(n, seed):
    rng = np.random.default_rng(seed)
    missing = 1 + np.flatnonzero(rng.uniform(size=n - 1) < 0.2)  # the first row has both
    e = _dual(_epoch(n, rng), rng, missing)
    (out,), c = roundtrip(e)
    assert out.dual_frequency and out.sat_ids == e.sat_ids and not c.counters
    for name in ("pseudorange_f2_m", "carrier_f2_cycles"):
        np.testing.assert_array_equal(getattr(out, name), getattr(e, name))  # float64 on wire
    for name in ("doppler_f2_hz", "cn0_f2_dbhz", "wavelength_f2_m"):
        np.testing.assert_allclose(getattr(out, name), getattr(e, name), rtol=1e-7)
        assert np.all(np.isnan(getattr(out, name)[missing]))
    has = np.ones(n, dtype=bool)
    has[missing] = False
    np.testing.assert_array_equal(out.lock_f2, e.lock_f2 & has)
    np.testing.assert_array_equal(out.slip_f2, e.slip_f2 & has)
    np.testing.assert_array_equal(out.pseudorange_m, e.pseudorange_m)  # the first band intact


def test_an_epoch_without_any_second_band_observation_decodes_single_frequency():
    rng = np.random.default_rng(4)
    (out,), _ = roundtrip(_dual(_epoch(3, rng), rng, missing=(0, 1, 2)))
    assert not out.dual_frequency and out.wavelength_f2_m is None


def test_a_second_band_missing_one_value_keeps_the_rest():
    rng = np.random.default_rng(5)
    e = _dual(_epoch(3, rng), rng)
    e.pseudorange_f2_m[1] = np.nan  # L2 phase without L2 code
    (out,), c = roundtrip(e)
    assert np.isnan(out.pseudorange_f2_m[1]) and np.isfinite(out.carrier_f2_cycles[1])
    assert out.wavelength_f2_m[1] > 0 and not c.counters


@pytest.mark.parametrize(
    "field, value, reason",
    [("wavelength_f2_m", 2.0, "out_of_range"), ("pseudorange_f2_m", 5.0, "out_of_range"),
     ("cn0_f2_dbhz", -3.0, "out_of_range"), ("carrier_f2_cycles", np.inf, "nonfinite")],
)  # fmt: skip
def test_a_bad_second_band_drops_that_observation(field, value, reason):
    rng = np.random.default_rng(6)
    e = _dual(_epoch(3, rng), rng)
    getattr(e, field)[0] = value
    (out,), c = roundtrip(e)
    assert out.sat_ids == e.sat_ids[1:] and c.counters[reason] == 1


def _dialect_without_extensions(tmp_path):
    """The dialect as it was before COOPNAV_GNSS_OBS had its extension fields."""
    xml = dialect.XML_PATH.read_text()
    a = xml.index("<extensions/>")
    b = xml.index("</message>", a)
    old = tmp_path / "coopnav.xml"
    old.write_text(xml[:a] + xml[b:])
    return dialect.load(old)


def test_single_frequency_obs_is_the_wire_without_extensions(tmp_path):
    """A single-frequency COOPNAV_GNSS_OBS is byte for byte what the dialect without the
    extension fields sends (MAVLink 2 trims the zero tail; the CRC extra covers the base
    fields only), and a dual-frequency one still decodes there with the same base fields."""
    old = _dialect_without_extensions(tmp_path)
    c = Codec()
    assert old.MAVLINK_MSG_ID_COOPNAV_GNSS_OBS == c.m.MAVLINK_MSG_ID_COOPNAV_GNSS_OBS
    rng = np.random.default_rng(8)
    e = _epoch(4, rng)
    new_parts = c.encode(e)
    old_lay = Layouts(
        old, {**FIELDS, "COOPNAV_GNSS_OBS": FIELDS["COOPNAV_GNSS_OBS"].split(" flags_f2")[0]}
    )
    vals = [c.layouts.COOPNAV_GNSS_OBS.read(pl)[:20] for _, _, pl in new_parts[1:]]
    old_parts = [old_lay.COOPNAV_GNSS_OBS.write(tuple(v)) for v in vals]
    b_new, b_old = FrameBuilder(1, 1), FrameBuilder(1, 1)
    for (mid, crc, pl), (omid, ocrc, opl) in zip(new_parts[1:], old_parts, strict=True):
        assert (mid, crc) == (omid, ocrc)
        assert b_new.build(mid, crc, pl) == b_old.build(omid, ocrc, opl)
    # a dual-frequency frame parses in the old dialect (pymavlink, CRC checked) to the same
    # base fields
    d = _dual(e, rng)
    mav_old = old.MAVLink(None)
    for part, (_, _, pl) in zip(c.encode(d)[1:], new_parts[1:], strict=True):
        (msg,) = mav_old.parse_buffer(FrameBuilder(1, 1).build(*part))
        assert msg.pseudorange == c.layouts.COOPNAV_GNSS_OBS.read(pl)[8]


def test_gnss_epoch_with_a_bad_observation_drops_that_satellite_only():
    rng = np.random.default_rng(1)
    e = _epoch(5, rng)
    e.pseudorange_m[2] = np.nan
    e.sat_pos_ecef_m[4] = (1.0, 2.0, 3.0)  # inside the Earth: out of range
    (out,), c = roundtrip(e)
    assert out.sat_ids == (e.sat_ids[0], e.sat_ids[1], e.sat_ids[3])
    assert c.counters["nonfinite"] == 1 and c.counters["out_of_range"] == 1


def test_gnss_epoch_lost_observation_is_counted_incomplete():
    c, b, p = _pipe()
    e1, e2 = _epoch(4, np.random.default_rng(2), seq=1), _epoch(3, np.random.default_rng(3), seq=2)
    parts = c.encode(e1)
    del parts[2]  # one OBS lost on the way
    got = []
    for part in parts + c.encode(e2):
        for fr in p.feed(b.build(*part)):
            got += c.decode(fr)
    assert [g.epoch_seq for g in got] == [2]
    assert c.counters["incomplete_epoch"] == 1


def test_uwb_roundtrip_with_the_radios_powers():
    """The powers travel in COOPNAV_UWB_SIGNAL just before the range's RANGING_BEACON, whose
    SIGNAL_POOR says whether the first path lies more than 6 dB below the total."""
    anchor = ORIGIN.enu2ecef([80.0, -3.0, 0.5])
    e = UwbRange(T0, 81.2346, 0.05, anchor, 0.8, 1.5, anchor_id=2, rx_power_dbm=-93.25,
                 fp_power_dbm=-104.5)  # fmt: skip
    c = Codec()
    parts = c.encode(e)
    L = c.layouts
    assert [p[0] for p in parts] == [L.COOPNAV_UWB_SIGNAL.msgid, L.RANGING_BEACON.msgid]
    assert L.RANGING_BEACON.read(parts[1][2])[-1] == 1  # SIGNAL_POOR: 11.25 dB
    (out,), c = roundtrip(e)
    assert out.t_gps_s == pytest.approx(T0, abs=1e-6)
    assert out.range_m == pytest.approx(81.2346, abs=5e-4)
    assert out.range_sigma_m == pytest.approx(0.05, abs=1e-8) and out.anchor_id == 2
    assert np.linalg.norm(out.anchor_pos_ecef_m - anchor) < 0.02  # 1e-7 deg grid
    assert (out.anchor_hacc_m, out.anchor_vacc_m) == (0.8, 1.5)
    assert (out.rx_power_dbm, out.fp_power_dbm) == (-93.25, -104.5)  # float32-exact values
    near = dataclasses.replace(e, fp_power_dbm=-95.0)
    assert L.RANGING_BEACON.read(Codec().encode(near)[1][2])[-1] == 0


def test_a_range_without_powers_is_the_old_wire_and_its_flag_is_not_read():
    """A radio that reports no powers sends RANGING_BEACON alone, as before; a sender's
    SIGNAL_POOR without them is not the filter's business (the powers are): NaN powers."""
    anchor = ORIGIN.enu2ecef([80.0, -3.0, 0.5])
    e = UwbRange(T0, 81.2346, 0.05, anchor, 0.8, 1.5)
    c = Codec()
    (part,) = c.encode(e)
    L = c.layouts
    vals = list(L.RANGING_BEACON.read(part[2]))
    vals[-1] = 1  # an older sender's SIGNAL_POOR
    flagged = L.RANGING_BEACON.write(tuple(vals))
    dec, b, p = _pipe()
    (fr,) = p.feed(b.build(*flagged))
    (out,) = dec.decode(fr)
    assert math.isnan(out.rx_power_dbm) and math.isnan(out.fp_power_dbm)
    assert out.range_m == pytest.approx(81.2346, abs=5e-4)


def test_powers_of_another_range_are_not_taken():
    """A COOPNAV_UWB_SIGNAL pairs only with the RANGING_BEACON of its own time and sequence:
    a lost beacon leaves its powers unused, the next range has none."""
    anchor = ORIGIN.enu2ecef([80.0, -3.0, 0.5])
    e1 = UwbRange(T0, 81.0, 0.05, anchor, 0.8, 1.5, rx_power_dbm=-90.0, fp_power_dbm=-92.0)
    e2 = UwbRange(T0 + 1.0, 81.5, 0.05, anchor, 0.8, 1.5)
    c = Codec()
    sig1, _beacon1_lost = c.encode(e1)
    (beacon2,) = c.encode(e2)
    dec, b, p = _pipe()
    got = [g for part in (sig1, beacon2) for fr in p.feed(b.build(*part)) for g in dec.decode(fr)]
    assert len(got) == 1 and got[0].range_m == pytest.approx(81.5, abs=5e-4)
    assert math.isnan(got[0].rx_power_dbm)


def test_standalone_fix_roundtrip():
    pos = ORIGIN.enu2ecef([3.0, 4.0, 30.0])
    vel = ORIGIN.vec_enu2ecef([1.0, 2.0, 0.0])
    e = StandaloneFix(T0, "uav", 3, pos, vel, 1234.5, 2.2, 1.2, 1.8, 3.5, 6.0, ("G01", "G02"))
    (out,), _ = roundtrip(e)
    assert out.vehicle == "uav" and out.fix_type == 3
    assert np.linalg.norm(out.pos_ecef_m - pos) < 0.02
    assert np.linalg.norm(out.vel_ecef_mps - vel) < 0.02
    assert (out.hdop, out.vdop, out.hacc_m, out.vacc_m) == (1.2, 1.8, 3.5, 6.0)
    assert e.num_sats == 2 and out.num_sats == 2  # the count survives; ids do not travel
    assert math.isnan(out.clock_bias_m)


def test_vehicle_state_needs_system_time_then_roundtrips():
    c = Codec(boot_t_gps_s=T0 - 100.0)
    pos = ORIGIN.enu2ecef([80.0, 1.0, 0.5])
    tgt = ORIGIN.enu2ecef([79.0, 2.0, 0.5])
    e = VehicleState(T0, "ugv", pos, ORIGIN.vec_enu2ecef([0.5, -0.5, 0]), "GUIDED", True, tgt)
    out, _ = roundtrip(e, sysid=2, codec=c)
    assert out == [] and c.counters["no_time_ref"] == 1
    st_msg = c.m.MAVLink_system_time_message(unix_us_from_gps(T0), c.boot_ms(T0))
    hb = c.m.MAVLink_heartbeat_message(10, 3, 1 | 128, 15, 4, 3)
    b, p = FrameBuilder(2, 1), FrameParser(c.crc_extra, counters=c.counters)
    for part in [c.encode_message(st_msg), c.encode_message(hb), *c.encode(e)]:
        for fr in p.feed(b.build(*part)):
            out += c.decode(fr)
    (vs,) = [o for o in out if isinstance(o, VehicleState)]
    assert vs.t_gps_s == pytest.approx(T0, abs=1e-3)
    assert (vs.vehicle, vs.mode, vs.armed) == ("ugv", "GUIDED", True)
    assert np.linalg.norm(vs.pos_ecef_m - pos) < 0.02
    assert np.linalg.norm(vs.vel_ecef_mps - e.vel_ecef_mps) < 0.02
    assert np.linalg.norm(vs.target_pos_ecef_m - tgt) < 0.02


def _uav_link_with_time(boot_t_gps_s=T0 - 100.0):
    """A codec, builder and parser of the UAV's link after the UAV's SYSTEM_TIME."""
    c = Codec(boot_t_gps_s=boot_t_gps_s)
    b, p = FrameBuilder(1, 1), FrameParser(c.crc_extra, counters=c.counters)
    st_msg = c.m.MAVLink_system_time_message(unix_us_from_gps(T0), c.boot_ms(T0))
    for fr in p.feed(b.build(*c.encode_message(st_msg))):
        c.decode(fr)
    return c, b, p


def _send(c, b, p, item) -> list:
    """Decoded items of an event (``encode``) or a pymavlink message (``encode_message``)."""
    out = []
    parts = [c.encode_message(item)] if hasattr(item, "get_type") else c.encode(item)
    for part in parts:
        for fr in p.feed(b.build(*part)):
            out += c.decode(fr)
    return out


@settings(max_examples=40, deadline=None)
@given(
    roll=st.floats(-math.pi, math.pi),
    pitch=st.floats(-math.pi / 2, math.pi / 2),
    yaw=st.floats(-math.pi, math.pi),
    dt_ms=st.integers(0, 10**7),
)
def test_attitude_report_roundtrips_as_attitude(roll, pitch, yaw, dt_ms):
    t = T0 + dt_ms * 1e-3
    c, b, p = _uav_link_with_time()
    (a,) = _send(c, b, p, AttitudeReport(t, "uav", roll, pitch, yaw))
    assert isinstance(a, AttitudeReport) and a.vehicle == "uav"  # by system id
    assert a.t_gps_s == pytest.approx(t, abs=1e-3)  # time_boot_ms
    # float32 on the wire (relative 6e-8, and the float32 step near 0)
    np.testing.assert_allclose((a.roll_rad, a.pitch_rad, a.yaw_rad), (roll, pitch, yaw),
                               rtol=1e-7, atol=1e-38)  # fmt: skip
    assert (a.tilt_sigma_rad, a.heading_sigma_rad) == (0.035, 0.087)  # ATTITUDE has none


def test_attitude_needs_system_time_and_the_vehicle_is_the_sender():
    c = Codec(boot_t_gps_s=T0 - 100.0)
    out, _ = roundtrip(AttitudeReport(T0, "uav", 0.1, 0.2, 0.3), sysid=1, codec=c)
    assert out == [] and c.counters["no_time_ref"] == 1
    c, _b, p = _uav_link_with_time()
    b2 = FrameBuilder(2, 1)  # the same message from system 2 is the UGV's attitude
    st_msg = c.m.MAVLink_system_time_message(unix_us_from_gps(T0), c.boot_ms(T0))
    (a,) = [o for o in _send(c, b2, p, st_msg) + _send(c, b2, p, AttitudeReport(T0, "uav", 0.1,
            0.2, 0.3)) if isinstance(o, AttitudeReport)]  # fmt: skip
    assert a.vehicle == "ugv"


def test_attitude_rates_come_from_consecutive_reports():
    """rollspeed/pitchspeed/yawspeed: 3-2-1 body rates of the change since the previous
    report (yaw wrapped across +-pi), zeros for the first report and after a gap."""
    c, b, p = _uav_link_with_time()
    mav = c.m.MAVLink(None)
    r0 = AttitudeReport(T0, "uav", 0.10, -0.05, math.pi - 0.01)
    r1 = AttitudeReport(T0 + 1.0, "uav", 0.12, -0.04, -math.pi + 0.02)  # yaw +0.03 rad
    r2 = AttitudeReport(T0 + 4.0, "uav", 0.12, -0.04, -math.pi + 0.02)  # 3 s later: a gap
    msgs = [mav.parse_buffer(b.build(*c.encode(r)[0]))[0] for r in (r0, r1, r2)]
    assert all(m.get_type() == "ATTITUDE" for m in msgs)
    assert (msgs[0].rollspeed, msgs[0].pitchspeed, msgs[0].yawspeed) == (0.0, 0.0, 0.0)
    expect = body_rate_from_euler(np.array([[0.12, -0.04, -math.pi + 0.02]]),
                                  np.array([[0.02, 0.01, 0.03]]))[0]  # fmt: skip
    got = (msgs[1].rollspeed, msgs[1].pitchspeed, msgs[1].yawspeed)
    np.testing.assert_allclose(got, expect, rtol=1e-6, atol=1e-9)
    # r = -theta' sin(phi) + psi' cos(phi) cos(theta), the yaw change being +0.03 rad
    r = -0.01 * math.sin(0.12) + 0.03 * math.cos(0.12) * math.cos(-0.04)
    assert got[2] == pytest.approx(r, rel=1e-5)
    assert (msgs[2].rollspeed, msgs[2].pitchspeed, msgs[2].yawspeed) == (0.0, 0.0, 0.0)
    assert msgs[1].time_boot_ms == 101_000  # booted 100 s before T0


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"roll": math.nan}, "nonfinite"),
        ({"yawspeed": math.inf}, "nonfinite"),
        ({"roll": 3.2}, "out_of_range"),
        ({"pitch": 1.6}, "out_of_range"),
        ({"yaw": 2 * math.pi}, "out_of_range"),
        ({"pitchspeed": 1e3}, "out_of_range"),
    ],
)
def test_bad_attitude_values_are_dropped_and_counted(change, reason):
    c, b, p = _uav_link_with_time()
    vals = dict(time_boot_ms=100_000, roll=0.1, pitch=0.2, yaw=-3.1, rollspeed=0.0,
                pitchspeed=0.0, yawspeed=0.0)  # fmt: skip
    good = c.m.MAVLink_attitude_message(**vals)
    (ok,) = _send(c, b, p, good)
    assert ok.yaw_rad == pytest.approx(-3.1, abs=1e-6)
    assert _send(c, b, p, c.m.MAVLink_attitude_message(**(vals | change))) == []
    assert c.counters[reason] == 1


def test_unsendable_attitude_is_counted_tx_invalid():
    c = Codec()
    for bad in ((math.nan, 0.0, 0.0), (0.0, 2.0, 0.0), (0.0, 0.0, 7.0)):
        assert c.encode(AttitudeReport(T0, "uav", *bad)) == []
    assert c.counters["tx_invalid"] == 3


def test_truth_nav_planner_ack_status_roundtrip():
    pos = ORIGIN.enu2ecef([1.0, 2.0, 30.0])
    q = np.array([0.5, 0.5, -0.5, 0.5])
    (tr,), _ = roundtrip(Truth(T0, "ugv", pos, np.array([1.0, 2, 3]), q, 123.456, 0.25))
    np.testing.assert_array_equal(tr.pos_ecef_m, pos)
    np.testing.assert_allclose(tr.q_b2e_wxyz, q, rtol=1e-7)
    assert (tr.vehicle, tr.clock_bias_m, tr.clock_drift_mps) == ("ugv", 123.456, 0.25)
    cov = np.array([[4.0, 0.5, 0.1], [0.5, 3.0, -0.2], [0.1, -0.2, 9.0]])
    nav = NavSolution(T0, 42, pos, np.zeros(3), cov, 10.0, 7.5, 2.1, 6, 2, math.nan, math.nan, 3)
    (ns,), _ = roundtrip(nav)
    np.testing.assert_array_equal(ns.pos_ecef_m, pos)
    np.testing.assert_allclose(ns.pos_cov_enu_m2, cov, rtol=1e-7)
    assert (ns.epoch_seq, ns.num_sats_used, ns.num_sats_gated, ns.health) == (42, 6, 2, 3)
    assert math.isnan(ns.uwb_residual_m) and ns.pdop_aug == pytest.approx(2.1)
    ps = PlannerStatus(T0, 42, "regional", pos, 70.0, 1.5, True)
    (ps2,), _ = roundtrip(ps)
    assert (ps2.strategy, ps2.keepout_radius_m, ps2.keepout_active) == ("regional", 70.0, True)
    np.testing.assert_array_equal(ps2.target_pos_ecef_m, pos)
    (ack,), _ = roundtrip(EpochAck(T0, 42, "goto"))
    assert ack == EpochAck(T0, 42, "goto", 2, 1)
    (hold,), _ = roundtrip(UgvHold(T0, 43))
    assert hold == EpochAck(T0, 43, "hold", 2, 1)
    (ss,), _ = roundtrip(SimStatus(T0, 42, "lockstep", "waiting", 10.0))
    assert ss == SimStatus(T0, 42, "lockstep", "waiting", 10.0)


@pytest.mark.parametrize("strategy", STRATEGIES)
def test_planner_status_roundtrips_every_strategy(strategy):
    pos = ORIGIN.enu2ecef([1.0, 2.0, 0.5])
    (ps,), _ = roundtrip(PlannerStatus(T0, 7, strategy, None if strategy == "none" else pos, 70.0))
    assert ps.strategy == strategy and (ps.target_pos_ecef_m is None) == (strategy == "none")


def test_nav_health_decodes_as_the_core_flag_type():
    pos = ORIGIN.enu2ecef([1.0, 2.0, 30.0])
    health = NavHealth.INITIALISED | NavHealth.UWB_USED
    (ns,), _ = roundtrip(NavSolution(T0, 1, pos, np.zeros(3), np.eye(3), health=health))
    assert isinstance(ns.health, NavHealth) and ns.health == health


@pytest.mark.parametrize("state", ["float", "fixed"])
def test_the_relative_solution_roundtrips_in_the_extension_fields(state):
    pos = ORIGIN.enu2ecef([1.0, 2.0, 30.0])
    base = np.array([-81.25, 40.5, 29.75])
    sol = NavSolution(T0, 3, pos, np.zeros(3), np.eye(3), fix_state=state, fix_ratio=4.5,
                      fixed_count=7, baseline_enu_m=base)  # fmt: skip
    (ns,), _ = roundtrip(sol)
    assert (ns.fix_state, ns.fixed_count, ns.fix_ratio) == (state, 7, 4.5)
    np.testing.assert_allclose(ns.baseline_enu_m, base, rtol=0, atol=1e-5)  # float32
    nan_ratio = dataclasses.replace(sol, fix_ratio=math.nan)
    (ns,), _ = roundtrip(nan_ratio)
    assert ns.fix_state == state and math.isnan(ns.fix_ratio)


def test_a_single_solution_sends_the_bytes_it_sent_without_the_relative_fields():
    """Zeros in the extension fields, so MAVLink 2 trims them: a receiver built before them
    reads the same payload, and ours a single solution with NaN baseline."""
    pos = ORIGIN.enu2ecef([1.0, 2.0, 30.0])
    c = Codec()
    single = NavSolution(T0, 3, pos, np.zeros(3), np.eye(3), health=NavHealth.INITIALISED)
    fixed = dataclasses.replace(single, fix_state="fixed", baseline_enu_m=np.ones(3))
    b = FrameBuilder(1, 1)
    n_single = len(b.build(*c.encode(single)[0]))
    n_fixed = len(b.build(*c.encode(fixed)[0]))
    assert n_fixed - n_single >= 1 + 4 * 3  # the state and the baseline at least
    (ns,), _ = roundtrip(single)
    assert ns.fix_state == "single" and ns.fixed_count == 0
    assert np.all(np.isnan(ns.baseline_enu_m)) and math.isnan(ns.fix_ratio)


def test_goto_is_a_position_only_set_position_target_global_int():
    tgt = ORIGIN.enu2ecef([10.0, 20.0, 0.5])
    c = Codec()
    (part,) = c.encode(UgvGoto(T0, tgt, 5))
    (fr,) = FrameParser(c.crc_extra).feed(FrameBuilder(250, 191).build(*part))
    msg = c.message(fr)
    assert msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"
    assert (msg.target_system, msg.coordinate_frame, msg.type_mask) == (2, 5, 0b110111111000)
    back = frames.lla2ecef(np.radians(msg.lat_int * 1e-7), np.radians(msg.lon_int * 1e-7), msg.alt)
    assert np.linalg.norm(back - tgt) < 0.02


# ------------------------------------------------------------------ pymavlink cross-checks
def test_our_frames_parse_in_pymavlink_and_back():
    c = Codec()
    b = FrameBuilder(1, 1)
    mav = c.m.MAVLink(None)
    e = ImuSample(T0, 0.01, np.array([0.1, -0.2, -9.8]), np.array([0.01, 0.02, -0.03]))
    (msg,) = mav.parse_buffer(b.build(*c.encode(e)[0]))
    assert msg.get_type() == "HIL_SENSOR" and msg.time_usec == unix_us_from_gps(T0)
    assert (msg.xacc, msg.zgyro, msg.fields_updated) == pytest.approx((0.1, -0.03, 0x3F))
    # and pymavlink's own packing decodes in ours
    pm = c.m.MAVLink(None, srcSystem=1, srcComponent=1)
    buf = msg.pack(pm)
    (fr,) = FrameParser(c.crc_extra).feed(buf)
    (back,) = Codec().decode(fr)
    np.testing.assert_allclose(back.f_b_mps2, e.f_b_mps2, rtol=1e-7)


def test_time_conversion_roundtrip_and_leap_seconds():
    assert unix_us_from_gps(T0) == round((T0 - 18 + 315964800) * 1e6)
    assert gps_from_unix_us(unix_us_from_gps(T0)) == pytest.approx(T0, abs=1e-6)
    t2005 = 1_100_000_000.0  # 2014-11: 16 leap seconds
    assert gps_from_unix_us(unix_us_from_gps(t2005)) == pytest.approx(t2005, abs=1e-6)
    assert unix_us_from_gps(t2005) == round((t2005 - 16 + 315964800) * 1e6)


# ------------------------------------------------------------------ validation
def _hil_bytes(c, **fields):
    vals = dict(time_usec=unix_us_from_gps(T0), xacc=0.0, yacc=0.0, zacc=-9.8, xgyro=0.0)
    vals.update(ygyro=0.0, zgyro=0.0, xmag=0.0, ymag=0.0, zmag=0.0, abs_pressure=0.0)
    vals.update(diff_pressure=0.0, pressure_alt=0.0, temperature=0.0, fields_updated=0x3F)
    vals.update(fields)
    msg = c.m.MAVLink_hil_sensor_message(**vals)
    return FrameBuilder(1, 1).build(*c.encode_message(msg))


@pytest.mark.parametrize(
    ("fields", "reason"),
    [
        ({"xacc": math.nan}, "nonfinite"),
        ({"zgyro": math.inf}, "nonfinite"),
        ({"yacc": -1e6}, "out_of_range"),
        ({"time_usec": 0}, "out_of_range"),
    ],
)
def test_bad_values_are_dropped_and_counted(fields, reason):
    c = Codec()
    (fr,) = FrameParser(c.crc_extra, counters=c.counters).feed(_hil_bytes(c, **fields))
    assert c.decode(fr) == []
    assert c.counters[reason] == 1


def test_bad_ranging_beacon_values_are_dropped():
    c = Codec()
    e = UwbRange(T0, 50.0, 0.05, ORIGIN.enu2ecef([1, 2, 0]), 1.0, 1.0)
    (mid, crc, payload) = c.encode(e)[0]
    (fr,) = FrameParser(c.crc_extra).feed(FrameBuilder(1, 1).build(mid, crc, payload))
    msg = c.message(fr)
    p = FrameParser(c.crc_extra, counters=c.counters)
    for change in ({"alt": math.nan}, {"range": 0xFFFFFFFF}, {"lat": 0x7FFFFFFF}):
        fields = {k: v for k, v in msg.to_dict().items() if k != "mavpackettype"}
        m2 = c.m.MAVLink_ranging_beacon_message(**(fields | change))
        (f2,) = p.feed(FrameBuilder(1, 1).build(*c.encode_message(m2)))
        assert c.decode(f2) == []
    assert c.counters["nonfinite"] == 1 and c.counters["out_of_range"] == 2


@settings(max_examples=60, deadline=None)
@given(data=st.binary(max_size=600))
def test_garbage_never_raises(data):
    c = Codec()
    p = FrameParser(c.crc_extra, counters=c.counters)
    for fr in p.feed(data):
        c.decode(fr)


@settings(max_examples=60, deadline=None)
@given(bit=st.integers(0, 8 * 74 - 1))
def test_any_single_bit_flip_is_dropped(bit):
    c = Codec()
    e = ImuSample(T0, 0.01, np.array([0.1, 0.2, -9.8]), np.array([0.01, 0.02, 0.03]))
    frame = bytearray(FrameBuilder(1, 1).build(*c.encode(e)[0]))
    bit %= 8 * len(frame)
    frame[bit // 8] ^= 1 << (bit % 8)
    p = FrameParser(c.crc_extra, counters=c.counters)
    assert p.feed(bytes(frame)) == []
    assert sum(c.counters.values()) >= 1


def test_truncated_and_unknown_id_frames_are_counted_and_the_rest_parsed():
    c = Codec()
    b = FrameBuilder(1, 1)
    good = b.build(*c.encode(EpochAck(T0, 1, "hold"))[0])
    unknown = bytearray(good)
    unknown[7:10] = (0x21, 0x43, 0x65)  # an id no dialect here defines
    p = FrameParser(c.crc_extra, counters=c.counters)
    frs = p.feed(good[:-3] + b"garbage" + bytes(unknown) + good + good[:5])
    assert len(frs) == 1
    assert c.counters["unknown_id"] == 1
    assert c.counters["bad_crc"] >= 1  # the cut frame runs into the garbage
    assert c.counters["truncated"] >= 1  # the final 5 bytes
    assert c.counters["bad_prefix"] >= 1


def test_stream_mode_reassembles_split_frames():
    c = Codec()
    b = FrameBuilder(1, 1)
    data = b"".join(b.build(*c.encode(EpochAck(T0, k, "hold"))[0]) for k in range(5))
    p = FrameParser(c.crc_extra, stream=True, counters=c.counters)
    frs = []
    for i in range(0, len(data), 7):
        frs += p.feed(data[i : i + 7])
    assert [c.decode(f)[0].epoch_seq for f in frs] == list(range(5))
    assert not c.counters


# ------------------------------------------------------------------ real tlogs
def _parse_tlog(name):
    c = Codec(vehicles={1: "uav"})
    p = FrameParser(c.crc_extra, counters=c.counters)
    types: Counter = Counter()
    fixes = []
    for _ts, frame in iter_tlog(MAVLINK_DATA / name):
        for fr in p.feed(frame):
            for item in c.decode(fr):
                types[
                    type(item).__name__ if not hasattr(item, "get_type") else item.get_type()
                ] += 1
                if isinstance(item, StandaloneFix):
                    fixes.append(item)
    return types, fixes, c.counters


def test_real_sitl_tlog_parses_like_pymavlink():
    types, fixes, counters = _parse_tlog("uavlogviewer_vtol_sitl.tlog")
    assert types["StandaloneFix"] == 799 and types["HEARTBEAT"] == 199
    assert types["SYSTEM_TIME"] == 811
    lat = np.degrees([frames.ecef2lla(f.pos_ecef_m)[0] for f in fixes[-100:]])
    assert np.all((lat > -35.3649) & (lat < -35.3607))
    # MAVLink 1 throughout; ArduPilot-only ids (not in our dialect) are counted, not parsed:
    # together they are the log's 23,894 messages
    assert counters["v1"] + counters["unknown_id"] == 23894
    assert counters["bad_crc"] == 0


def test_real_noisy_radio_tlog_is_survived():
    """A real ArduCopter flight over a 3DR radio: pymavlink finds 1314 BAD_DATA chunks."""
    types, fixes, counters = _parse_tlog("dronekit_flight_replay.tlog")
    # pymavlink's 1314 BAD_DATA chunks are exactly our CRC failures; the 148 GPS_RAW_INT
    # without a time (time_usec 0, before the first fix) are dropped as out of range
    assert counters["bad_crc"] == 1314
    assert types["StandaloneFix"] + counters["out_of_range"] == 2858
    assert max(f.fix_type for f in fixes) == 3
