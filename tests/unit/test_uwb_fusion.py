"""UWB range fusion: a still geometry gains no information across the line of sight, however
the estimate wanders; the curvature state is carried exactly between lines of sight; a free
track's first range is spent on its curvature, a narrow sphere ties it, a wide one frees it
again; the report state keeps repeated ranges from averaging the anchor's error away."""

import math

import numpy as np
import pytest

from coopnav_mav.core import frames
from coopnav_mav.core.ekf import ErrorState, scalar_update
from coopnav_mav.core.nav.config import NavConfig
from coopnav_mav.core.nav.hypotheses import Hypothesis
from coopnav_mav.core.nav.motion import PvMotion
from coopnav_mav.core.nav.state import COUNTERS, FilterState
from coopnav_mav.core.nav.uwb import UwbFusion
from coopnav_mav.core.process import N_CORE, POS, VEL
from coopnav_mav.core.sensor_specs import UwbSpec
from coopnav_mav.core.types import UwbRange

LAT, LON = math.radians(39.63), math.radians(-79.95)
FRAME = frames.LocalFrame(LAT, LON, 300.0)
ANCHOR = FRAME.enu2ecef([0.0, -100.0, 0.5])
TRUTH = FRAME.enu2ecef([0.0, 0.0, 30.0])
SIGMA_ENU_M = np.array([20.0, 5.0, 20.0])  # weak across the line of sight (E, U)


def filter_state(cfg: NavConfig) -> FilterState:
    R = FRAME.R_enu2ecef
    P0 = np.eye(N_CORE) * 1e-6
    P0[POS, POS] = R @ np.diag(SIGMA_ENU_M**2) @ R.T
    start = TRUTH + R @ np.array([12.0, 3.0, -15.0])  # a start off the truth
    return FilterState(
        cfg, ErrorState(P0), PvMotion(cfg, 0.0, start, np.zeros(3)), dict.fromkeys(COUNTERS, 0)
    )


def ranges(n: int):
    rho = float(np.linalg.norm(TRUTH - ANCHOR))
    for k in range(n):
        yield UwbRange(float(k + 1), rho, 0.05, ANCHOR, 0.0, 0.0)


def wander(fs: FilterState, k: int) -> None:
    """Move the estimate across the line of sight as GNSS corrections would (no
    information about the range): metres, perpendicular to the line of sight."""
    R = FRAME.R_enu2ecef
    u = fs.motion.pos() - ANCHOR
    u /= np.linalg.norm(u)
    step = R @ (np.array([np.sin(0.7 * k), 0.0, np.cos(0.45 * k)]) * 8.0)
    dx = np.zeros(fs.es.n)
    dx[POS] = step - (step @ u) * u
    fs.motion.correct(dx)
    fs.pos_corr_total_m += dx[POS]


def cross_range_information(fs: FilterState, P0: np.ndarray, u: np.ndarray) -> float:
    """Information the ranges added across ``u`` (position marginal), relative to along it:
    ``|Q dI Q| / (u^T dI u)``, ``dI = P^-1 - P0^-1``, ``Q = I - u u^T``."""
    dI = np.linalg.inv(fs.es.P[POS, POS]) - np.linalg.inv(P0[POS, POS])
    Q = np.eye(3) - np.outer(u, u)
    return float(np.linalg.norm(Q @ dI @ Q, 2) / (u @ dI @ u))


def range_path(fs: FilterState, uwb: UwbFusion):
    """The filter's one sensor path for ranges: the motion to the range's time, then the
    update (:meth:`Hypothesis.fuse`)."""
    return Hypothesis(fs, None, uwb).fuse


def run(fs: FilterState, fuse) -> np.ndarray:
    """Fuse 60 ranges, the estimate wandering between them; the first line of sight."""
    u0 = None
    for k, u in enumerate(ranges(60)):
        if u0 is None:
            d = fs.motion.pos() - ANCHOR
            u0 = d / np.linalg.norm(d)
        fuse(u)
        wander(fs, k)
    return u0


def test_a_still_geometry_gains_nothing_across_the_line_of_sight():
    cfg = NavConfig(uwb_anchor_mode="off", pv_accel_psd_m2ps3=1e-12, tropo_q_m2ps=0.0)
    fs = filter_state(cfg)
    P0 = fs.es.P.copy()
    u0 = run(fs, range_path(fs, UwbFusion(fs)))
    assert fs.counters["uwb_used"] == 60
    # every row informs the one combination the first did: rank one, along its line of sight
    assert cross_range_information(fs, P0, u0) < 1e-4
    assert u0 @ np.linalg.inv(fs.es.P[POS, POS]) @ u0 > 2 * u0 @ np.linalg.inv(P0[POS, POS]) @ u0


def test_a_plain_ekf_would_invent_it():
    """The same loop with the row re-linearised at each estimate (the textbook EKF): it
    adds information across the line of sight although the sphere gives none -- what the
    test above guards against."""
    cfg = NavConfig()
    fs = filter_state(cfg)
    P0 = fs.es.P.copy()

    def ekf(u):
        d = fs.motion.pos() - ANCHOR
        h = np.zeros(fs.es.n)
        h[POS] = d / np.linalg.norm(d)
        res = scalar_update(fs.es.P, h, u.range_m - float(np.linalg.norm(d)), 0.05**2, math.inf)
        fs.es.P = res.P
        fs.feedback(res.dx)

    u0 = run(fs, ekf)
    assert cross_range_information(fs, P0, u0) > 0.01


def _carried(cfg: NavConfig, dd: np.ndarray, tilt=None, P_rel=None, S_dd=None):
    """One range's track, then its curvature carried through the relative motion ``dd``
    (coupled) from its line of sight tilted by ``tilt``: ``(fs, key, p, d_hat, c_before,
    P_before, u_old, u_new)``."""
    fs = filter_state(cfg)
    uwb = UwbFusion(fs)
    u0 = next(ranges(1))
    range_path(fs, uwb)(u0)
    es = fs.es
    key = (("anchor", 2), "curv")
    d_hat = fs.motion.pos() - ANCHOR
    u_new = d_hat / np.linalg.norm(d_hat)
    u_old = uwb.tracks[2].u + (0.0 if tilt is None else tilt)
    u_old /= np.linalg.norm(u_old)
    c_before, P_before = float(es.x[es.index(key)]), es.P.copy()
    uwb._carry(key, u_old, u_new, d_hat, dd, uwb.anchors.terms(u0, ANCHOR), True, P_rel, S_dd)
    return fs, key, d_hat - dd, d_hat, c_before, P_before, u_old, u_new


def test_changing_the_line_of_sight_carries_the_curvature_exactly():
    """``c_u(d) = |d| - u . d``: after the change of line of sight (no motion) the state's
    nominal plus its correction for any error ``delta`` is ``c_u'(d_hat + delta)``."""
    tilt = np.array([0.0, 0.05, -0.03])
    fs, key, _, d_hat, c_before, P_before, u_old, u_new = _carried(
        NavConfig(uwb_anchor_mode="off"), np.zeros(3), tilt
    )
    es = fs.es
    i_c = es.index(key)
    # nominal: c' = c + (u - u') . d_hat
    assert es.x[i_c] == pytest.approx(c_before + (u_old - u_new) @ d_hat, abs=1e-9)
    # covariance: P' = T P T^T with T = I + e_c w^T, w = (u - u') on the position
    w = np.zeros(es.n)
    w[POS] = u_old - u_new
    T = np.eye(es.n)
    T[i_c] += w
    np.testing.assert_allclose(es.P, T @ P_before @ T.T, rtol=0, atol=1e-9)


class _Sats:
    """What a range track reads of its hypothesis' GNSS fusion: the satellites it sees."""

    def __init__(self, n: int) -> None:
        self.sats = tuple(f"G{i:02d}" for i in range(n))


def test_a_free_track_tells_the_running_filter_nothing_and_the_report_the_sphere():
    """With a GNSS fusion the curvature is free: a still geometry's ranges add no position
    information to the running filter at all (along the line of sight included) -- the
    same filter without ranges has the same position covariance -- and the sphere applied
    at report time (coopnav_mav.core.nav.sphere) then pins the range."""
    from coopnav_mav.core.nav import sphere

    cfg = NavConfig(uwb_anchor_mode="off", pv_accel_psd_m2ps3=1e-12, tropo_q_m2ps=0.0)
    fs, ref = filter_state(cfg), filter_state(cfg)
    for f in (fs, ref):  # a still UAV: what the ranges say of its motion is not the point
        f.es.P[VEL, VEL] = np.eye(3) * 1e-14
    uwb = UwbFusion(fs, _Sats(5))
    u0 = run(fs, range_path(fs, uwb))
    for k, u in enumerate(ranges(60)):  # the same filter and wander, no range fused
        ref.propagate_to(u.t_gps_s)
        wander(ref, k)
    assert uwb.free_track(2) and fs.counters["uwb_used"] == 60
    assert fs.counters["uwb_turns"] == 0 and fs.counters["uwb_tied"] == 0
    dI = np.linalg.inv(fs.es.P[POS, POS]) - np.linalg.inv(ref.es.P[POS, POS])
    assert np.max(np.abs(dI)) * np.max(SIGMA_ENU_M) ** 2 < 1e-6
    (Hz, W, d_hat, c_bar, u, up), = uwb.sphere_terms(60.0)  # fmt: skip
    dx, P, _, _ = sphere.apply(fs.es.P, np.zeros(fs.es.n), Hz, W, d_hat, c_bar, u, up)
    pos = fs.motion.pos() + dx[POS]
    rho = float(np.linalg.norm(TRUTH - ANCHOR))
    s_run = math.sqrt(u0 @ fs.es.P[POS, POS] @ u0)
    s_rep = math.sqrt(u0 @ P[POS, POS] @ u0)
    assert s_rep < s_run / 3
    # the reported point lies inside the sphere by about the curvature of its spread
    assert -3 * s_rep < float(np.linalg.norm(pos - ANCHOR)) - rho <= 0.05


@pytest.mark.parametrize("n_sats", [3, 6])
def test_a_free_tracks_first_range_is_spent_on_its_curvature(n_sats):
    """However few the satellites, a track with a GNSS fusion starts free: its curvature is
    what the first range says, ``c = y - h x``, its error ``-h . delta_x - eps`` (``P_cc = h P
    h^T + R``, ``P_cx = -h P``), and nothing else of the filter changes."""
    cfg = NavConfig(uwb_anchor_mode="off", uwb=UwbSpec(nlos_bias_m=0.0))  # no radio bias
    fs = filter_state(cfg)
    uwb = UwbFusion(fs, _Sats(n_sats))
    u = next(ranges(1))
    fs.propagate_to(u.t_gps_s)
    P, r = fs.es.P.copy(), fs.motion.pos()
    uwb.update(u)
    assert uwb.free_track(2) and uwb.tracks[2].mode == "free"
    es = fs.es
    i_c = es.index((("anchor", 2), "curv"))
    keep = np.arange(es.n) != i_c
    np.testing.assert_array_equal(es.P[np.ix_(keep, keep)], P)
    np.testing.assert_array_equal(fs.motion.pos(), r)
    d = r - ANCHOR
    h = np.zeros(P.shape[0])
    h[POS] = d / np.linalg.norm(d)
    assert es.x[i_c] == pytest.approx(u.range_m - np.linalg.norm(d), abs=1e-9)
    np.testing.assert_allclose(es.P[i_c, keep], -h @ P, rtol=0, atol=1e-9)
    assert es.P[i_c, i_c] == pytest.approx(h @ P @ h + 0.05**2, rel=1e-12)


def test_without_satellites_a_track_is_moments():
    """No GNSS fusion (the indoor UWB set): the curvature starts at its moments."""
    cfg = NavConfig(uwb_anchor_mode="off")
    fs = filter_state(cfg)
    uwb = UwbFusion(fs)
    range_path(fs, uwb)(next(ranges(1)))
    assert not uwb.free_track(2) and uwb.tracks[2].mode == "moments"
    assert uwb.sphere_terms(1.0) == []
    i_c = fs.es.index((("anchor", 2), "curv"))
    assert fs.es.P[i_c, i_c] < 100.0  # the curvature's moments, not a flat prior


def test_a_narrow_sphere_ties_the_track_and_a_wide_one_frees_it_again():
    """Decimetres of cross-range uncertainty at 100 m: the sphere's posterior is Gaussian
    after the second range, it is applied once and the track is tied -- its ranges then
    inform the filter along the line of sight; the satellites lost (tens of metres across
    it), the next range frees the track again and is spent on its curvature."""
    cfg = NavConfig(uwb_anchor_mode="off", pv_accel_psd_m2ps3=1e-12, tropo_q_m2ps=0.0)
    fs = filter_state(cfg)
    R = FRAME.R_enu2ecef
    fs.es.P[POS, POS] = R @ np.diag([0.3, 0.3, 0.3]) ** 2 @ R.T
    uwb = UwbFusion(fs, _Sats(6))
    path = range_path(fs, uwb)
    it = ranges(12)
    path(next(it))
    assert uwb.free_track(2)
    d = fs.motion.pos() - ANCHOR
    u0 = d / np.linalg.norm(d)
    v_before = float(u0 @ fs.es.P[POS, POS] @ u0)
    path(next(it))
    assert uwb.tracks[2].mode == "tied" and fs.counters["uwb_tied"] == 1
    assert uwb.sphere_terms(2.0) == []  # applied once, in the filter: not again at report
    for u in it:
        path(u)
    assert float(u0 @ fs.es.P[POS, POS] @ u0) < 0.1 * v_before
    assert fs.counters["uwb_tied"] == 1 and fs.counters["uwb_untied"] == 0
    fs.es.P[POS, POS] += R @ np.diag([30.0, 1.0, 30.0]) ** 2 @ R.T  # the satellites lost
    P = fs.es.P.copy()
    i_c = fs.es.index((("anchor", 2), "curv"))
    keep = np.arange(fs.es.n) != i_c
    uwb.update(UwbRange(13.0, float(np.linalg.norm(TRUTH - ANCHOR)), 0.05, ANCHOR, 0.0, 0.0))
    assert uwb.free_track(2) and fs.counters["uwb_untied"] == 1
    np.testing.assert_allclose(fs.es.P[np.ix_(keep, keep)], P[np.ix_(keep, keep)], rtol=0,
                               atol=1e-12)  # fmt: skip


def test_the_report_state_keeps_ranges_from_averaging_the_anchor_away():
    """An anchor reporting 1 m of accuracy: the report's error beyond its states is a
    Gauss-Markov state (sigma ``uwb_report_sigma_scale`` times the report's accuracy along
    the line of sight, ``uwb_anchor_decorr_s``), so 60 ranges of a tied track pin the
    along-range position no better than averaging 60 s of that process allows -- not to
    the radio's 5 cm over root 60 -- while without it (scale 0) they would."""
    out = {}
    for scale in (1.0, 0.0):
        cfg = NavConfig(uwb_anchor_mode="white", uwb_report_sigma_scale=scale,
                        pv_accel_psd_m2ps3=1e-12, tropo_q_m2ps=0.0)  # fmt: skip
        fs = filter_state(cfg)
        d = TRUTH - ANCHOR
        rho = float(np.linalg.norm(d))
        u = d / rho
        Q = np.eye(3) - np.outer(u, u)
        fs.es.P[POS, POS] = 0.3**2 * Q + 30.0**2 * np.outer(u, u)  # 30 m along, 0.3 across
        uwb = UwbFusion(fs, _Sats(6))
        path = range_path(fs, uwb)
        for k in range(60):
            path(UwbRange(float(k + 1), rho, 0.05, ANCHOR, 1.0 * math.sqrt(2.0), 1.0))
        assert uwb.tracks[2].mode == "tied"
        out[scale] = float(u @ fs.es.P[POS, POS] @ u)
        if scale:
            i_r = fs.es.index((("anchor", 2), "report"))
            assert fs.es.sigma[i_r - fs.es.n_core] == pytest.approx(1.0, rel=1e-6)
    tau = NavConfig().uwb_anchor_decorr_s
    a = math.exp(-1.0 / tau)
    gm_floor = (1 + a) / (1 - a) / 60.0  # the variance of a 60-sample mean of a unit GM
    assert out[1.0] > 0.5 * gm_floor
    assert out[0.0] < 0.3 * out[1.0]


def test_a_refused_range_changes_nothing():
    """A range without a value or an anchor is counted and leaves the filter as it was:
    not even the motion moves to its time."""
    fs = filter_state(NavConfig(uwb_anchor_mode="off"))
    path = range_path(fs, UwbFusion(fs))
    u = next(ranges(1))
    P, t = fs.es.P.copy(), fs.motion.t
    for bad in (
        UwbRange(u.t_gps_s, math.nan, 0.05, ANCHOR, 0.0, 0.0),
        UwbRange(u.t_gps_s, u.range_m, 0.05, np.full(3, np.nan), 0.0, 0.0),
        UwbRange(u.t_gps_s, -1.0, 0.05, ANCHOR, 0.0, 0.0),
    ):
        path(bad)
    assert fs.counters["uwb_refused"] == 3 and fs.counters["uwb_used"] == 0
    assert fs.motion.t == t
    np.testing.assert_array_equal(fs.es.P, P)
    path(u)
    assert fs.counters["uwb_used"] == 1 and fs.motion.t == u.t_gps_s


def test_the_carried_motion_row_is_the_finite_difference_jacobian():
    """The row the carry runs on the relative position, ``(u - u') + (u' - p / |p|)``,
    against central differences of the exact identity ``c_u'(d + e) - c_u(p + e) = |d + e|
    - |p + e| - u . dd + (u - u') . (d + e)`` (``p = d - dd``); the nominal is its value at
    ``e = 0``."""
    dd = FRAME.R_enu2ecef @ np.array([6.0, -2.0, 1.5])
    fs, key, p, d_hat, c0, P0, u, u2 = _carried(NavConfig(uwb_anchor_mode="off"), dd)

    def exact(e):
        return np.linalg.norm(d_hat + e) - np.linalg.norm(p + e) - u @ dd + (u - u2) @ (d_hat + e)

    i_c = fs.es.index(key)
    assert fs.es.x[i_c] == pytest.approx(c0 + exact(np.zeros(3)), abs=1e-9)
    h = 1e-3
    w_fd = np.array([(exact(h * e) - exact(-h * e)) / (2 * h) for e in np.eye(3)])
    w = np.zeros(fs.es.n)
    w[POS] = w_fd
    T = np.eye(fs.es.n)
    T[i_c] += w
    want = T @ P0 @ T.T
    # the carry's own variance goes on the curvature's diagonal only (none here: no P_rel)
    np.testing.assert_allclose(fs.es.P, want, rtol=0, atol=1e-7)


def test_the_carry_adds_the_motions_error_times_the_linearisation_points():
    """What the carry's linear row leaves of the exact motion term ``|d + e| - |d + e - dd
    - f|`` -- the error ``e ~ N(0, P_rel)`` of the linearisation point, ``f ~ N(0, S_dd)``
    of the propagated motion -- has the second moment the carry adds to the curvature's
    variance (Monte Carlo, seeded, within 10 %); without the product term ``f^T H e`` (a
    hovering UAV: the motion decimetres, the estimate 10 m off across) it would be a
    fraction of it."""
    R = FRAME.R_enu2ecef
    P_rel = R @ np.diag([10.0**2, 3.0**2, 10.0**2]) @ R.T
    S_dd = R @ np.diag([0.2**2, 0.2**2, 0.4**2]) @ R.T
    dd = R @ np.array([0.3, -0.1, 0.05])
    fs, key, p, d_hat, _, P0, u, u2 = _carried(
        NavConfig(uwb_anchor_mode="off"), dd, P_rel=P_rel, S_dd=S_dd
    )
    i_c = fs.es.index(key)
    g = u2 - p / np.linalg.norm(p)
    w = np.zeros(fs.es.n)
    w[POS] = (u - u2) + g
    T = np.eye(fs.es.n)
    T[i_c] += w
    added = float(fs.es.P[i_c, i_c] - (T @ P0 @ T.T)[i_c, i_c])
    rng = np.random.default_rng(7)
    e = rng.multivariate_normal(np.zeros(3), P_rel, 40000)
    f = rng.multivariate_normal(np.zeros(3), S_dd, 40000)
    exact = np.linalg.norm(d_hat + e, axis=1) - np.linalg.norm(d_hat + e - dd - f, axis=1)
    # the row: the nominal, the gradient on e, and the motion's error along the old sight
    linear = np.linalg.norm(d_hat) - np.linalg.norm(p) + e @ g + f @ (p / np.linalg.norm(p))
    second = float(np.mean((exact - linear) ** 2))
    assert added == pytest.approx(second, rel=0.1)
    # the remainder alone (the motion taken as exact) misses most of it
    exact0 = np.linalg.norm(d_hat + e, axis=1) - np.linalg.norm(d_hat + e - dd, axis=1)
    alone = float(np.mean((exact0 - np.linalg.norm(d_hat) + np.linalg.norm(p) - e @ g) ** 2))
    assert alone < 0.3 * second
