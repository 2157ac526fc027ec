import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from coopnav_mav.core import dop, frames


def _closed_form_los():
    el = np.radians([0, 0, 45, 45, 90])
    az = np.radians([0, 90, 180, 270, 360])
    return frames.enu_from_azel(az, el)


def test_closed_form_reference_values():
    """gnss_lib_py's analytic case (tests/utils/test_dop.py)."""
    r = dop.dops_from_los(_closed_form_los())
    assert r.ok
    assert r.gdop == pytest.approx(np.sqrt(23 / 3), abs=1e-6)
    assert r.pdop == pytest.approx(0.5 * np.sqrt(77 / 3), abs=1e-6)
    assert r.hdop == pytest.approx(np.sqrt(25 / 6 - np.sqrt(2)), abs=1e-6)
    assert r.vdop == pytest.approx(np.sqrt(9 / 4 + np.sqrt(2)), abs=1e-6)
    assert r.tdop == pytest.approx(0.5 * np.sqrt(5), abs=1e-6)
    assert (r.gdop, r.pdop, r.hdop, r.vdop, r.tdop) == pytest.approx(
        (2.768875, 2.533114, 1.659052, 1.914214, 1.118034), abs=1e-6
    )


def test_degenerate_geometry_is_inf_with_reason():
    same = frames.enu_from_azel(np.radians([90] * 5), np.radians([30] * 5))
    r = dop.dops_from_los(same)
    assert not r.ok and np.isinf(r.pdop) and "singular" in r.reason
    r = dop.dops_from_los(_closed_form_los()[:2])
    assert not r.ok and np.isinf(r.gdop) and "too few" in r.reason
    r = dop.dops_from_los(np.zeros((0, 3)))
    assert not r.ok and "no satellites" in r.reason
    bad = _closed_form_los().copy()
    bad[0, 0] = np.nan
    assert not dop.dops_from_los(bad).ok


def test_coplanar_lines_of_sight_are_singular():
    # all satellites on the horizon: no vertical information against the clock
    los = frames.enu_from_azel(np.radians([0, 72, 144, 216, 288]), np.zeros(5))
    # horizon-only LOS make up and clock columns independent... but up column is zero
    r = dop.dops_from_los(los)
    assert not r.ok


def test_one_clock_per_constellation():
    los = frames.enu_from_azel(
        np.radians([0, 60, 120, 180, 240, 300, 30, 200]),
        np.radians([20, 50, 70, 30, 45, 15, 80, 25]),
    )
    G1 = dop.geometry_matrix(los)
    G2 = dop.geometry_matrix(los, ["G01", "G02", "G03", "G04", "G05", "E01", "E02", "E03"])
    assert G1.shape == (8, 4) and G2.shape == (8, 5)
    np.testing.assert_array_equal(G2[:, 3], [1, 1, 1, 1, 1, 0, 0, 0])
    # an extra unknown (inter-system offset) can only cost precision
    assert dop.dops(G2).pdop >= dop.dops(G1).pdop - 1e-12
    with pytest.raises(ValueError):
        dop.geometry_matrix(los, ["G"] * 3)


def _random_geometry(rng, n):
    az = rng.uniform(0, 2 * np.pi, n)
    el = rng.uniform(np.radians(5), np.radians(88), n)
    return dop.geometry_matrix(frames.enu_from_azel(az, el))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(5, 14))
def test_adding_a_row_never_increases_pdop(seed, n):
    rng = np.random.default_rng(seed)
    G = _random_geometry(rng, n)
    base = dop.dops(G)
    if not base.ok:
        return
    u = rng.normal(size=(20, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    aug = dop.augmented_pdop_batch(G, u)
    assert np.all(aug <= base.pdop + 1e-9)
    # and a satellite row too
    G2 = np.vstack((G, _random_geometry(rng, 1)))
    assert dop.dops(G2).pdop <= base.pdop + 1e-9


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(4, 12), st.floats(0.2, 5.0))
def test_batched_closed_form_equals_direct_inverse(seed, n, ratio):
    rng = np.random.default_rng(seed)
    G = _random_geometry(rng, n)
    if dop.normal_inverse(G)[0] is None:
        return
    grid = dop.ground_grid(50.0, 5.0, up_m=-30.0)
    fast = dop.augmented_pdop_grid(G, np.zeros(3), grid, uwb_sigma_ratio=ratio)
    u = dop.uwb_unit_vectors(np.zeros(3), grid)
    rows = dop.uwb_rows(u, G.shape[1], ratio)
    direct = np.array(
        [
            np.sqrt(np.trace(np.linalg.inv(np.vstack((G, r)).T @ np.vstack((G, r)))[:3, :3]))
            for r in rows
        ]
    )
    # The fast path updates (G^T G)^-1, so it inherits that matrix's conditioning: with four
    # nearly coplanar satellites cond(G^T G) reaches ~3e9 (seed 2496854940, n=4) and the
    # two differ by 1.7e-9 relative.  Allow float64 round-off times that condition number.
    rtol = max(1e-9, 1e-16 * np.linalg.cond(G.T @ G))
    np.testing.assert_allclose(fast, direct, rtol=rtol, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(arrays(float, 6, elements=st.floats(0, 2 * np.pi)), st.floats(0, 2 * np.pi))
def test_dops_invariant_under_rotation_about_up(az, rot):
    el = np.radians([10, 25, 40, 55, 70, 85])
    a = dop.dops_from_los(frames.enu_from_azel(az, el))
    b = dop.dops_from_los(frames.enu_from_azel(az + rot, el))
    if not a.ok:
        assert not b.ok
        return
    for k in ("gdop", "pdop", "hdop", "vdop", "tdop"):
        assert getattr(b, k) == pytest.approx(getattr(a, k), rel=1e-7)


def test_singular_gnss_geometry_falls_back_and_uwb_can_rescue_it():
    # three satellites: 4 unknowns, G^T G singular; one range row makes it solvable
    los = frames.enu_from_azel(np.radians([0, 120, 240]), np.radians([40, 40, 40]))
    G = dop.geometry_matrix(los)
    assert dop.normal_inverse(G)[0] is None
    u = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [np.nan, 0.0, 0.0]])
    out = dop.augmented_pdop_batch(G, u)
    assert np.isinf(out[2])
    for i in range(2):
        Ga = np.vstack((G, dop.uwb_rows(u[i], 4)))
        r = dop.dops(Ga)
        if r.ok:
            assert out[i] == pytest.approx(r.pdop, rel=1e-9)
        else:
            assert np.isinf(out[i])
    assert np.isfinite(out[0])  # a vertical range fixes the up/clock ambiguity


def test_candidate_on_top_of_uav_is_inf():
    G = dop.geometry_matrix(_closed_form_los())
    out = dop.augmented_pdop_grid(G, np.zeros(3), np.zeros((1, 3)))
    assert np.isinf(out[0])


def test_ground_grid_shape():
    g = dop.ground_grid(50.0, 1.0, center_en_m=(3.0, -2.0), up_m=-30.0)
    assert g.shape == (2601, 3)
    assert g[:, 0].min() == pytest.approx(-22.0, abs=1e-9) and g[:, 1].max() == pytest.approx(
        23.0, abs=1e-9
    )
    assert np.all(g[:, 2] == -30.0)
