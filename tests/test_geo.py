"""utsim.geo: the world frame's tangent plane against WGS-84, checked on known points."""

from __future__ import annotations

import numpy as np
import pytest

from utsim import geo
from utsim.geo import GeoOrigin

ORIGIN = GeoOrigin()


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


def test_one_point_gives_what_the_arrays_give() -> None:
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
