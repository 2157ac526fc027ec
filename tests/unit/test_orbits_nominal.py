"""Nominal constellations, the OrbitSource contract, light time and Sagnac."""

from __future__ import annotations

import numpy as np
import pymap3d
import pytest

from coopnav_mav.core.orbits import (
    C_MPS,
    OMEGA_E_WGS84_RPS,
    NominalConstellation,
    OrbitSource,
    geometric_range_m,
    nominal_for,
    sagnac_rotate,
    transmit_states,
)

T0 = 2200 * 604800.0 + 300000.0  # 2022-03-11, arbitrary


def _inclination_deg(pos, vel):
    v_inertial = vel + np.cross([0.0, 0.0, OMEGA_E_WGS84_RPS], pos)
    h = np.cross(pos, v_inertial)
    return np.degrees(np.arccos(h[:, 2] / np.linalg.norm(h, axis=1)))


@pytest.mark.parametrize(
    ("system", "radius_m", "incl_deg"),
    [("G", 26_559_700.0, 55.0), ("E", 29_600_318.0, 56.0), ("R", 25_508_000.0, 64.8),
     ("C", 27_906_100.0, 55.0)],
)  # fmt: skip
def test_radius_inclination_count(system, radius_m, incl_deg):
    src = NominalConstellation((system,))
    assert isinstance(src, OrbitSource)
    assert len(src.sat_ids) == 24 and all(s[0] == system for s in src.sat_ids)
    assert src.coverage() == (-np.inf, np.inf)
    st = src.states(T0)
    assert st.valid.all() and st.sat_ids == src.sat_ids
    np.testing.assert_allclose(np.linalg.norm(st.pos_ecef_m, axis=1), radius_m, rtol=0, atol=1e-6)
    np.testing.assert_allclose(_inclination_deg(st.pos_ecef_m, st.vel_ecef_mps), incl_deg,
                               atol=1e-9)  # fmt: skip
    np.testing.assert_array_equal(st.clk_bias_s, 0.0)


def test_velocity_is_derivative_of_position():
    src = nominal_for("gnss")
    assert len(src.sat_ids) == 96
    h = 0.5
    d = (src.states(T0 + h).pos_ecef_m - src.states(T0 - h).pos_ecef_m) / (2 * h)
    np.testing.assert_allclose(src.states(T0).vel_ecef_mps, d, rtol=0, atol=2e-3)


def test_gps_slot_table_epoch_geometry():
    # At the SPS PS table epoch, slot A3 (u = 11.676 deg, RAAN 272.847 deg) is just past its
    # ascending node, whose Earth-fixed longitude is RAAN - GHA(18h36m14.4s) = -6.21 deg.
    from coopnav_mav.core.orbits.nominal import GPS_TABLE_EPOCH_GPS_S

    st = NominalConstellation().states(GPS_TABLE_EPOCH_GPS_S, ["G03"])
    lat, lon, _ = pymap3d.ecef2geodetic(*st.pos_ecef_m[0])
    u = np.radians(11.676)
    lat_gc = np.degrees(np.arcsin(np.sin(u) * np.sin(np.radians(55.0))))
    assert abs(np.degrees(np.arctan2(st.pos_ecef_m[0, 2], np.hypot(*st.pos_ecef_m[0, :2])))
               - lat_gc) < 1e-9  # fmt: skip
    lon_node = 272.847 - (18 + 36 / 60 + 14.4 / 3600) * 15
    lon_expect = lon_node + np.degrees(np.arctan2(np.cos(np.radians(55.0)) * np.sin(u), np.cos(u)))
    assert abs(((lon - lon_expect) + 180) % 360 - 180) < 1e-6


def test_visible_gps_count_from_random_places():
    rng = np.random.default_rng(20240501)
    src = NominalConstellation(("G",))
    counts = []
    for _ in range(300):
        lat = np.degrees(np.arcsin(rng.uniform(-1, 1)))
        lon = rng.uniform(-180, 180)
        st = src.states(T0 + rng.uniform(0, 30 * 86400))
        _, el, _ = pymap3d.ecef2aer(*st.pos_ecef_m.T, lat, lon, 0.0)
        counts.append(int(np.sum(el > 5.0)))
    counts = np.array(counts)
    assert counts.min() >= 4  # the 24-slot design guarantees 4 everywhere
    assert np.mean((counts >= 6) & (counts <= 12)) > 0.9


def test_subset_order_and_unknown_ids():
    src = nominal_for("G,E")
    st = src.states(T0, ["E03", "G99", "G01"])
    assert st.sat_ids == ("E03", "G99", "G01")
    assert st.valid.tolist() == [True, False, True]
    assert np.isnan(st.pos_ecef_m[1]).all() and np.isnan(st.clk_bias_s[1])
    full = src.states(T0)
    np.testing.assert_array_equal(st.pos_ecef_m[2], full.pos_ecef_m[full.sat_ids.index("G01")])
    with pytest.raises(TypeError):
        src.states(T0, "G01")


def test_nominal_for_names():
    assert nominal_for("gps").sat_ids == NominalConstellation().sat_ids
    assert set(s[0] for s in nominal_for("GR").sat_ids) == {"G", "R"}
    assert len(nominal_for(["galileo", "beidou"]).sat_ids) == 48
    assert not any(s in nominal_for("beidou").sat_ids for s in ("C01", "C05", "C59"))
    with pytest.raises(ValueError, match="unknown constellation"):
        nominal_for("qzss")


def test_sagnac_rotation():
    p = np.array([[26_000_000.0, 0.0, 0.0], [0.0, 20_000_000.0, 10_000_000.0]])
    tau = np.array([0.07, 0.08])
    q = sagnac_rotate(p, tau)
    np.testing.assert_allclose(
        np.linalg.norm(q, axis=1), np.linalg.norm(p, axis=1), rtol=0, atol=1e-8
    )
    # a point on the x axis appears at negative y: the Earth turned east under it
    assert q[0, 1] < 0 and abs(q[0, 1] + 26e6 * OMEGA_E_WGS84_RPS * 0.07) < 1e-3
    np.testing.assert_allclose(sagnac_rotate(p[0], 0.07), q[0], rtol=0, atol=1e-8)


def test_light_time_equation_and_sagnac_magnitude():
    src = nominal_for("gnss")
    lat, lon, h = 37.4, -122.1, 30.0
    rx = np.array(pymap3d.geodetic2ecef(lat, lon, h))
    st, tau = transmit_states(src, rx, T0)
    assert st.t_gps_s == T0 and st.valid.all()
    # each row is the satellite at its own transmit time
    for i in (0, 40, 95):
        one = src.states(T0 - tau[i], [st.sat_ids[i]])
        np.testing.assert_allclose(st.pos_ecef_m[i], one.pos_ecef_m[0], rtol=0, atol=1e-6)
    rho = np.linalg.norm(sagnac_rotate(st.pos_ecef_m, tau) - rx, axis=1)
    assert np.max(np.abs(rho - C_MPS * tau)) < 1e-3
    np.testing.assert_allclose(geometric_range_m(st.pos_ecef_m, rx), rho, rtol=0, atol=1e-3)
    np.testing.assert_allclose(geometric_range_m(st.pos_ecef_m, rx, tau), rho, rtol=0, atol=1e-8)
    # Sagnac term: (omega/c) (x_s y_r - y_s x_r), tens of metres at most
    sagnac = rho - np.linalg.norm(st.pos_ecef_m - rx, axis=1)
    expect = OMEGA_E_WGS84_RPS / C_MPS * (st.pos_ecef_m[:, 0] * rx[1] - st.pos_ecef_m[:, 1] * rx[0])
    np.testing.assert_allclose(sagnac, expect, rtol=0, atol=1e-3)
    assert 1.0 < np.max(np.abs(sagnac)) < 60.0
    # receiver clock: the reception instant moves, the geometry follows
    st2, tau2 = transmit_states(src, rx, T0 + 1e-3, rx_clock_s=1e-3)
    assert st2.t_gps_s == pytest.approx(T0, abs=1e-9)
    np.testing.assert_allclose(tau2, tau, rtol=0, atol=1e-12)


class _Foreign:
    """An OrbitSource without states_at: exercises the extrapolating fallback."""

    def __init__(self):
        self._src = NominalConstellation()
        self.sat_ids = self._src.sat_ids

    def states(self, t_gps_s, sat_ids=None):
        return self._src.states(t_gps_s, sat_ids)

    def coverage(self):
        return (-np.inf, np.inf)


def test_transmit_states_generic_source():
    rx = np.array(pymap3d.geodetic2ecef(-35.36, 149.16, 600.0))
    a, tau_a = transmit_states(NominalConstellation(), rx, T0)
    b, tau_b = transmit_states(_Foreign(), rx, T0, sat_ids=("G01", "G07", "X01"))
    assert b.valid.tolist() == [True, True, False] and np.isnan(tau_b[2])
    np.testing.assert_allclose(tau_b[:2], tau_a[[0, 6]], rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.pos_ecef_m[:2], a.pos_ecef_m[[0, 6]], rtol=0, atol=1e-3)
