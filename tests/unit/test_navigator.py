"""Navigator: start-up, snapshot, geometry, predict-only with few satellites, bookkeeping."""

import dataclasses
import math

import numpy as np
import pytest

from coopnav_mav.core import dop
from coopnav_mav.core.frames import LocalFrame, R_enu2ecef, ecef2lla
from coopnav_mav.core.nav.motion import pv_transition
from coopnav_mav.core.navigator import NavConfig, Navigator, NavSnapshot
from coopnav_mav.core.process import POS, VEL
from coopnav_mav.core.types import (
    AttitudeReport,
    GnssEpoch,
    ImuSample,
    StandaloneFix,
    Truth,
    UwbRange,
    VehicleState,
)
from sitl_sim.scenario import load_scenario
from sitl_sim.world import generate

from testkit import nav_config


def events(name="open-sky", seed=1, duration_s=40.0, **ov):
    sc = load_scenario(name, seed=seed, duration_s=duration_s, **ov)
    return sc, list(generate(sc, seed, duration_s).events())


def keep_sats(e: GnssEpoch, keep) -> GnssEpoch:
    """The epoch restricted to the rows where ``keep`` is True."""
    fields = {}
    for f in dataclasses.fields(e):
        v = getattr(e, f.name)
        if isinstance(v, np.ndarray) and v.shape[:1] == (e.n,):
            fields[f.name] = v[keep]
    fields["sat_ids"] = tuple(s for s, k in zip(e.sat_ids, keep, strict=True) if k)
    return dataclasses.replace(e, **fields)


@pytest.fixture(scope="module")
def open_sky():
    return events()


def test_startup_snapshot_and_geometry(open_sky):
    sc, evs = open_sky
    nav = Navigator(nav_config(sc))
    s0 = nav.snapshot()
    assert (
        isinstance(s0, NavSnapshot) and not s0.health["initialised"] and s0.health["predict_only"]
    )
    truth = ugv = None
    for ev in evs:
        nav.on_event(ev)
        if isinstance(ev, Truth) and ev.vehicle == "uav":
            truth = ev
        if isinstance(ev, VehicleState) and ev.vehicle == "ugv":
            ugv = ev.pos_ecef_m
    s = nav.snapshot(ugv)
    assert s.health["initialised"] and not s.health["predict_only"] and not s.health["few_sats"]
    assert s.counters["inits"] == 1 and s.counters["gnss_updates"] == s.counters["gnss_epochs"]
    n = s.P.shape[0]
    assert s.P.shape == (n, n) and n == 18 + len(s.state_keys)
    np.testing.assert_allclose(s.P, s.P.T)
    assert np.all(np.linalg.eigvalsh(s.pos_cov_enu_m2) > 0)
    e_enu = sc.frame.vec_ecef2enu(truth.pos_ecef_m - s.pos_ecef_m)
    assert np.all(np.abs(e_enu) < 4 * s.pos_sigma_enu_m)
    np.testing.assert_allclose(
        nav.pos_enu(sc.frame), sc.frame.ecef2enu(s.pos_ecef_m), rtol=0, atol=1e-6
    )
    G = nav.geometry_enu()
    assert G.shape == (len(s.sats_used), 4)
    np.testing.assert_allclose(np.linalg.norm(G[:, :3], axis=1), 1.0)
    assert s.pdop_gnss == pytest.approx(dop.dops(G).pdop)
    # the range from the anchor the caller gives cuts the PDOP; without one it is the GNSS's
    assert s.pdop_aug < s.pdop_gnss and nav.snapshot().pdop_aug == s.pdop_gnss
    kinds = {k[1] for k in s.state_keys if isinstance(k[0], str)}
    assert kinds == {"amb", "mp", "orb", "pmp"}
    assert np.all(np.isfinite(s.code_test_ratio)) and len(s.sat_ids) == len(s.el_rad)


def test_reading_snapshots_does_not_change_the_run(open_sky):
    sc, evs = open_sky
    out = []
    for read in (False, True):
        nav = Navigator(nav_config(sc))
        for ev in evs:
            nav.on_event(ev)
            if read and isinstance(ev, GnssEpoch):
                nav.snapshot()
                nav.geometry_enu()
        out.append(nav.position())
    np.testing.assert_array_equal(out[0], out[1])


def test_few_satellites_still_update_and_none_predicts_only(open_sky):
    """Tightly coupled in earnest: three satellites are three code and three phase rows;
    only an epoch with nothing usable predicts alone, flagged."""
    sc, evs = open_sky
    nav = Navigator(nav_config(sc, use_uwb=False))
    seen, sig, used = [], [], []
    for ev in evs:
        if isinstance(ev, GnssEpoch) and ev.vehicle == "uav":
            t = ev.t_gps_s - sc.t_start_gps_s
            if 15.0 < t <= 25.0:
                ev = keep_sats(ev, np.arange(ev.n) < 3)
            elif 25.0 < t <= 30.0:
                ev = keep_sats(ev, np.zeros(ev.n, dtype=bool))
        nav.on_event(ev)
        if isinstance(ev, GnssEpoch) and ev.vehicle == "uav":
            s = nav.snapshot()
            seen.append((s.health["few_sats"], s.health["predict_only"]))
            sig.append(np.linalg.norm(s.pos_sigma_enu_m))
            used.append(s.counters["code_used"])
    flags = np.array(seen)
    assert flags[15:30, 0].all() and not flags[:15, 0].any() and not flags[31:, 0].any()
    assert not flags[15:25, 1].any() and flags[25:30, 1].all()  # 3 sats update; 0 coast
    assert nav.counters["predict_only"] == 5
    assert all(b - a == 3 for a, b in zip(used[15:24], used[16:25], strict=True))
    assert all(b > a for a, b in zip(sig[25:29], sig[26:30], strict=True))  # grows coasting
    assert sig[-1] < sig[29]


def test_three_satellites_and_a_range_start_the_filter():
    """A deep street (50 m walls, the UAV at 30 m): 3 satellites, never a standalone fix.
    GNSS alone cannot start; with the UWB range the start-up solution has its four rows."""
    sc, evs = events(
        "urban-canyon", seed=4, duration_s=20.0, site__height_right_m=50.0,
        site__height_left_m=50.0,
    )  # fmt: skip
    assert {e.n for e in evs if isinstance(e, GnssEpoch) and e.vehicle == "uav"} == {3}
    alone = Navigator(nav_config(sc, use_uwb=False))
    for ev in evs:
        alone.on_event(ev)
    s = alone.snapshot()
    assert not s.health["initialised"] and s.counters["inits"] == 0
    assert s.counters["gnss_epochs"] == 20 and np.all(np.isnan(s.pos_ecef_m))
    nav = Navigator(nav_config(sc))
    first = None
    for ev in evs:
        nav.on_event(ev)
        if first is None and nav.initialised:
            first = ev.t_gps_s - sc.t_start_gps_s
    assert first is not None and first <= 2.0  # the first epoch's range completes it
    assert nav.counters["uwb_used"] >= 15 and nav.counters["code_used"] >= 3 * 15


def test_start_up_attitude_comes_from_the_sensors(open_sky):
    sc, evs = open_sky
    nav = Navigator(nav_config(sc))
    for ev in evs[:300]:
        nav.on_event(ev)
    assert nav.initialised and nav.init_source == "attitude"  # the autopilot's ATTITUDE
    no_report = [e for e in evs if not isinstance(e, AttitudeReport)]
    nav = Navigator(nav_config(sc))
    for ev in no_report[:300]:
        nav.on_event(ev)
    assert nav.init_source.startswith("levelling")


def test_the_filter_never_sees_the_truth_nor_the_ugvs_state(open_sky):
    """Truth and VehicleState events are ignored: a stream without them gives the same
    numbers to the last bit."""
    sc, evs = open_sky
    out = []
    for stream in (evs, [e for e in evs if not isinstance(e, Truth | VehicleState)]):
        nav = Navigator(nav_config(sc))
        for ev in stream:
            nav.on_event(ev)
        s = nav.snapshot()
        out.append((s.pos_ecef_m, s.P, s.pdop_aug, nav.init_source))
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])
    assert out[0][2:] == out[1][2:]


def test_the_reported_solution_is_computed_once_per_change(open_sky):
    """Reads between two events share one report (the sphere quadrature runs once), hand
    out copies, and the next event that changes the filter gives a new one."""
    sc, evs = open_sky
    nav = Navigator(nav_config(sc, uwb_tie_fraction=0.0))  # never tied: the sphere at reports
    k = next(i for i, ev in enumerate(evs) if isinstance(ev, GnssEpoch) and i > len(evs) // 2)
    for ev in evs[: k + 1]:
        nav.on_event(ev)
    assert nav.hypotheses[0].uwb.sphere_terms(
        nav.state.motion.t
    )  # a free track: the sphere applies
    a, b = nav.snapshot(), nav.snapshot()
    rep = nav._reported()
    assert nav._reported() is rep
    np.testing.assert_array_equal(a.pos_ecef_m, b.pos_ecef_m)
    np.testing.assert_array_equal(a.P, b.P)
    np.testing.assert_array_equal(nav.position(), a.pos_ecef_m)
    np.testing.assert_array_equal(nav.pos_cov_ecef(), a.P[POS, POS])
    a.pos_ecef_m[:] = 0.0  # a copy: the next read is not changed
    np.testing.assert_array_equal(nav.position(), b.pos_ecef_m)
    imu = next(ev for ev in evs[k + 1 :] if isinstance(ev, ImuSample))
    nav.on_event(imu)
    assert nav._reported() is not rep
    assert not np.array_equal(nav.position(), b.pos_ecef_m)
    nav.on_event(Truth(imu.t_gps_s, "uav", *(np.zeros(3),) * 2, np.r_[1.0, 0, 0, 0]))
    assert nav._reported() is nav._reported()


def test_config_is_validated():
    with pytest.raises(ValueError, match="multipath_mode"):
        NavConfig(multipath_mode="bogus")
    with pytest.raises(ValueError, match="cov_step_s"):
        NavConfig(cov_step_s=0.0)
    with pytest.raises(ValueError, match="mp_adapt_gain"):
        NavConfig(mp_adapt_gain=-0.1)


def test_hypothesis_score_is_the_gaussian_log_likelihood():
    """The score of a hypothesis is -2 log N(y; 0, S) without the 2 pi constant: the wider
    of two covariances that see the same small innovation scores worse (the log-det),
    which the normalised innovations alone would reverse."""
    from scipy.stats import multivariate_normal

    from coopnav_mav.core.nav.state import FilterState

    rng = np.random.default_rng(3)
    A = rng.normal(size=(3, 3))
    S = A @ A.T + np.eye(3)
    y = rng.normal(size=3)
    fs = FilterState(None, None, None, {})
    fs.score(y, S)
    ref = -2.0 * multivariate_normal(np.zeros(3), S).logpdf(y) - 3 * np.log(2 * np.pi)
    np.testing.assert_allclose(fs.score_sum, ref, rtol=1e-12)
    fs.score(np.array([np.nan, 0.5]), np.diag([1.0, 4.0]))  # a NaN row is not scored
    np.testing.assert_allclose(fs.score_sum - ref, 0.25 / 4.0 + np.log(4.0), rtol=1e-12)
    tight, wide = FilterState(None, None, None, {}), FilterState(None, None, None, {})
    tight.score(np.array([0.5]), np.array([[1.0]]))
    wide.score(np.array([0.5]), np.array([[100.0]]))
    assert tight.score_sum < wide.score_sum


def test_multipath_rescale_is_the_congruence_of_the_regression():
    """:func:`gnss.rescaled` is ``T P T^T`` with ``T = [[I, (s - 1) B], [0, s I]]``,
    ``B = P_om P_mm^-1``: the multipath states scaled by ``s``, the rest's error part the
    multipath explains with them, what it does not explain (the Schur complement) kept."""
    from coopnav_mav.core.nav.gnss import rescaled

    rng = np.random.default_rng(5)
    A = rng.normal(size=(7, 7))
    P = A @ A.T + 0.1 * np.eye(7)
    m, o = np.array([2, 5, 6]), np.array([0, 1, 3, 4])
    s2 = 2.7
    B = P[np.ix_(o, m)] @ np.linalg.inv(P[np.ix_(m, m)])
    T = np.eye(7)
    T[np.ix_(o, m)] = (np.sqrt(s2) - 1.0) * B
    T[np.ix_(m, m)] *= np.sqrt(s2)
    out = rescaled(P, m, s2)
    np.testing.assert_allclose(out, T @ P @ T.T, rtol=1e-12, atol=1e-12)

    def schur(Q):
        return Q[np.ix_(o, o)] - Q[np.ix_(o, m)] @ np.linalg.solve(Q[np.ix_(m, m)], Q[np.ix_(m, o)])

    np.testing.assert_allclose(schur(out), schur(P), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(rescaled(out, m, 1.0 / s2), P, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("factor", [0.5, 2.0])
def test_the_code_innovations_size_the_multipath(factor):
    """A filter told a multipath sigma ``factor`` times the building's true one scales it
    back toward the truth from its code innovations (its variance scale toward
    ``1 / factor^2``); with the scale frozen it keeps the wrong one."""
    sc, evs = events("building", seed=0, duration_s=40.0)
    gnss = dataclasses.replace(
        sc.uav_gnss,
        mp_sigma_m=sc.uav_gnss.mp_sigma_m * factor,
        mp_phase_sigma_m=sc.uav_gnss.mp_phase_sigma_m * factor,
    )
    scales = []
    for gain in (NavConfig().mp_adapt_gain, 0.0):
        nav = Navigator(nav_config(sc, gnss=gnss, use_uwb=False, mp_adapt_gain=gain))
        for ev in evs:
            nav.on_event(ev)
        scales.append(nav.hypotheses[0].gnss.mp_scale)
    truth = 1.0 / factor**2
    assert abs(np.log(scales[0] / truth)) < 0.5 * abs(np.log(truth)), scales  # over halfway
    assert scales[1] == 1.0


def test_without_gnss_the_filter_starts_at_its_fix_on_the_floor(open_sky):
    """No GNSS receiver (indoors): the filter starts at the UAV's own 3-D fix, at its time,
    the fix's accuracy its position covariance (``hacc`` the horizontal radius, ``vacc``
    about the local vertical), the velocity prior in the floor's plane only; its GNSS epochs
    are counted, not fused; a range to a fixed anchor is fused on a moments track; the PV
    model's acceleration has no vertical part and is filterpy's in the plane."""
    from filterpy.common import Q_continuous_white_noise

    frame = LocalFrame(math.radians(50.8), math.radians(12.9), 300.0)
    cfg = NavConfig(motion="pv", use_gnss=False, pv_vertical_scale=0.0, uwb_anchor_mode="off",
                    pv_accel_psd_m2ps3=0.05, init_vel_sigma_mps=0.3)  # fmt: skip
    nav = Navigator(cfg)
    start = frame.enu2ecef([1.0, 2.0, 0.0])
    nan = math.nan
    nav.on_fix(StandaloneFix(10.0, "uav", 2, start, np.zeros(3), 0.0, nan, nan, nan, 0.4, 1e-3))
    assert not nav.initialised  # a 2-D fix starts nothing
    nav.on_fix(StandaloneFix(10.0, "uav", 3, start, np.zeros(3), 0.0, nan, nan, nan, 0.4, 1e-3))
    assert nav.initialised and nav.state.motion.t == 10.0 and nav.counters["inits"] == 1
    lat, lon, _ = ecef2lla(start)
    R = R_enu2ecef(float(lat), float(lon))
    P = nav.state.es.P
    np.testing.assert_allclose(
        R.T @ P[POS, POS] @ R, np.diag([0.08, 0.08, 1e-6]), rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(
        R.T @ P[VEL, VEL] @ R, np.diag([0.09, 0.09, 0.0]), rtol=0, atol=1e-12
    )
    epoch = next(e for e in open_sky[1] if isinstance(e, GnssEpoch) and e.vehicle == "uav")
    nav.on_event(dataclasses.replace(epoch, t_gps_s=10.5))
    c = nav.counters
    assert c["gnss_epochs"] == 1 and c["gnss_updates"] == 0 and c["code_used"] == 0
    anchor = frame.enu2ecef([0.0, 0.0, 0.0])
    nav.on_event(UwbRange(11.0, math.hypot(1.1, 2.1), 0.1, anchor, 0.0, 0.0, 105))
    assert nav.counters["uwb_used"] == 1
    assert nav.hypotheses[0].uwb.tracks[105].mode == "moments"  # no satellites to tie it to
    _, Q = pv_transition(2.0, 0.05, cfg, nav.state.motion.shape)
    up = R[:, 2]
    assert abs(up @ Q[POS, POS] @ up) < 1e-15 and abs(up @ Q[VEL, VEL] @ up) < 1e-15
    q2 = Q_continuous_white_noise(dim=2, dt=2.0, spectral_density=0.05)
    east = R[:, 0]
    for rows, cols, q in ((POS, POS, q2[0, 0]), (POS, VEL, q2[0, 1]), (VEL, VEL, q2[1, 1])):
        assert abs(east @ Q[rows, cols] @ east - q) < 1e-15


def _stepped(evs, t_from_s: float, step_m: float, sats=None):
    """The UAV's epochs from ``t_from_s`` on with ``step_m`` more on the code and the phase
    of ``sats`` (None: every satellite: a step of the receiver's clock)."""
    out = []
    for ev in evs:
        if isinstance(ev, GnssEpoch) and ev.vehicle == "uav" and ev.t_gps_s >= t_from_s:
            on = np.array([sats is None or s in sats for s in ev.sat_ids])
            d = np.where(on, step_m, 0.0)
            ev = dataclasses.replace(ev, pseudorange_m=ev.pseudorange_m + d,
                                     carrier_cycles=ev.carrier_cycles + d / ev.wavelength_m)  # fmt: skip
        out.append(ev)
    return out


def _run(sc, evs):
    nav = Navigator(nav_config(sc))
    truth = None
    for ev in evs:
        nav.on_event(ev)
        if isinstance(ev, Truth) and ev.vehicle == "uav":
            truth = ev
    return nav, float(np.linalg.norm(nav.position() - truth.pos_ecef_m))


@pytest.mark.slow
def test_a_clock_step_keeps_every_ambiguity_and_a_slip_restarts_one(open_sky):
    """A step of the receiver clock beyond its random walk's one-epoch sigma moves every
    phase alike: the clock takes it and no ambiguity restarts; the same step on one
    satellite is a slip: that satellite's ambiguity restarts and the clock takes nothing."""
    sc, evs = open_sky
    t_gnss = [ev.t_gps_s for ev in evs if isinstance(ev, GnssEpoch) and ev.vehicle == "uav"]
    t_step = t_gnss[len(t_gnss) // 2]
    base, err0 = _run(sc, evs)
    c0 = base.counters
    clock, err_clock = _run(sc, _stepped(evs, t_step, 1.5))
    c = clock.counters
    assert c.get("clock_steps", 0) == c0.get("clock_steps", 0) + 1
    assert c["amb_resets_gated"] == c0["amb_resets_gated"]
    assert c["slips_detected"] == c0["slips_detected"]
    assert abs(err_clock - err0) < 0.05
    sat = next(ev for ev in evs if isinstance(ev, GnssEpoch) and ev.vehicle == "uav").sat_ids[0]
    slip, _ = _run(sc, _stepped(evs, t_step, 1.5, {sat}))
    s = slip.counters
    assert s.get("clock_steps", 0) == c0.get("clock_steps", 0)
    assert (s["amb_resets_gated"] + s["slips_detected"]
            > c0["amb_resets_gated"] + c0["slips_detected"])  # fmt: skip
