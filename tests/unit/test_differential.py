"""The navigator's differential fusion (core/nav/differential.py) on simulated flights.

Open sky with both bands (the preset's receivers): the double differences fix at once, and
every fixed baseline is the true relative vector to centimetres (phase multipath) -- the truth here is the
simulator's, never the filter's.  Without the UGV's raw GNSS the filter is the
single-receiver one to the last bit; a range the fix disagrees with refuses it; slips on
either receiver, flagged or not, restart their ambiguities and the fix comes back right."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from coopnav_mav.core.frames import R_enu2ecef, ecef2lla
from coopnav_mav.core.nav import differential
from coopnav_mav.core.navigator import Navigator
from coopnav_mav.core.types import (
    GnssEpoch,
    ImuSample,
    NavSolution,
    Truth,
    UwbRange,
    VehicleState,
)
from sitl_sim.scenario import load_scenario
from sitl_sim.world import generate

from testkit import flight, nav_config

SEED = 1
DURATION_S = 30.0


@pytest.fixture(scope="module")
def open_sky():
    sc = load_scenario("open-sky", seed=SEED, duration_s=DURATION_S)
    return sc, list(generate(sc, SEED, DURATION_S).events())


def fly(sc, events, edit=None, **nav):
    """``(navigator, [(NavSolution, true UAV - UGV in its ENU frame, |UAV error| (m),
    |the UGV's reported position's error| (m))])``."""
    navigator, epochs = flight(nav_config(sc, **{"differential": "auto", **nav}))
    out = []
    for ep, truth in epochs(events, edit):
        ugv = next(e for e in ep.events if type(e) is Truth and e.vehicle == "ugv")
        report = next(e for e in ep.events if type(e) is VehicleState)
        sol = next((o for o in ep.outputs if type(o) is NavSolution), None)
        if sol is None:
            continue
        lat, lon, _ = ecef2lla(sol.pos_ecef_m)
        R = R_enu2ecef(float(lat), float(lon))
        out.append((sol, R.T @ (truth.pos_ecef_m - ugv.pos_ecef_m),
                    float(np.linalg.norm(sol.pos_ecef_m - truth.pos_ecef_m)),
                    float(np.linalg.norm(report.pos_ecef_m - ugv.pos_ecef_m))))  # fmt: skip
    return navigator, out


def test_open_sky_fixes_at_once_and_every_fixed_baseline_is_the_true_one(open_sky):
    sc, evs = open_sky
    nav, sols = fly(sc, evs)
    states = [s.fix_state for s, *_ in sols]
    assert states.count("fixed") >= 0.9 * len(sols)
    for s, true, *_ in sols:
        if s.fix_state == "fixed":
            assert np.linalg.norm(s.baseline_enu_m - true) < 0.06  # a wrong integer: 19 cm
            assert s.fix_ratio >= 3.0 and s.fixed_count >= 3
    c = nav.counters
    assert c["ar_hold"] > 0 and c["dd_epochs"] == len(sols)
    # the UAV's absolute position is the UGV's plus the vector: its error is the report's
    rms = lambda x: float(np.sqrt(np.mean(np.square(x))))  # noqa: E731
    uav, report = rms([e for *_, e, _ in sols]), rms([r for *_, r in sols])
    assert 0.5 * report < uav < 1.5 * report


def test_without_the_ugvs_raw_gnss_it_is_the_single_filter_to_the_last_bit(open_sky):
    sc, evs = open_sky
    no_raw = [e for e in evs if not (type(e) is GnssEpoch and e.vehicle == "ugv")]
    out = []
    for mode in ("auto", "off"):
        nav = Navigator(nav_config(sc, differential=mode))
        for ev in no_raw:
            nav.on_event(ev)
        s = nav.snapshot()
        out.append((s.pos_ecef_m, s.P))
        assert nav.differential().fix_state == "single"
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])


def test_without_an_epoch_end_a_later_event_closes_the_instant(open_sky):
    """A driver that never says where an epoch ends (events straight into the navigator):
    the held epoch is fused when the next instant's first event comes."""
    sc, evs = open_sky
    nav = Navigator(nav_config(sc, differential="auto"))
    for ev in evs:
        nav.on_event(ev)
    epochs = sum(1 for e in evs if type(e) is GnssEpoch and e.vehicle == "uav")
    assert nav.counters["dd_epochs"] == epochs - 1  # the last waits for a later event
    # the next instant's first event (the IMU's next sample) closes the last
    imu = next(e for e in reversed(evs) if type(e) is ImuSample)
    nav.on_event(dataclasses.replace(imu, t_gps_s=max(e.t_gps_s for e in evs) + 0.01))
    assert nav.counters["dd_epochs"] == epochs
    assert nav.differential().fix_state == "fixed"


@pytest.mark.parametrize("bias_m", [0.3, 1.0])
def test_a_range_the_fixed_baseline_disagrees_with_refuses_the_fix(open_sky, bias_m):
    """From the 15th second the range is biased: rejected by its gate and, fixed or not,
    every fix it disagrees with by more than 3 sigma is refused; without the check the
    same integers are accepted."""
    sc, evs = open_sky
    t_bias = sc.t_start_gps_s + 15.0

    def edit(ev):
        if type(ev) is UwbRange and ev.t_gps_s > t_bias:
            return dataclasses.replace(ev, range_m=ev.range_m + bias_m)
        return ev

    nav, sols = fly(sc, evs, edit)
    late = [s.fix_state for s, *_ in sols if s.t_gps_s > t_bias]
    assert late and set(late) == {"float"}
    assert nav.counters["ar_refused"] == len(late) and nav.counters["uwb_rejected"] == len(late)
    nav, sols = fly(sc, evs, edit, ar_range_check=False)
    assert all(s.fix_state == "fixed" for s, *_ in sols if s.t_gps_s > t_bias)


@pytest.mark.parametrize("flagged", [True, False])
def test_a_slip_on_the_ugv_restarts_its_ambiguity_and_the_fix_stays_right(open_sky, flagged):
    """Ten cycles on both of the UGV's bands of one satellite from the 12th second on, its
    lost-lock flag set or not: the flag, or the geometry-free and Doppler tests, see it."""
    sc, evs = open_sky
    t_slip = sc.t_start_gps_s + 12.0
    ugv0 = next(e for e in evs if type(e) is GnssEpoch and e.vehicle == "ugv")
    sat = ugv0.sat_ids[1]

    def edit(ev):
        if not (type(ev) is GnssEpoch and ev.vehicle == "ugv" and ev.t_gps_s >= t_slip):
            return ev
        i = ev.sat_ids.index(sat)
        l1, l2 = ev.carrier_cycles.copy(), ev.carrier_f2_cycles.copy()
        l1[i] += 10.0
        l2[i] += 10.0
        first = abs(ev.t_gps_s - t_slip) < 0.5
        lock = ev.lock.copy()
        lock[i] = lock[i] and not (first and flagged)
        return dataclasses.replace(ev, carrier_cycles=l1, carrier_f2_cycles=l2, lock=lock,
                                   lock_f2=lock.copy())  # fmt: skip

    nav, sols = fly(sc, evs, edit)
    c = nav.counters
    assert c["dd_amb_reset"] >= 2  # both bands of the satellite
    assert c["slip_lli" if flagged else "slip_gf"] >= 1
    for s, true, *_ in sols:
        if s.fix_state == "fixed":
            assert np.linalg.norm(s.baseline_enu_m - true) < 0.06
    assert sols[-1][0].fix_state == "fixed"


def test_on_one_band_the_doppler_sees_an_unflagged_slip():
    """L1 alone (no geometry-free combination): three cycles, no flag, on the UAV's side."""
    sc = load_scenario("open-sky", seed=SEED, duration_s=25.0, frequencies="L1")
    evs = list(generate(sc, SEED, 25.0).events())
    t_slip = sc.t_start_gps_s + 12.0
    sat = next(e for e in evs if type(e) is GnssEpoch and e.vehicle == "uav").sat_ids[2]

    def edit(ev):
        if type(ev) is GnssEpoch and ev.vehicle == "uav" and ev.t_gps_s >= t_slip:
            l1 = ev.carrier_cycles.copy()
            l1[ev.sat_ids.index(sat)] += 3.0
            return dataclasses.replace(ev, carrier_cycles=l1)
        return ev

    nav, sols = fly(sc, evs, edit)
    c = nav.counters
    assert c["slip_doppler"] == 1 and c["slip_lli"] == 0 and c["dd_amb_reset"] >= 1
    assert all(np.linalg.norm(s.baseline_enu_m - t) < 0.06 for s, t, *_ in sols
               if s.fix_state == "fixed")  # fmt: skip


def test_a_mirror_forgets_the_relative_solution(open_sky):
    sc, evs = open_sky
    nav = Navigator(nav_config(sc, differential="auto"))
    for ev in evs[: len(evs) // 2]:
        nav.on_event(ev)
    d = nav.hypotheses[0].diff
    es = nav.state.es
    assert any(differential._is_own(k) for k in es.keys) and d.tracks
    d.reset()
    assert not any(differential._is_own(k) for k in es.keys)
    assert d.fix is None and not d.tracks and not d.active


def test_the_status_of_a_filter_without_the_fusion_is_single():
    nav = Navigator()
    s = nav.differential()
    assert s.fix_state == "single" and math.isnan(s.ratio) and np.all(np.isnan(s.baseline_ecef_m))


def _ambiguity_bound(sc, ds, n_epochs: int, sigma_range_m: float) -> tuple[tuple, np.ndarray]:
    """``(sat_ids, Q)``: the smallest covariance (cycles^2) any estimator can reach for the
    double-differenced L1 ambiguities (against the first satellite) of the run's first
    ``n_epochs``, given the UAV's path relative to its start exactly (the best an INS
    could do): generalised least squares of the unknown start vector ``d0`` and the
    integers as reals on every epoch's double-differenced carrier and code, both
    receivers' multipath first-order Gauss-Markov per satellite as the simulator draws it
    (:mod:`sitl_sim.receiver`), and the range ``|d| + eps`` of white ``sigma_range_m``.
    The UAV must keep one set of satellites, all the UGV's too (asserted)."""
    from coopnav_mav.core.sensor_specs import multipath_scale

    A = ds.arrays
    tabs = [
        {k.split(".", 2)[2]: A[k] for k in A if k.startswith(f"gnss.{v}.")} for v in ("uav", "ugv")
    ]

    def sats(g, e):
        return tuple(g["sat_id"][g["start"][e] : g["start"][e + 1]].tolist())

    ids = sats(tabs[0], 0)
    assert all(sats(tabs[0], e) == ids and set(ids) <= set(sats(tabs[1], e))
               for e in range(n_epochs))  # fmt: skip
    g = tabs[0]
    idx = np.array([g["start"][e] + np.arange(len(ids)) for e in range(n_epochs)])  # (E, S)
    el = g["el_rad"][idx]
    pu = A["truth.uav.pos_ecef_m"][:n_epochs]
    d = pu - A["truth.ugv.pos_ecef_m"][:n_epochs]
    los = g["sat_pos_ecef_m"][idx] - pu[:, None, :]
    los /= np.linalg.norm(los, axis=2, keepdims=True)
    S, K, E = len(ids), len(ids) - 1, n_epochs
    D = np.hstack((-np.ones((K, 1)), np.eye(K)))
    lam = float(g["wavelength_m"][0])
    lag = np.abs(np.subtract.outer(np.arange(E), np.arange(E)))

    def dd_cov(code: bool) -> np.ndarray:  # (E K, E K), epoch-major
        C = np.zeros((E, S, E, S))
        for j in range(S):
            for spec in (sc.uav_gnss, sc.ugv_gnss):
                s = (spec.mp_sigma_m if code else spec.mp_phase_sigma_m) * multipath_scale(
                    spec.mp_el_model, el[:, j]
                )
                w = spec.code_sigma_m**2 if code else spec.phase_noise_sigma_m(el[:, j]) ** 2
                C[:, j, :, j] += np.outer(s, s) * np.exp(-lag / spec.mp_tau_s) + np.diag(
                    np.broadcast_to(w, (E,)))  # fmt: skip
        C = np.einsum("ks,esft,lt->ekfl", D, C, D)
        return C.reshape(E * K, E * K)

    G = np.einsum("ks,esx->ekx", D, los).reshape(E * K, 3)  # d(DD range)/d(d0)
    H_phase = np.hstack((G, np.tile(lam * np.eye(K), (E, 1))))
    H_code = np.hstack((G, np.zeros((E * K, K))))
    H_range = np.hstack((d / np.linalg.norm(d, axis=1, keepdims=True), np.zeros((E, K))))
    info = (H_phase.T @ np.linalg.solve(dd_cov(False), H_phase)
            + H_code.T @ np.linalg.solve(dd_cov(True), H_code)
            + H_range.T @ H_range / sigma_range_m**2)  # fmt: skip
    return ids, np.linalg.inv(info)[3:, 3:]


@pytest.mark.slow
def test_with_the_range_the_float_ambiguities_approach_the_bound_of_the_geometry():
    """Urban canyon, seed 1 (four satellites all the way, L1, the filter told the truth):
    the float double-differenced ambiguities after 240 s are within 2.5 times (in sigma:
    the generalised variance's root, whatever the reference satellite) of the smallest
    covariance the run's geometry allows with the filter's range noise -- phase, code and
    range all counted, the UAV's path known (:func:`_ambiguity_bound`) -- and not below it.
    The range's along-range information must follow the relative vector as the double
    differences shrink it across the range: with the range's identity imposed once, at
    its first tie, the ratio is 2.8 on this run."""
    seed, duration_s = 1, 240.0
    sc = load_scenario("urban-canyon", seed=seed, duration_s=duration_s)
    ds = generate(sc, seed, duration_s)
    nav, epochs = flight(nav_config(sc, differential="auto", use_uwb=True))
    for _ in epochs(ds.events()):
        pass
    ids, Q_bound = _ambiguity_bound(sc, ds, int(duration_s * sc.gnss_hz), sc.uwb.filter_sigma_m)
    es = nav.state.es
    i = es.indices([(s, "sdamb_L1") for s in ids])
    assert np.all(i >= 0)
    T = np.hstack((-np.ones((len(ids) - 1, 1)), np.eye(len(ids) - 1)))
    Q = T @ es.P[np.ix_(i, i)] @ T.T
    ratio = (np.linalg.det(Q) / np.linalg.det(Q_bound)) ** (1.0 / (2 * len(ids) - 2))
    assert 1.0 <= ratio <= 2.5, ratio
    assert nav.counters["dd_range_retie"] >= 1
