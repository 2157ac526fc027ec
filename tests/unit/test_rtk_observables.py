"""A receiver's RTK observables from a real RINEX epoch: both frequencies, their own LLI.

GEONET 0759 (tests/data/gnss/rtklib): at its 40th epoch (00:19:30) G01 has LLI 1 on L1 and
5 on L2 (bit 0 lost lock, bit 2 anti-spoofing), at its 41st 0 and 5: L2 lost again, L1
kept."""

import numpy as np

from coopnav_mav import gnss_files
from coopnav_mav.core.obs_prep import LAMBDA_L1_M, LAMBDA_L2_M, ObsPreparer
from coopnav_mav.core.rtk import observables

from testkit import DATA_DIR

RTK = DATA_DIR / "gnss" / "rtklib"


def test_dual_frequency_observables_of_a_real_epoch():
    obs = gnss_files.load_obs(RTK / "07590920.05o")
    nav = gnss_files.load_nav(RTK / "07590920.05n")
    prep = ObsPreparer(nav, "L1", iono=False, approx_pos_ecef_m=obs.header.approx_pos_ecef_m)
    eps = {}
    for k in (39, 40):
        raw = obs.epochs[k]
        p = prep.prepare(raw)
        eps[k] = (observables.from_rinex(p, raw), p, raw)
    e, p, raw = eps[39]
    assert e.sat_ids == p.gnss.sat_ids and e.freqs == ("L1", "L2") and e.n >= 7
    rows = [raw.sat_ids.index(s) for s in e.sat_ids]
    np.testing.assert_array_equal(e.code_m[:, 0], p.gnss.pseudorange_m)  # C1, no iono removed
    np.testing.assert_array_equal(e.code_m[:, 1], raw.column("P2")[rows])
    np.testing.assert_array_equal(e.phase_cycles[:, 0], raw.column("L1")[rows])
    np.testing.assert_array_equal(e.phase_cycles[:, 1], raw.column("L2")[rows])
    np.testing.assert_array_equal(e.wavelength_m, np.tile([LAMBDA_L1_M, LAMBDA_L2_M], (e.n, 1)))
    np.testing.assert_array_equal(e.sat_pos_ecef_m, p.gnss.sat_pos_ecef_m)
    assert np.all(np.isnan(e.doppler_hz))  # the file has no Doppler
    g01 = e.sat_ids.index("G01")
    assert e.lost_lock[g01].tolist() == [True, True]
    assert np.count_nonzero(e.lost_lock) == 2
    e2 = eps[40][0]
    assert e2.lost_lock[e2.sat_ids.index("G01")].tolist() == [False, True]
    assert e.fix is p.fix and e.t_gps_s == p.gnss.t_gps_s


def test_a_vehicles_raw_gnss_gives_both_bands_and_their_own_lock():
    """A simulated dual-frequency epoch (the open sky's receivers) as it arrives on the
    link: each band's code, phase, Doppler and wavelength in its column; a phase not
    tracked continuously (``lock`` False) or flagged is lost lock on that band only."""
    import dataclasses

    from coopnav_mav.core.types import GnssEpoch
    from sitl_sim.scenario import load_scenario
    from sitl_sim.world import generate

    sc = load_scenario("open-sky", seed=2, duration_s=3.0)
    g = [e for e in generate(sc, 2, 3.0).events() if isinstance(e, GnssEpoch)][-1]
    assert g.dual_frequency and g.lock.all() and g.lock_f2.all()  # tracked since the last
    lock2 = g.lock_f2.copy()
    lock2[1] = False
    slip = g.slip.copy()
    slip[2] = True
    g = dataclasses.replace(g, lock_f2=lock2, slip=slip)
    e = observables.from_gnss(g)
    assert e.freqs == ("L1", "L2") and e.code_m.shape == (g.n, 2)
    for col, (code, phase, dop, lam) in enumerate(
        ((g.pseudorange_m, g.carrier_cycles, g.doppler_hz, g.wavelength_m),
         (g.pseudorange_f2_m, g.carrier_f2_cycles, g.doppler_f2_hz, g.wavelength_f2_m))
    ):  # fmt: skip
        np.testing.assert_array_equal(e.code_m[:, col], code)
        np.testing.assert_array_equal(e.phase_cycles[:, col], phase)
        np.testing.assert_array_equal(e.doppler_hz[:, col], dop)
        np.testing.assert_array_equal(e.wavelength_m[:, col], lam)
    assert np.argwhere(e.lost_lock).tolist() == [[1, 1], [2, 0]]
    one = observables.from_gnss(dataclasses.replace(
        g, pseudorange_f2_m=None, carrier_f2_cycles=None, doppler_f2_hz=None, cn0_f2_dbhz=None,
        wavelength_f2_m=None, lock_f2=None, slip_f2=None))  # fmt: skip
    assert one.freqs == ("L1",) and one.code_m.shape == (g.n, 1)
    np.testing.assert_array_equal(one.phase_cycles[:, 0], e.phase_cycles[:, 0])
