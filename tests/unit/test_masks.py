import numpy as np
import pytest

from coopnav_mav.core import masks


def test_open_sky_is_an_elevation_mask():
    m = masks.preset("open-sky")
    az = np.radians([0, 90, 180, 270])
    assert not m.visible(az, np.radians([9.9] * 4)).any()
    assert m.visible(az, np.radians([10.1] * 4)).all()


def test_building_blocks_half_the_sky_below_50():
    m = masks.preset("building", wall_az_rad=np.radians(90.0))  # wall to the east
    # wall side: 0..180 deg azimuth (centred on east)
    assert not m.visible(np.radians([5, 90, 175]), np.radians([49.0] * 3)).any()
    assert m.visible(np.radians([5, 90, 175]), np.radians([50.5] * 3)).all()
    # open side: down to the normal 10 deg mask
    assert m.visible(np.radians([185, 270, 355]), np.radians([11.0] * 3)).all()
    assert not m.visible(np.radians([270]), np.radians([9.0])).any()
    frac = np.mean(m.el_min_rad > np.radians(49))
    assert frac == pytest.approx(0.5, abs=1e-3)


def test_building_sector_wraps_through_north():
    m = masks.building_mask(wall_az_rad=0.0)
    assert not m.visible(np.radians([350, 10]), np.radians([40, 40])).any()
    assert m.visible(np.radians([100, 260]), np.radians([40, 40])).all()


def test_canyon_profile_matches_wall_geometry():
    m = masks.canyon_mask(
        street_heading_rad=0.0,
        dist_right_m=20,
        dist_left_m=10,
        height_right_m=50,
        height_left_m=30,
        rx_height_m=30,
        el_min_rad=np.radians(5),
    )
    # across the street to the east (right of a north-going street): atan(20/20) = 45 deg
    assert float(m.min_elevation(np.radians(90.0))) == pytest.approx(np.radians(45.0), abs=1e-3)
    # at 30 deg off the axis the wall is 20/sin(30) = 40 m away: atan(20/40)
    assert float(m.min_elevation(np.radians(30.0))) == pytest.approx(np.arctan(0.5), abs=2e-3)
    # the left wall is no higher than the receiver: only the elevation mask remains
    assert float(m.min_elevation(np.radians(270.0))) == pytest.approx(np.radians(5.0))
    # along the street: open
    assert float(m.min_elevation(np.radians(0.05))) == pytest.approx(np.radians(5.0))


def test_combine_and_sectors():
    a = masks.sector_mask([(np.radians(10), np.radians(20), np.radians(60))], np.radians(5))
    b = masks.elevation_mask(np.radians(15))
    c = a.combine(b)
    assert float(c.min_elevation(np.radians(15))) == pytest.approx(np.radians(60))
    assert float(c.min_elevation(np.radians(100))) == pytest.approx(np.radians(15))
    az, el = c.profile_deg(10.0)
    assert len(az) == 36 and el.max() == pytest.approx(60.0)


def test_unknown_preset():
    with pytest.raises(ValueError, match="unknown mask preset"):
        masks.preset("forest")
