"""``coopnav run --output odometry --output gps-input --output global-position-sensor``
against coopnav-sim in lockstep: every message the companion sent, decoded from its tlog
by pymavlink's stock ardupilotmega dialect, at 10 Hz on the half-period grid of GPS time,
each held to the simulator's truth at its instant within its own reported sigma (the
datum of each altitude included), the origin set and reported back, TIMESYNC answered
both ways."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest
from pymavlink.dialects.v20 import ardupilotmega

from coopnav_mav.app.config import companion_config
from coopnav_mav.core.types import Truth
from coopnav_mav.link.codec import Codec
from coopnav_mav.link.convert import gps_from_unix_us
from coopnav_mav.link.framing import FrameParser
from coopnav_mav.link.tlog import iter_tlog

from appkit import app_thread, sim_args, wait_until
from testkit import sim_child

pytestmark = pytest.mark.integration

DURATION_S = 40
RATE_HZ = 10.0
ALL = ("odometry", "gps-input", "global-position-sensor")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("outputs")
    tlog, stats = d / "app.tlog", d / "stats.json"
    with app_thread(outputs=ALL, output_hz=RATE_HZ, tlog=str(tlog)) as (app, pu, pg):
        with sim_child(*sim_args(pu, pg, "--scenario", "open-sky", "--seed", "7", "--duration",
                                 str(DURATION_S), "--clock", "lockstep", "--stats", str(stats))
                       ) as proc:  # fmt: skip
            assert wait_until(lambda: app.asm.finished, 90)
            assert proc.wait(timeout=10) == 0
    ours = Codec()
    p_ours = FrameParser(ours.crc_extra)
    stock = ardupilotmega.MAVLink(None)
    sent: dict[str, list] = {}
    truth: list[Truth] = []
    for _t, raw in iter_tlog(tlog):
        if raw[5] == 250:  # the companion's: as an autopilot would read them
            for msg in stock.parse_buffer(raw) or ():
                sent.setdefault(msg.get_type(), []).append(msg)
        else:
            for fr in p_ours.feed(raw):
                truth += [i for i in ours.decode(fr) if isinstance(i, Truth) and i.vehicle == "uav"]
    boot = ours.session.boot_offset[1]  # the UAV's time_boot_ms 0, in GPS time
    import json

    return app, sent, truth, boot, json.loads(stats.read_text())


def _truth_at(truth: list[Truth], t: float) -> np.ndarray:
    """The UAV's true position at ``t``: the epoch before, carried by its velocity (the
    hover's sway accelerates it by 0.05 m/s^2: < 3 cm over an epoch)."""
    tr = max((x for x in truth if x.t_gps_s <= t + 1e-9), key=lambda x: x.t_gps_s)
    return tr.pos_ecef_m + tr.vel_ecef_mps * (t - tr.t_gps_s)


def _grid(times: np.ndarray) -> None:
    k = times * RATE_HZ - 0.5
    np.testing.assert_allclose(k, np.round(k), rtol=0, atol=1e-3)  # (n + 1/2) / rate
    np.testing.assert_allclose(np.diff(times), 1.0 / RATE_HZ, rtol=0, atol=1e-4)  # no gap


def test_ten_hertz_of_each_on_the_half_period_grid(run):
    app, sent, _truth, boot, _st = run
    n = {k: len(sent.get(k, [])) for k in ("ODOMETRY", "GPS_INPUT", "GLOBAL_POSITION_SENSOR")}
    assert len(set(n.values())) == 1, n  # the three together, at each instant
    assert n["ODOMETRY"] >= (DURATION_S - 4) * RATE_HZ, n
    t_in = np.array([gps_from_unix_us(m.time_usec) for m in sent["GPS_INPUT"]])
    _grid(t_in)
    for kind in ("ODOMETRY", "GLOBAL_POSITION_SENSOR"):  # the autopilot's boot clock
        t = boot + np.array([m.time_usec for m in sent[kind]]) * 1e-6
        np.testing.assert_allclose(t, t_in, rtol=0, atol=2e-6)
    assert app.navout.counters["odometry"] == n["ODOMETRY"]


def test_each_output_holds_the_truth_within_its_sigma(run):
    _app, sent, truth, _boot, _st = run
    (origin,) = {(m.latitude, m.longitude, m.altitude) for m in sent["SET_GPS_GLOBAL_ORIGIN"]}
    lat0, lon0, h0 = origin[0] * 1e-7, origin[1] * 1e-7, origin[2] * 1e-3
    z_gps, z_sensor, nees = [], [], []
    for gi, gs, od in zip(sent["GPS_INPUT"], sent["GLOBAL_POSITION_SENSOR"], sent["ODOMETRY"],
                          strict=True):  # fmt: skip
        t = gps_from_unix_us(gi.time_usec)
        lat, lon, h = pymap3d.ecef2geodetic(*_truth_at(truth, t))  # h: above the ellipsoid
        for m, alt, sig_h, sig_v, out in ((gi, gi.alt, gi.horiz_accuracy, gi.vert_accuracy, z_gps),
                                           (gs, gs.alt_ellipsoid, gs.eph, gs.epv, z_sensor)):  # fmt: skip
            n, e, _ = pymap3d.geodetic2ned(m.lat * 1e-7, m.lon * 1e-7, h, lat, lon, h)
            out.append((math.hypot(n, e) / sig_h, (alt - h) / sig_v))
        assert math.isnan(gs.alt)  # no MSL height: no geoid model
        x = np.array(pymap3d.geodetic2ned(lat, lon, h, lat0, lon0, h0))
        P = np.zeros((6, 6))
        P[np.triu_indices(6)] = od.pose_covariance
        P = P + np.triu(P, 1).T
        d = np.array([od.x, od.y, od.z]) - x
        nees.append(float(d @ np.linalg.solve(P[:3, :3], d)))
    for name, z in (("GPS_INPUT", np.array(z_gps)), ("GLOBAL_POSITION_SENSOR", np.array(z_sensor))):
        # the horizontal sigma is the worst direction's: its ratio is mostly below 1
        assert np.mean(z[:, 0] <= 3.0) >= 0.97 and np.mean(np.abs(z[:, 1]) <= 3.0) >= 0.97, name
    nees = np.array(nees)
    assert np.mean(nees <= 14.16) >= 0.97, np.percentile(nees, 97)  # chi2(3) at 99.7 %


def test_each_output_carries_the_navigators_own_sigma_propagated(run):
    """Not inflated, not shrunk: the first output after each epoch (0.05 s on) has the
    epoch's solution's covariance, and the sigma then grows by the velocity's over the
    epoch.  (Against the truth above the navigator's sigma is cautious in this 40 s run,
    3.6 m horizontally for a 0.9 m error: its start-up's, not the outputs'.)"""
    app, sent, _truth, _boot, _st = run
    sols = {round(s.t_gps_s, 3): s for s in app.outputs if type(s).__name__ == "NavSolution"}
    first, growth = 0, []
    for gi in sent["GPS_INPUT"]:
        t = gps_from_unix_us(gi.time_usec)
        sol = sols.get(round(math.floor(t), 3))
        if sol is None:
            continue
        age = t - sol.t_gps_s
        sig_v = math.sqrt(sol.pos_cov_enu_m2[2, 2])
        if age < 0.06:
            first += 1
            assert gi.vert_accuracy == pytest.approx(sig_v, rel=0.02), (t, gi.vert_accuracy, sig_v)
        growth.append(gi.vert_accuracy / sig_v)
    assert first >= DURATION_S - 5
    assert 1.0 - 0.02 <= min(growth) and max(growth) < 1.2  # dt * sigma_v: centimetres


def test_origin_set_and_reported_back_and_timesync_answered_both_ways(run):
    app, sent, _truth, _boot, st = run
    lat, lon, alt = st["uav"]["origin"]  # what the simulated autopilot took
    m = sent["SET_GPS_GLOBAL_ORIGIN"][0]
    assert (m.latitude, m.longitude, m.altitude) == (lat, lon, alt)
    assert app.navout.origin_from_autopilot  # it reported the origin back: no more sets
    assert len(sent["SET_GPS_GLOBAL_ORIGIN"]) == 1
    ts = st["uav"]["timesync"]
    assert ts["requests"] >= DURATION_S and ts["answered"] >= ts["requests"] - 3
    assert app.navout.timesync.synced and app.navout.timesync.answered == ts["answered"]
    ours = [t for t in sent["TIMESYNC"] if t.tc1 == 0]  # our requests, answered by the sim
    assert len(ours) >= 1 and app.navout.timesync.samples
    assert all(r.reset_counter == 0 for r in sent["ODOMETRY"])


@pytest.mark.slow
def test_in_realtime_the_outputs_age_comes_from_timesync(tmp_path):
    """At the simulator's own pace (speed 1) the autopilot's clock runs with ours: our
    mapping of it (TIMESYNC) reads the simulator's boot clock to within the round trip,
    and GLOBAL_POSITION_SENSOR's processing_time (its age when sent) is milliseconds.  The
    UAV's receiver alone: an output due while a differential epoch is being solved waits for
    it (tens of milliseconds on a loaded machine), and that CPU time is the bench's to
    measure, not this test's."""
    tlog = tmp_path / "app.tlog"
    cfg = companion_config(differential="off")
    with app_thread(cfg, outputs=("global-position-sensor",), tlog=str(tlog)) as (app, pu, pg):
        with sim_child(*sim_args(pu, pg, "--scenario", "open-sky", "--seed", "7",
                                 "--duration", "12")) as proc:  # fmt: skip
            assert wait_until(lambda: app.navout.counters["global-position-sensor"] >= 40, 20)
            ts = app.navout.timesync
            assert ts.synced and ts.rtt_ns < 50e6
            assert proc.wait(timeout=20) == 0
    stock = ardupilotmega.MAVLink(None)
    ages = [m.processing_time for _t, raw in iter_tlog(tlog) if raw[5] == 250
            for m in stock.parse_buffer(raw) or () if m.get_type() == "GLOBAL_POSITION_SENSOR"]  # fmt: skip
    ages = np.array(ages[10:]) * 1e-3  # ms, once synchronised
    assert np.median(ages) < 30.0 and np.all(ages < 150.0) and np.all(ages >= 0), ages
