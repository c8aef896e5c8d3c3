"""The frame conventions of docs/contracts.md, checked against pyproj and by round trips."""

import numpy as np
import pytest
from pyproj import Transformer

from lvnav_sim.frames import (
    enu_from_geodetic,
    geodetic_from_enu,
    heading_from_quaternion,
    heading_to_yaw,
    quaternion_from_heading,
    wrap_angle,
    yaw_to_heading,
)

LAT0, LON0 = 37.791427, -122.410018


def test_north_heading_is_yaw_pi_over_2_and_east_is_yaw_0():
    assert heading_to_yaw(0.0) == pytest.approx(np.pi / 2)
    assert heading_to_yaw(np.pi / 2) == pytest.approx(0.0)
    assert yaw_to_heading(np.pi / 2) == pytest.approx(0.0)


def test_heading_survives_the_quaternion_round_trip():
    for heading in np.linspace(-3.1, 3.1, 13):
        q = quaternion_from_heading(heading)
        assert wrap_angle(heading_from_quaternion(*q) - heading) == pytest.approx(0.0, abs=1e-12)


def test_wrap_angle_is_half_open_minus_pi_to_pi():
    assert wrap_angle(np.pi) == -np.pi
    assert wrap_angle(-np.pi) == -np.pi
    assert wrap_angle(3 * np.pi / 2) == pytest.approx(-np.pi / 2)
    assert wrap_angle(-3 * np.pi / 2) == pytest.approx(np.pi / 2)
    assert wrap_angle(np.nextafter(np.pi, 0.0)) == -np.pi  # a + pi rounds to 2 pi


def test_wrap_angle_of_an_array_matches_each_element_and_a_float_stays_a_float():
    a = np.array([-7.0, -np.pi, -1.0, 0.0, 1.0, np.pi, 7.0, 100.0])
    wrapped = wrap_angle(a)
    assert isinstance(wrapped, np.ndarray)
    assert [wrap_angle(float(v)) for v in a] == wrapped.tolist()
    assert type(wrap_angle(1.0)) is float
    assert type(wrap_angle(np.float64(1.0))) is np.float64
    assert np.all((wrapped >= -np.pi) & (wrapped < np.pi))


def test_enu_agrees_with_pyproj_ecef():
    lat = LAT0 + np.array([0.0, 0.01, -0.02, 0.005])
    lon = LON0 + np.array([0.0, 0.01, 0.03, -0.04])
    h = np.array([0.0, 10.0, -5.0, 100.0])
    enu = enu_from_geodetic(lat, lon, h, LAT0, LON0)
    to_ecef = Transformer.from_crs('EPSG:4979', 'EPSG:4978', always_xy=True)
    x, y, z = to_ecef.transform(lon, lat, h)
    x0, y0, z0 = to_ecef.transform(LON0, LAT0, 0.0)
    d = np.stack([x - x0, y - y0, z - z0], axis=-1)
    la, lo = np.radians(LAT0), np.radians(LON0)
    east = np.array([-np.sin(lo), np.cos(lo), 0.0])
    north = np.array([-np.sin(la) * np.cos(lo), -np.sin(la) * np.sin(lo), np.cos(la)])
    np.testing.assert_allclose(enu[:, 0], d @ east, atol=1e-6)
    np.testing.assert_allclose(enu[:, 1], d @ north, atol=1e-6)


def test_one_thousandth_degree_north_is_about_111_m():
    enu = enu_from_geodetic(LAT0 + 1e-3, LON0, 0.0, LAT0, LON0)
    assert enu[1] == pytest.approx(111.0, abs=0.3)
    assert abs(enu[0]) < 1e-6


def test_geodetic_from_enu_inverts_enu_from_geodetic():
    rng = np.random.default_rng(1)
    e, n, u = rng.uniform(-5000, 5000, 50), rng.uniform(-5000, 5000, 50), rng.uniform(-50, 50, 50)
    lat, lon, h = geodetic_from_enu(e, n, u, LAT0, LON0, 12.0)
    back = enu_from_geodetic(lat, lon, h, LAT0, LON0, 12.0)
    np.testing.assert_allclose(back, np.stack([e, n, u], axis=-1), atol=1e-6)
