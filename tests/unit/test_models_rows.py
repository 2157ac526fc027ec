"""Each model's rows of H, as the filter uses them, against a numerical derivative of its
prediction with respect to the *whole* error state (position, clock, troposphere and every
keyed state of the ``ErrorState`` layout: multipath, orbit, ambiguity, phase multipath,
anchor, curvature).  Error state = truth minus estimate, so a perturbation ``delta`` moves
the position to ``r + delta[POS]`` and every other nominal to ``x + delta``."""

import math

import numpy as np
import pytest

from coopnav_mav.core import frames
from coopnav_mav.core.ekf import ErrorState
from coopnav_mav.core.models import carrier, pseudorange, uwb_range
from coopnav_mav.core.orbits import NominalConstellation, transmit_states
from coopnav_mav.core.process import N_CORE, POS
from coopnav_mav.core.sensor_specs import multipath_scale

RX = frames.lla2ecef(math.radians(39.63), math.radians(-79.95), 330.0)
T = 2200 * 604800.0 + 302400.0
STEP_POS_M = 0.5
STEP_STATE = 0.01


@pytest.fixture(scope="module")
def sky():
    src = NominalConstellation(("G",))
    st0 = src.states(T)
    _, el, _ = frames.azel(st0.pos_ecef_m, RX)
    ids = tuple(s for s, e in zip(st0.sat_ids, el, strict=True) if e > math.radians(10))
    st, _ = transmit_states(src, RX, T, ids)
    return ids, st.pos_ecef_m, np.linspace(-30.0, 30.0, len(ids))


def layout(ids, drop=()):
    """An error state with every keyed state the filter carries (some absent: ``drop``)."""
    es = ErrorState(np.eye(N_CORE), np.r_[np.zeros(15), 1234.5, 0.2, 0.05])
    keys = [(s, k) for s in ids for k in ("mp", "orb", "amb", "pmp") if (s, k) not in drop]
    keys += [(("anchor", 2), k) for k in ("e0", "e1", "e2")] + [(("anchor", 2), "curv")]
    rng = np.random.default_rng(3)
    es.add(keys, rng.normal(0, 2, len(keys)), np.ones(len(keys)), np.inf, np.zeros(len(keys)))
    return es


def fd_rows(predict, n: int, step_pos_m: float = STEP_POS_M) -> np.ndarray:
    """Central differences of ``predict(delta)`` over every error-state column."""
    cols = []
    for j in range(n):
        h = step_pos_m if j in range(POS.start, POS.stop) else STEP_STATE
        e = np.zeros(n)
        e[j] = h
        cols.append((np.atleast_1d(predict(e)) - np.atleast_1d(predict(-e))) / (2 * h))
    return np.column_stack(cols)


@pytest.mark.parametrize("model", [pseudorange, carrier])
def test_gnss_rows_are_the_derivative_of_the_prediction(sky, model):
    ids, sat_pos, satclk = sky
    es = layout(ids, drop={(ids[0], "mp"), (ids[1], "orb"), (ids[2], "pmp")})
    k = multipath_scale("cos-el", pseudorange.geometry(sat_pos, RX).el_rad)

    def predict(delta):
        return model.predict_state(sat_pos, satclk, ids, RX + delta[POS], es.x + delta, es, k)

    num = fd_rows(predict, es.n)
    H, cols = model.rows(pseudorange.geometry(sat_pos, RX), ids, es, k)
    # tau(r) and m(el(r)) left out of the analytic partials: < 1e-5 of them
    np.testing.assert_allclose(H, num, rtol=0, atol=2e-5)
    # the declared non-zero columns cover every non-zero entry
    outside = np.setdiff1d(np.arange(es.n), cols)
    assert not np.any(H[:, outside])
    # and an absent state gets no column: the satellite's other rows still see theirs
    assert es.index((ids[0], "mp")) is None and H[0, es.index((ids[0], "orb"))] == 1.0


def test_uwb_row_is_the_derivative_of_the_prediction_at_the_estimate(sky):
    ids, _, _ = sky
    es = layout(ids)
    frame = frames.LocalFrame(math.radians(39.63), math.radians(-79.95), 330.0)
    anchor = frame.enu2ecef([80.0, -20.0, 0.5])
    uav = frame.enu2ecef([3.0, 4.0, 30.0])
    cols = es.indices((("anchor", 2), k) for k in ("e0", "e1", "e2"))
    M = -frame.R_enu2ecef
    i_c = es.index((("anchor", 2), "curv"))

    def predict(delta):
        return uwb_range.predict_state(uav + delta[POS], anchor, es.x + delta, cols, M, i_c, 0.061)

    num = fd_rows(predict, es.n, step_pos_m=0.01)  # 80 m away: a small step
    d = uwb_range.relative_ecef(uav, anchor, M, es.x[cols])
    h = uwb_range.rows(d / np.linalg.norm(d), es.n, cols, M, i_c)
    # the row is linear in (d, c): exact at the estimate's line of sight
    np.testing.assert_allclose(h, num[0], rtol=0, atol=1e-6)
    assert np.linalg.norm(h[POS]) == pytest.approx(1.0) and h[i_c] == 1.0
