"""World frame (local ENU tangent plane at the scenario origin) <-> WGS-84, vectorized.

The world frame is x east, y north, z up, metres, with its origin at
``scenario.origin`` (a :class:`utsim.scenario.GeoOrigin`: latitude, longitude and
altitude above mean sea level of the ground there). Conversions go through
Earth-centred Earth-fixed coordinates, so they hold over any distance, not only
near the origin:

    ENU --R(lat0, lon0)^T--> ECEF offset + ECEF(origin) --Bowring/iteration--> lat, lon, h

Altitudes are treated as WGS-84 ellipsoid heights; the geoid separation is taken as
zero (MAVLink's "AMSL" is then the same number), which is what SITL simulators do.
All functions take and return float64 numpy arrays: positions (N, 3), or (3,).
"""

from __future__ import annotations

import numpy as np

from utsim.scenario.model import GeoOrigin

A_M = 6378137.0
"""WGS-84 semi-major axis, metres."""
F = 1.0 / 298.257223563
E2 = F * (2.0 - F)
"""First eccentricity squared."""
B_M = A_M * (1.0 - F)


def geodetic_to_ecef(lat_deg: np.ndarray, lon_deg: np.ndarray, alt_m: np.ndarray) -> np.ndarray:
    """(..., 3) ECEF metres of WGS-84 latitude, longitude (degrees) and ellipsoid height (metres)."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    sin_lat = np.sin(lat)
    n = A_M / np.sqrt(1.0 - E2 * sin_lat**2)
    h = np.asarray(alt_m, dtype=float)
    x = (n + h) * np.cos(lat) * np.cos(lon)
    y = (n + h) * np.cos(lat) * np.sin(lon)
    z = (n * (1.0 - E2) + h) * sin_lat
    return np.stack(np.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(ecef: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Latitude, longitude (degrees) and ellipsoid height (metres) of (..., 3) ECEF metres.

    Bowring's start then three Newton-like refinements: sub-millimetre anywhere near the Earth.
    """
    ecef = np.asarray(ecef, dtype=float)
    x, y, z = ecef[..., 0], ecef[..., 1], ecef[..., 2]
    p = np.hypot(x, y)
    lon = np.arctan2(y, x)
    ep2 = (A_M**2 - B_M**2) / B_M**2
    theta = np.arctan2(z * A_M, p * B_M)
    lat = np.arctan2(z + ep2 * B_M * np.sin(theta) ** 3, p - E2 * A_M * np.cos(theta) ** 3)
    for _ in range(3):
        n = A_M / np.sqrt(1.0 - E2 * np.sin(lat) ** 2)
        h = np.where(np.abs(np.cos(lat)) > 1e-9, p / np.maximum(np.cos(lat), 1e-12) - n, np.abs(z) - B_M)
        lat = np.arctan2(z, p * (1.0 - E2 * n / (n + h)))
    n = A_M / np.sqrt(1.0 - E2 * np.sin(lat) ** 2)
    cos_lat = np.cos(lat)
    h = np.where(np.abs(cos_lat) > 1e-9, p / np.maximum(np.abs(cos_lat), 1e-12) - n, np.abs(z) - B_M)
    return np.degrees(lat), np.degrees(lon), h


def _rotation(origin: GeoOrigin) -> np.ndarray:
    """(3, 3) rows: the east, north, up unit vectors at `origin`, in ECEF."""
    lat, lon = np.radians(origin.lat_deg), np.radians(origin.lon_deg)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return np.array([[-so, co, 0.0],
                     [-sl * co, -sl * so, cl],
                     [cl * co, cl * so, sl]])


def enu_to_geodetic(origin: GeoOrigin, enu_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Latitude, longitude (degrees), altitude (metres AMSL) of (..., 3) world-frame points."""
    enu = np.asarray(enu_m, dtype=float)
    base = geodetic_to_ecef(np.float64(origin.lat_deg), np.float64(origin.lon_deg), np.float64(origin.alt_m))
    ecef = base + enu @ _rotation(origin)
    return ecef_to_geodetic(ecef)


def geodetic_to_enu(origin: GeoOrigin, lat_deg: np.ndarray, lon_deg: np.ndarray,
                    alt_m: np.ndarray) -> np.ndarray:
    """(..., 3) world-frame metres of latitude, longitude (degrees) and altitude (metres AMSL)."""
    base = geodetic_to_ecef(np.float64(origin.lat_deg), np.float64(origin.lon_deg), np.float64(origin.alt_m))
    offset = geodetic_to_ecef(np.asarray(lat_deg, float), np.asarray(lon_deg, float), np.asarray(alt_m, float)) - base
    enu: np.ndarray = offset @ _rotation(origin).T
    return enu


def enu_to_ned(enu: np.ndarray) -> np.ndarray:
    """(..., 3) north, east, down of (..., 3) east, north, up (the same for velocities)."""
    enu = np.asarray(enu, dtype=float)
    return np.stack([enu[..., 1], enu[..., 0], -enu[..., 2]], axis=-1)


ned_to_enu = enu_to_ned
"""The swap is its own inverse."""
