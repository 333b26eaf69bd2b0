"""utsim.geo: the world frame's tangent plane against WGS-84, checked on known points and against pymap3d."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from utsim import geo
from utsim.geo import GeoOrigin

ORIGIN = GeoOrigin()
WGS84 = pymap3d.Ellipsoid.from_name("wgs84")
ORACLE = settings(max_examples=200, deadline=2000, derandomize=True)


@pytest.mark.parametrize("lat, lon, alt, ecef", [
    (0.0, 0.0, 0.0, (6378137.0, 0.0, 0.0)),
    (90.0, 0.0, 0.0, (0.0, 0.0, 6356752.314245)),
    (0.0, 90.0, 100.0, (0.0, 6378237.0, 0.0)),
])
def test_geodetic_to_ecef_known_points(lat: float, lon: float, alt: float, ecef: tuple[float, ...]) -> None:
    assert geo.geodetic_to_ecef(np.float64(lat), np.float64(lon), np.float64(alt)) == pytest.approx(ecef, abs=1e-3)


def test_round_trip_is_sub_millimetre_over_large_offsets() -> None:
    rng = np.random.default_rng(1)
    enu = rng.uniform(-50_000, 50_000, size=(1000, 3))
    enu[:, 2] = rng.uniform(-100, 5000, size=1000)
    lat, lon, alt = geo.enu_to_geodetic(ORIGIN, enu)
    assert np.abs(geo.geodetic_to_enu(ORIGIN, lat, lon, alt) - enu).max() < 1e-3


def test_local_offsets_match_the_flat_earth_near_the_origin() -> None:
    lat, lon, alt = geo.enu_to_geodetic(ORIGIN, np.array([[100.0, 0.0, 0.0], [0.0, 100.0, 10.0]]))
    assert lat[0] == pytest.approx(ORIGIN.lat_deg, abs=1e-7)  # the tangent plane curves away by ~1 mm
    assert (lon[0] - ORIGIN.lon_deg) * np.radians(1) * 6378137.0 * np.cos(np.radians(ORIGIN.lat_deg)) \
        == pytest.approx(100.0, rel=5e-3)
    assert (lat[1] - ORIGIN.lat_deg) * 111_195 == pytest.approx(100.0, rel=5e-3)
    assert alt[1] == pytest.approx(ORIGIN.alt_m + 10.0, abs=1e-3)


def test_enu_ned_swap() -> None:
    assert geo.enu_to_ned(np.array([1.0, 2.0, 3.0])) == pytest.approx((2.0, 1.0, -3.0))
    assert geo.ned_to_enu(geo.enu_to_ned(np.array([[1.0, 2.0, 3.0]]))) .tolist() == [[1.0, 2.0, 3.0]]


def test_one_point_keeps_its_shape_gives_what_the_arrays_give_and_goes_back() -> None:
    rng = np.random.default_rng(2)
    enu = rng.uniform(-50_000, 50_000, size=(200, 3))
    enu[:, 2] = rng.uniform(-100, 5000, size=200)
    enu[0] = 0.0
    lat, lon, alt = geo.enu_to_geodetic(ORIGIN, enu)
    for i in range(len(enu)):
        one = geo.enu_to_geodetic(ORIGIN, enu[i])
        assert [float(one[0]), float(one[1])] == pytest.approx([lat[i], lon[i]], abs=1e-10)  # ~10 micrometres
        assert float(one[2]) == pytest.approx(alt[i], abs=1e-6)
        back = geo.geodetic_to_enu(ORIGIN, one[0], one[1], one[2])
        assert back.shape == (3,)
        assert np.abs(back - enu[i]).max() < 1e-3
    assert np.abs(geo.geodetic_to_enu(ORIGIN, lat, lon, alt) - enu).max() < 1e-3
    pole = geo.enu_to_geodetic(GeoOrigin(lat_deg=90.0, lon_deg=0.0, alt_m=0.0), np.array([0.0, 0.0, 10.0]))
    assert float(pole[0]) == pytest.approx(90.0) and float(pole[2]) == pytest.approx(10.0, abs=1e-6)


# --- pymap3d as an independent oracle: 1e-9 degrees (0.1 mm) and 1e-6 m, within 100 km --------------

ORIGINS = st.just(ORIGIN) | st.builds(GeoOrigin, st.floats(-80.0, 80.0), st.floats(-180.0, 180.0),
                                      st.floats(-100.0, 3000.0))


@st.composite
def offsets(draw: st.DrawFn) -> tuple[float, float, float]:
    """East, north (metres, up to 100 km from the origin) and a height of -100 to 10,000 m."""
    range_m, bearing = draw(st.floats(0.0, 100_000.0)), draw(st.floats(0.0, 2 * math.pi))
    return range_m * math.cos(bearing), range_m * math.sin(bearing), draw(st.floats(-100.0, 10_000.0))


def _agree_geodetic(ours: tuple[geo.Values, geo.Values, geo.Values],
                    theirs: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    lat, lon, alt = (np.asarray(v, float) for v in ours)
    assert np.abs(lat - theirs[0]).max() <= 1e-9
    assert np.abs((lon - theirs[1] + 180.0) % 360.0 - 180.0).max() <= 1e-9  # one meridian, either side of 180
    assert np.abs(alt - theirs[2]).max() <= 1e-6


@ORACLE
@given(ORIGINS, st.lists(offsets(), min_size=1, max_size=10))
def test_enu_to_geodetic_is_pymap3ds_for_arrays_and_one_point(origin: GeoOrigin,
                                                              points: list[tuple[float, float, float]]) -> None:
    enu = np.array(points)
    theirs = pymap3d.enu2geodetic(enu[:, 0], enu[:, 1], enu[:, 2], origin.lat_deg, origin.lon_deg, origin.alt_m,
                                  ell=WGS84, deg=True)
    _agree_geodetic(geo.enu_to_geodetic(origin, enu), theirs)  # (N, 3)
    for i in range(len(enu)):
        _agree_geodetic(geo.enu_to_geodetic(origin, enu[i]), tuple(v[i] for v in theirs))  # (3,)


@ORACLE
@given(ORIGINS, st.lists(offsets(), min_size=1, max_size=10))
def test_geodetic_to_enu_is_pymap3ds_for_arrays_and_one_point(origin: GeoOrigin,
                                                              points: list[tuple[float, float, float]]) -> None:
    east, north, alt = np.array(points).T  # the points' latitude and longitude, at altitude `alt` above the ellipsoid
    lat, lon, _ = pymap3d.enu2geodetic(east, north, 0.0, origin.lat_deg, origin.lon_deg, origin.alt_m,
                                       ell=WGS84, deg=True)
    theirs = np.column_stack(pymap3d.geodetic2enu(lat, lon, alt, origin.lat_deg, origin.lon_deg, origin.alt_m,
                                                  ell=WGS84, deg=True))
    ours = geo.geodetic_to_enu(origin, lat, lon, alt)
    assert ours.shape == theirs.shape and np.abs(ours - theirs).max() <= 1e-6  # (N,) each: (N, 3)
    for i in range(len(lat)):
        one = geo.geodetic_to_enu(origin, float(lat[i]), float(lon[i]), float(alt[i]))
        assert one.shape == (3,) and np.abs(one - theirs[i]).max() <= 1e-6
