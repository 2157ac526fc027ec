"""The hypothesis bank (coopnav_mav.core.nav.hypotheses): the mirror through a range's anchor
in closed form, the ranking's margin and window, the weights of the mixture."""

import math

import numpy as np
import pytest

from coopnav_mav.core import frames
from coopnav_mav.core.ekf import ErrorState
from coopnav_mav.core.nav import hypotheses
from coopnav_mav.core.nav.config import NavConfig
from coopnav_mav.core.nav.gnss import GnssFusion
from coopnav_mav.core.nav.hypotheses import Hypothesis, HypothesisBank
from coopnav_mav.core.nav.motion import PvMotion
from coopnav_mav.core.nav.state import COUNTERS, FilterState
from coopnav_mav.core.nav.uwb import UwbFusion
from coopnav_mav.core.process import CLK, N_CORE, POS
from coopnav_mav.core.types import UwbRange

FRAME = frames.LocalFrame(math.radians(47.0), math.radians(8.0), 400.0)
ANCHOR = FRAME.enu2ecef([0.0, 0.0, 0.5])


def hypothesis(pos_enu_m, prior: float = 0.0) -> Hypothesis:
    cfg = NavConfig(motion="pv")
    P0 = np.diag(np.arange(1.0, N_CORE + 1.0))
    P0[POS, CLK] = P0[CLK, POS] = 0.5  # a position-clock correlation the mirror must drop
    x0 = np.zeros(N_CORE)
    x0[CLK] = 100.0
    motion = PvMotion(cfg, 0.0, FRAME.enu2ecef(pos_enu_m), FRAME.vec_enu2ecef([1.0, 2.0, 3.0]))
    fs = FilterState(cfg, ErrorState(P0, x0), motion, dict.fromkeys(COUNTERS, 0))
    gnss = GnssFusion(fs)
    return Hypothesis(fs, gnss, UwbFusion(fs, gnss), prior)


def a_range(t: float = 1.0) -> UwbRange:
    return UwbRange(t, 50.0, 0.05, ANCHOR, 0.1, 0.1)


def test_a_uav_above_its_ugv_has_no_mirror():
    h = hypothesis([30.0, 0.0, 20.0])
    assert h.mirrored(a_range()) is None
    below_margin = hypothesis([30.0, 0.0, 0.5 - 0.9 * hypotheses.MIRROR_BELOW_M])
    assert below_margin.mirrored(a_range()) is None


def test_the_mirror_is_the_reflection_through_the_anchors_horizontal_plane():
    h = hypothesis([30.0, -10.0, -19.5])  # 20 m below the anchor
    sats = FRAME.enu2ecef(np.array([[1e7, 2e7, 1.5e7], [-1.2e7, 0.8e7, 2e7]]))
    h.gnss.used_pos_rot = sats
    m = h.mirrored(a_range())
    assert m is not None and m.fs is not h.fs
    lat, lon, _ = frames.ecef2lla(ANCHOR)
    up = frames.R_enu2ecef(float(lat), float(lon))[:, 2]  # the anchor's own up
    r, r_m = h.fs.motion.pos(), m.fs.motion.pos()
    d_up = float((r - ANCHOR) @ up)
    np.testing.assert_allclose(r_m, r - 2 * d_up * up, rtol=0, atol=1e-6)
    Rf = np.eye(3) - 2 * np.outer(up, up)
    np.testing.assert_allclose(m.fs.motion.vel(), Rf @ h.fs.motion.vel(), rtol=0, atol=1e-12)
    P, Pm = h.fs.es.P, m.fs.es.P
    np.testing.assert_allclose(Pm[POS, POS], Rf @ P[POS, POS] @ Rf, rtol=0, atol=1e-12)
    assert not np.any(Pm[POS, CLK]) and P[POS.start, CLK] == 0.5  # the original is untouched
    dr = np.linalg.norm(sats - r_m, axis=1) - np.linalg.norm(sats - r, axis=1)
    assert m.fs.es.x[CLK] == pytest.approx(100.0 - dr.mean(), abs=1e-6)
    assert h.prior == 0.0 and m.prior == 0.0  # the bank puts the penalty on the one below


def test_the_bank_follows_the_mirror_and_penalises_the_one_below():
    bank = HypothesisBank()
    h = hypothesis([30.0, -10.0, -19.5])
    bank.hyps, bank.t_start = [h], 0.0
    bank.check_mirror(a_range(7.0))
    assert len(bank.hyps) == 2 and bank.counters["mirrors"] == 1 and bank.t_start == 7.0
    assert bank.hyps[0] is h and h.prior == hypotheses.BELOW_GROUND_PRIOR
    bank.check_mirror(a_range(8.0))  # while ambiguous: no mirror of a mirror
    assert len(bank.hyps) == 2


def test_ranking_drops_what_the_data_rule_out_and_keeps_the_best_after_the_window():
    bank = HypothesisBank()
    a, b, c = (hypothesis([0.0, 0.0, 30.0], p) for p in (5.0, 0.0, 0.0))
    c.prior = hypotheses.HYPOTHESIS_MARGIN + 0.1  # 13.9 behind the best
    bank.hyps, bank.t_start = [a, b, c], 100.0
    bank.rank(101.0)
    assert bank.hyps == [b, a]
    w = bank.weights()
    np.testing.assert_allclose(w, np.array([1.0, math.exp(-2.5)]) / (1 + math.exp(-2.5)))
    bank.rank(100.0 + hypotheses.HYPOTHESIS_WINDOW_S)
    assert bank.hyps == [b]


def test_the_report_conditions_every_state_on_the_sphere_together():
    """One Gaussian: a velocity error that is a linear function of the position error (``v =
    K r``, perfectly correlated) stays that function of it in the report -- the sphere's
    correction of the velocity is ``K`` times the position's, its covariance ``K P K^T`` --
    and the snapshot reports the corrected velocity with that covariance."""
    from coopnav_mav.core.nav.snapshot import snapshot_of
    from coopnav_mav.core.process import VEL

    cfg = NavConfig(motion="pv", uwb_anchor_mode="off", pv_accel_psd_m2ps3=1e-12,
                    tropo_q_m2ps=0.0)  # fmt: skip
    rng = np.random.default_rng(5)
    R = FRAME.R_enu2ecef
    P_pp = R @ np.diag([15.0, 4.0, 15.0]) ** 2 @ R.T
    K = 0.02 * rng.normal(size=(3, 3))
    P0 = np.eye(N_CORE) * 1e-8
    P0[POS, POS] = P_pp
    P0[VEL, POS] = K @ P_pp
    P0[POS, VEL] = P_pp @ K.T
    P0[VEL, VEL] = K @ P_pp @ K.T + np.eye(3) * 1e-12
    motion = PvMotion(cfg, 0.0, FRAME.enu2ecef([8.0, -60.0, 30.0]), np.zeros(3))
    fs = FilterState(cfg, ErrorState(P0), motion, dict.fromkeys(COUNTERS, 0))
    gnss = GnssFusion(fs)
    gnss.sats = ("G01", "G02", "G03", "G04", "G05")  # what the range track reads of it
    h = Hypothesis(fs, gnss, UwbFusion(fs, gnss))
    rho = float(np.linalg.norm(FRAME.enu2ecef([0.0, -70.0, 30.0]) - ANCHOR))
    for t in (1.0, 2.0):
        h.fuse(UwbRange(t, rho, 0.05, ANCHOR, 0.0, 0.0))
    assert h.uwb.free_track(2)
    P = fs.P_now()
    K_now = np.linalg.solve(P[POS, POS], P[POS, VEL]).T  # v = K_now r, still
    dx, Pr, failed = h.on_spheres()
    assert failed == 0 and np.linalg.norm(dx[POS]) > 1.0  # the sphere moved the position
    np.testing.assert_allclose(dx[VEL], K_now @ dx[POS], rtol=0, atol=1e-7)
    np.testing.assert_allclose(Pr[VEL, VEL], K_now @ Pr[POS, POS] @ K_now.T, rtol=0, atol=1e-7)
    from coopnav_mav.core.nav.hypotheses import Report

    rep = Report(dx, Pr, fs.motion.pos() + dx[POS], Pr[POS, POS])
    snap = snapshot_of(h, rep, False, np.zeros((0, 4)), None, {}, {})
    np.testing.assert_allclose(snap.vel_ecef_mps, fs.motion.vel() + dx[VEL], rtol=0, atol=0)
    np.testing.assert_allclose(snap.pos_ecef_m, fs.motion.pos() + dx[POS], rtol=0, atol=0)
    np.testing.assert_array_equal(snap.P, Pr)
