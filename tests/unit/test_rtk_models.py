"""The double-difference rows against numerical derivatives of their predictions, on a state
laid out as the navigator's (18 core states, the rover at ``POS``, a moving base's position
error as anchor states ``e0..e2``, single-difference ambiguities), some states absent."""

import math

import numpy as np
import pytest

from coopnav_mav.core import frames
from coopnav_mav.core.ekf import ErrorState
from coopnav_mav.core.orbits import NominalConstellation, transmit_states
from coopnav_mav.core.process import N_CORE, POS
from coopnav_mav.core.rtk import dd, dd_carrier, dd_pseudorange
from coopnav_mav.core.rtk.observables import FREQS, WAVELENGTH_M

FRAME = frames.LocalFrame(math.radians(39.63), math.radians(-79.95), 330.0)
ROVER = FRAME.enu2ecef([250.0, -400.0, 60.0])
BASE = FRAME.enu2ecef([0.0, 0.0, 0.0])
T = 2200 * 604800.0 + 302400.0
STEP_POS_M = 0.5
STEP_STATE = 0.01
ANCHOR = [(("anchor", 2), k) for k in ("e0", "e1", "e2")]


@pytest.fixture(scope="module")
def sky():
    src = NominalConstellation(("G", "E"))
    st0 = src.states(T)
    _, el, _ = frames.azel(st0.pos_ecef_m, BASE)
    ids = tuple(s for s, e in zip(st0.sat_ids, el, strict=True) if e > math.radians(10))
    st_r, _ = transmit_states(src, ROVER, T, ids)
    st_b, _ = transmit_states(src, BASE, T + 0.004, ids)  # the base's epoch 4 ms later
    clk = np.linspace(-3e4, 3e4, len(ids))
    valid = np.ones((len(ids), 2), dtype=bool)
    valid[1, 1] = False  # one satellite without L2
    _, el_r, _ = frames.azel(st_r.pos_ecef_m, ROVER)
    lay = dd.layout(ids, FREQS, valid, el_r)
    return ids, st_r.pos_ecef_m, st_b.pos_ecef_m, clk, clk + 1e-3, lay


def layout_state(lay, drop=()):
    es = ErrorState(np.eye(N_CORE), np.zeros(N_CORE))
    keys = [k for k in dd_carrier.amb_keys(lay) if k not in drop] + ANCHOR
    rng = np.random.default_rng(7)
    es.add(keys, rng.normal(0, 20, len(keys)), np.ones(len(keys)), np.inf, np.zeros(len(keys)))
    return es


def fd_rows(predict, n: int) -> np.ndarray:
    cols = []
    for j in range(n):
        h = STEP_POS_M if j in range(POS.start, POS.stop) else STEP_STATE
        e = np.zeros(n)
        e[j] = h
        cols.append((predict(e) - predict(-e)) / (2 * h))
    return np.column_stack(cols)


def test_code_rows_are_the_derivative_of_the_prediction(sky):
    ids, sp_r, sp_b, clk_r, clk_b, lay = sky
    es = layout_state(lay)
    cols_a = es.indices(ANCHOR)
    M = -FRAME.R_enu2ecef  # true base = reported - M x_a: x_a its ENU error

    def predict(delta):
        x = es.x + delta
        return dd_pseudorange.predict_state(
            sp_r, sp_b, clk_r, clk_b, lay, ROVER + delta[POS], BASE, x, cols_a, M
        )

    x0 = es.x
    pg = dd_pseudorange.geometry(sp_r, sp_b, ROVER, dd_pseudorange.true_base(BASE, x0, cols_a, M))
    H, cols = dd_pseudorange.rows(pg, lay, es, np.arange(POS.start, POS.stop), cols_a, M)
    np.testing.assert_allclose(H, fd_rows(predict, es.n), rtol=0, atol=2e-5)
    assert not np.any(H[:, np.setdiff1d(np.arange(es.n), cols)])
    # moving the base's true point by d changes the DDs as moving the rover by -d (a short
    # baseline: nearly the same lines of sight); here that point is BASE - M x_a
    np.testing.assert_allclose(H[:, POS], H[:, cols_a] @ np.linalg.inv(M), rtol=0, atol=2e-4)


def test_phase_rows_are_the_derivative_of_the_prediction(sky):
    ids, sp_r, sp_b, clk_r, clk_b, lay = sky
    keys = dd_carrier.amb_keys(lay)
    es = layout_state(lay, drop={keys[2]})  # one ambiguity without a state
    cols_a = es.indices(ANCHOR)
    M = -FRAME.R_enu2ecef
    lam = np.array([WAVELENGTH_M[lay.freqs[f]] for f in lay.freq])

    def predict(delta):
        x = es.x + delta
        return dd_carrier.predict_state(
            sp_r, sp_b, clk_r, clk_b, lay, lam, ROVER + delta[POS], BASE, x, es, cols_a, M
        )

    pg = dd_pseudorange.geometry(sp_r, sp_b, ROVER, dd_pseudorange.true_base(BASE, es.x, cols_a, M))
    H, cols = dd_carrier.rows(pg, lay, es, lam, np.arange(POS.start, POS.stop), cols_a, M)
    np.testing.assert_allclose(H, fd_rows(predict, es.n), rtol=0, atol=2e-5)
    assert not np.any(H[:, np.setdiff1d(np.arange(es.n), cols)])
    # each row has +lambda on its signal's ambiguity and -lambda on its reference's
    i = es.index(keys[lay.other[0]])
    assert H[0, i] == pytest.approx(lam[lay.other[0]])
    assert es.index(keys[2]) is None


def test_per_signal_states_and_a_white_report_error_are_the_derivative_too(sky):
    """As the navigator's differential fusion composes them: the UAV's and the UGV's code
    multipath (one signed elevation factor each), the single-differenced phase multipath,
    and the report's white part ``w`` as three more anchor columns (``M = [M_a, I]``)."""
    ids, sp_r, sp_b, clk_r, clk_b, lay = sky
    code_lay = dd.layout(
        ids, FREQS[:1], np.ones((len(ids), 1), bool), np.linspace(1, 0.2, len(ids))
    )
    W = [(("differential", f"w{i}")) for i in range(3)]
    mp = [(s, "mp") for s in ids]
    ugv_mp = [(s, "ugv_mp") for s in ids[1:]]  # the first satellite without one
    pmp = lay.signal_keys("sdpmp")
    es = layout_state(lay)
    rng = np.random.default_rng(3)
    extra = mp + ugv_mp + pmp + W
    es.add(extra, rng.normal(0, 2, len(extra)), np.ones(len(extra)), np.inf, np.zeros(len(extra)))
    cols_a = np.concatenate((es.indices(ANCHOR), es.indices(W)))
    M = np.hstack((-FRAME.R_enu2ecef, np.eye(3)))
    k_r, k_b = np.cos(np.linspace(0.2, 1.2, len(ids))), np.cos(np.linspace(0.25, 1.1, len(ids)))
    code_terms = [(mp, k_r[code_lay.sat]), ([(s, "ugv_mp") for s in ids], -k_b[code_lay.sat])]
    lam = np.array([WAVELENGTH_M[lay.freqs[f]] for f in lay.freq])
    phase_terms = [(pmp, k_r[lay.sat] * lam / WAVELENGTH_M["L1"])]
    pos = np.arange(POS.start, POS.stop)

    def code(delta):
        x = es.x + delta
        return dd_pseudorange.predict_state(sp_r, sp_b, clk_r, clk_b, code_lay, ROVER + delta[POS],
                                            BASE, x, cols_a, M, es, code_terms)  # fmt: skip

    def phase(delta):
        x = es.x + delta
        return dd_carrier.predict_state(sp_r, sp_b, clk_r, clk_b, lay, lam, ROVER + delta[POS],
                                        BASE, x, es, cols_a, M, phase_terms)  # fmt: skip

    pg = dd_pseudorange.geometry(sp_r, sp_b, ROVER, dd_pseudorange.true_base(BASE, es.x, cols_a, M))
    H, cols = dd_pseudorange.rows(pg, code_lay, es, pos, cols_a, M, code_terms)
    np.testing.assert_allclose(H, fd_rows(code, es.n), rtol=0, atol=2e-5)
    assert not np.any(H[:, np.setdiff1d(np.arange(es.n), cols)])
    assert (ids[0], "ugv_mp") not in es  # an absent state reads 0 and has no column
    H, cols = dd_carrier.rows(pg, lay, es, lam, pos, cols_a, M, phase_terms)
    np.testing.assert_allclose(H, fd_rows(phase, es.n), rtol=0, atol=2e-5)
    assert not np.any(H[:, np.setdiff1d(np.arange(es.n), cols)])
    # the report's white error w: the true base is the report less w, so w moves the
    # relative vector one for one, as the rover's position does
    np.testing.assert_allclose(H[:, es.indices(W)], H[:, POS], rtol=0, atol=2e-4)


def test_a_zero_baseline_has_zero_double_differences(sky):
    """Both receivers at one point and one instant: every DD is zero (whatever the clocks,
    the troposphere and the satellites' clocks), the ambiguities' D lambda N aside."""
    ids, sp_r, _, clk_r, _, lay = sky
    pg = dd_pseudorange.geometry(sp_r, sp_r, ROVER, ROVER)
    np.testing.assert_allclose(dd_pseudorange.predict(pg, lay, clk_r, clk_r), 0.0, atol=1e-6)
    lam = np.full(lay.n_signals, 0.19)
    n = np.arange(lay.n_signals, dtype=float)
    np.testing.assert_allclose(
        dd_carrier.predict(pg, lay, clk_r, clk_r, lam, n), lay.D @ (lam * n), atol=1e-6
    )


def test_noise_is_the_dd_covariance_of_both_receivers(sky):
    ids, sp_r, sp_b, _, _, lay = sky
    pg = dd_pseudorange.geometry(sp_r, sp_b, ROVER, BASE)
    R = dd_carrier.noise(lay, pg.rover.el_rad, pg.base.el_rad)
    assert R.shape == (lay.n_rows, lay.n_rows)
    np.testing.assert_array_equal(R, R.T)
    assert np.all(np.linalg.eigvalsh(R) > 0)
    # a DD row's variance: its two signals' single differences, two receivers each
    v = dd.sd_variance(lay, pg.rover.el_rad, pg.base.el_rad, 0.003, 0.003)
    k = 0
    assert R[k, k] == pytest.approx(v[lay.other[k]] + v[lay.ref[k]])
    Rc = dd_pseudorange.noise(lay, pg.rover.el_rad, pg.base.el_rad)
    np.testing.assert_allclose(Rc, R * 1e4)  # code 0.3 m, phase 3 mm: RTKLIB's ratio 100
