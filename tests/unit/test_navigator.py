"""Navigator: start-up, snapshot, geometry, predict-only with few satellites, bookkeeping."""

import dataclasses

import numpy as np
import pytest

from coopnav_mav.core import dop
from coopnav_mav.core.navigator import NavConfig, Navigator, NavSnapshot
from coopnav_mav.core.types import GnssEpoch, Truth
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
    truth = None
    for ev in evs:
        nav.on_event(ev)
        if isinstance(ev, Truth) and ev.vehicle == "uav":
            truth = ev
    s = nav.snapshot()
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
    assert s.pdop_aug <= s.pdop_gnss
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


def test_fewer_than_four_satellites_predicts_only_then_recovers(open_sky):
    sc, evs = open_sky
    nav = Navigator(nav_config(sc, use_uwb=False))
    seen, sig = [], []
    for ev in evs:
        if (
            isinstance(ev, GnssEpoch)
            and ev.receiver == "uav"
            and 15.0 < ev.t_gps_s - sc.t_start_gps_s <= 25.0
        ):
            ev = keep_sats(ev, np.arange(ev.n) < 3)
        nav.on_event(ev)
        if isinstance(ev, GnssEpoch) and ev.receiver == "uav":
            s = nav.snapshot()
            seen.append((s.health["few_sats"], s.health["predict_only"]))
            sig.append(np.linalg.norm(s.pos_sigma_enu_m))
    flags = np.array(seen)
    assert flags[15:25].all() and not flags[:15].any() and not flags[26:].any()
    assert nav.counters["predict_only"] == 10
    assert all(b > a for a, b in zip(sig[16:24], sig[17:25], strict=True))  # grows coasting
    assert sig[24] > sig[14]
    assert sig[-1] < sig[24]


def test_no_fix_no_start():
    # a deep street (60 m walls, the UAV at 30 m): 3 satellites, so never a standalone fix
    sc, evs = events(
        "urban-canyon", seed=3, duration_s=5.0, site__height_right_m=60.0, site__height_left_m=60.0
    )
    assert max(e.n for e in evs if isinstance(e, GnssEpoch) and e.receiver == "uav") < 4
    nav = Navigator(nav_config(sc))
    for ev in evs:
        nav.on_event(ev)
    s = nav.snapshot()
    assert not s.health["initialised"] and s.counters["inits"] == 0
    assert s.counters["gnss_epochs"] == 5 and np.all(np.isnan(s.pos_ecef_m))


def test_config_is_validated():
    with pytest.raises(ValueError, match="multipath_mode"):
        NavConfig(multipath_mode="bogus")
    with pytest.raises(ValueError, match="cov_step_s"):
        NavConfig(cov_step_s=0.0)
