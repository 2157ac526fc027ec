"""Cycle-slip tests: LLI, geometry-free, Doppler; closed forms and real data.

Real data: ARL1's arlm200b.15o (GPSTk's test data: L1 L2 D1 D2, 30 s) has G10 tracking L1
with jumps of 10^5 to 10^9 cycles from 01:10:30 on, none flagged by its LLI."""

import numpy as np
import pytest

from coopnav_mav import gnss_files
from coopnav_mav.core.obs_prep import LAMBDA_L1_M, LAMBDA_L2_M
from coopnav_mav.core.rtk import slips

from testkit import DATA_DIR

LAM = np.array([LAMBDA_L1_M, LAMBDA_L2_M])


def test_lli_bit_zero_only():
    got = slips.lli_slips(np.array([[0, 1], [2, 3], [4, 5]], dtype=np.int8))
    np.testing.assert_array_equal(got, [[False, True], [False, True], [False, True]])


def _phases(range_m, n1=1000.0, n2=-700.0, iono_m=0.0):
    """Phases (cycles) of a range on L1/L2 with an L1 ionosphere advance ``iono_m``."""
    k = (LAMBDA_L2_M / LAMBDA_L1_M) ** 2
    p1 = (range_m - iono_m) / LAMBDA_L1_M + n1
    p2 = (range_m - k * iono_m) / LAMBDA_L2_M + n2
    return np.column_stack((p1, p2))


def test_geometry_free_sees_slips_not_geometry():
    r0 = np.array([2.0e7, 2.1e7, 2.2e7])
    before = slips.geometry_free_m(_phases(r0), LAM)
    moved = _phases(r0 + np.array([300.0, -800.0, 5.0]), iono_m=0.004)  # 30 s of motion
    assert not np.any(slips.geometry_free_slips(slips.geometry_free_m(moved, LAM), before))
    one = moved.copy()
    one[1, 0] += 1.0  # one L1 cycle: 19 cm
    got = slips.geometry_free_slips(slips.geometry_free_m(one, LAM), before)
    np.testing.assert_array_equal(got, [False, True, False])
    # the blind spot: 9 L1 and 7 L2 cycles move it by 3 mm only
    blind = moved.copy()
    blind[2] += (9.0, 7.0)
    d = slips.geometry_free_m(blind, LAM)[2] - slips.geometry_free_m(moved, LAM)[2]
    assert abs(d) == pytest.approx(abs(9 * LAMBDA_L1_M - 7 * LAMBDA_L2_M), abs=1e-3)
    assert not slips.geometry_free_slips(slips.geometry_free_m(blind, LAM), before)[2]
    # a missing phase decides nothing
    nan = moved.copy()
    nan[0, 1] = np.nan
    assert not slips.geometry_free_slips(slips.geometry_free_m(nan, LAM), before)[0]


def test_doppler_sees_slips_through_a_clock_jump():
    rng = np.random.default_rng(4)
    n, dt = 7, 1.0
    dop0 = rng.uniform(-3000.0, 3000.0, (n, 2))
    dop1 = dop0 + rng.uniform(-0.5, 0.5, (n, 2))
    phase0 = rng.uniform(-1e7, 1e7, (n, 2))
    phase1 = phase0 - 0.5 * (dop0 + dop1) * dt + rng.normal(0, 0.01, (n, 2))
    phase1 += 299792.458 / np.array([LAMBDA_L1_M, LAMBDA_L2_M])  # a 1 ms receiver clock step
    assert not np.any(slips.doppler_slips(phase1, phase0, dop1, dop0, dt))
    slipped = phase1.copy()
    slipped[3, 1] += 5.0
    got = slips.doppler_slips(slipped, phase0, dop1, dop0, dt)
    assert np.argwhere(got).tolist() == [[3, 1]]
    # below three satellites there is no telling a clock from a slip
    assert not np.any(slips.doppler_slips(slipped[2:4], phase0[2:4], dop1[2:4], dop0[2:4], dt))


def test_real_unflagged_jumps_are_found_by_doppler_and_geometry_free():
    obs = gnss_files.load_obs(DATA_DIR / "gnss" / "gpstk" / "arlm200b.15o")
    cols = [obs.obs_types.index(t) for t in ("L1", "L2", "D1", "D2")]
    found_dop, found_gf, lli, total = set(), set(), 0, 0
    prev = None
    for ep in obs.epochs:
        if prev is not None:
            ids = [s for s in ep.sat_ids if s in prev.sat_ids]
            i = [ep.sat_ids.index(s) for s in ids]
            j = [prev.sat_ids.index(s) for s in ids]
            now, before = ep.values[i][:, cols], prev.values[j][:, cols]
            dt = ep.t_gps_s - prev.t_gps_s
            d = slips.doppler_slips(now[:, :2], before[:, :2], now[:, 2:], before[:, 2:], dt)
            gf = slips.geometry_free_slips(
                slips.geometry_free_m(now[:, :2], LAM), slips.geometry_free_m(before[:, :2], LAM)
            )
            t = round(ep.t_gps_s % 86400)
            found_dop |= {(t, ids[k]) for k in np.flatnonzero(d.any(axis=1))}
            found_gf |= {(t, ids[k]) for k in np.flatnonzero(gf)}
            lli += int(np.count_nonzero(slips.lli_slips(ep.lli[i][:, cols[:2]])))
            total += len(ids)
        prev = ep
    g10_dop = {t for t, s in found_dop if s == "G10"}
    g10_gf = {t for t, s in found_gf if s == "G10"}
    # G10's L1 jumps every epoch from 01:10:30 (4230 s of day) to 01:14:30
    assert set(range(4230, 4471, 30)) <= g10_dop and set(range(4230, 4471, 30)) <= g10_gf
    assert lli <= 2  # the receiver flagged almost nothing
    # and the Doppler test is quiet elsewhere: a few per cent of satellite-epochs at most
    assert len(found_dop) < 0.03 * total


def test_the_detector_runs_the_three_tests_on_successive_epochs():
    """A receiver's epochs in turn: a satellite acquired is a new signal (no slip), a
    flagged one is the flag's, an unflagged jump on two bands the geometry-free test's, on
    one band (the other missing) the Doppler's; each counted by the first test that saw it."""
    from coopnav_mav.core.rtk.observables import RtkEpoch

    n, dt = 5, 1.0
    rng = np.random.default_rng(9)
    d1 = rng.uniform(-2000.0, 2000.0, n)
    dop = np.column_stack((d1, d1 * LAM[0] / LAM[1]))  # one range rate on both bands
    phase = rng.uniform(-1e6, 1e6, (n, 2))

    def epoch(ids, ph, lost):
        k = len(ids)
        return RtkEpoch(0.0, ids, ("L1", "L2"), np.zeros((k, 2)), ph, dop[:k], lost,
                        np.tile(LAM, (k, 1)), np.zeros((k, 3)), np.zeros(k))  # fmt: skip

    ids = tuple(f"G{i + 1:02d}" for i in range(n))
    det = slips.SlipDetector()
    rows = np.arange(n)
    first = det.step(epoch(ids[:4], phase[:4], np.ones((4, 2), bool)), np.arange(4), dt)
    assert first.all() and det.counters["slip_lli"] == 0  # all new: lost lock, no slip
    nxt = phase - dop * dt
    nxt[1] += (1.0, 1.0)  # unflagged on both bands
    nxt[2, 0] += 4.0  # unflagged, L1 only...
    nxt[2, 1] = np.nan  # ...its L2 not tracked: no geometry-free value
    lost = np.zeros((n, 2), bool)
    lost[0] = True  # flagged
    lost[4] = True  # acquired now
    got = det.step(epoch(ids, nxt, lost), rows, dt)
    assert got[:, 0].tolist() == [True, True, True, False, True]
    # the flag's count is of signals (both bands), the geometry-free test's of satellites
    assert (det.counters["slip_lli"], det.counters["slip_gf"], det.counters["slip_doppler"]) == (
        2, 1, 1,
    )  # fmt: skip
