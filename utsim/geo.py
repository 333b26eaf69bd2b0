"""World frame (local ENU tangent plane at the scenario origin) <-> WGS-84, vectorized.

The world frame is x east, y north, z up, metres, with its origin at
``scenario.origin`` (a :class:`utsim.scenario.GeoOrigin`: latitude, longitude and
altitude above mean sea level of the ground there). Conversions go through
Earth-centred Earth-fixed coordinates, so they hold over any distance, not only
near the origin:

    ENU --R(lat0, lon0)^T--> ECEF offset + ECEF(origin) --Bowring/iteration--> lat, lon, h

Altitudes are treated as WGS-84 ellipsoid heights; the geoid separation is taken as
zero (MAVLink's "AMSL" is then the same number), which is what SITL simulators do.
All functions take and return float64 numpy arrays: positions (..., 3), and latitudes, longitudes
and altitudes (...,); one point's are 0-d (`float()` of each is a number). One point costs a few dozen microseconds (numpy's per-call cost), so
what is converted every tick is converted for every UAV at once (`agents.core.nav.Nav.geodetic`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, TypeAlias

import numpy as np


@dataclass(frozen=True)
class GeoOrigin:
    """The geodetic point of the world frame's origin (WGS-84): local metres map to lat/lon/alt from here."""

    lat_deg: float = 47.397742
    lon_deg: float = 8.545594
    alt_m: float = 488.0
    """Altitude above mean sea level of the ground at the origin (PX4 SITL's default home)."""


A_M = 6378137.0
"""WGS-84 semi-major axis, metres."""
F = 1.0 / 298.257223563
E2 = F * (2.0 - F)
"""First eccentricity squared."""
B_M = A_M * (1.0 - F)
EP2 = (A_M**2 - B_M**2) / B_M**2
"""Second eccentricity squared."""


Values: TypeAlias = np.ndarray | np.floating[Any] | float
"""An array of values, or one."""


def geodetic_to_ecef(lat_deg: Values, lon_deg: Values, alt_m: Values) -> np.ndarray:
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
    theta = np.arctan2(z * A_M, p * B_M)
    lat = np.arctan2(z + EP2 * B_M * np.sin(theta) ** 3, p - E2 * A_M * np.cos(theta) ** 3)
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


@functools.lru_cache(maxsize=64)
def _frame(origin: GeoOrigin) -> tuple[np.ndarray, np.ndarray]:
    """`origin` in ECEF and its east, north, up rows (read-only), worked out once per origin."""
    base = geodetic_to_ecef(np.float64(origin.lat_deg), np.float64(origin.lon_deg), np.float64(origin.alt_m))
    rotation = _rotation(origin)
    base.flags.writeable = rotation.flags.writeable = False
    return base, rotation


def enu_to_geodetic(origin: GeoOrigin, enu_m: np.ndarray) -> tuple[Values, Values, Values]:
    """Latitude, longitude (degrees), altitude (metres AMSL) of (..., 3) world-frame points."""
    base, rotation = _frame(origin)
    return ecef_to_geodetic(base + np.asarray(enu_m, dtype=float) @ rotation)


def geodetic_to_enu(origin: GeoOrigin, lat_deg: Values, lon_deg: Values, alt_m: Values) -> np.ndarray:
    """(..., 3) world-frame metres of latitude, longitude (degrees) and altitude (metres AMSL)."""
    base, rotation = _frame(origin)
    offset = geodetic_to_ecef(np.asarray(lat_deg, float), np.asarray(lon_deg, float), np.asarray(alt_m, float)) - base
    enu: np.ndarray = offset @ rotation.T
    return enu


def enu_to_ned(enu: np.ndarray) -> np.ndarray:
    """(..., 3) north, east, down of (..., 3) east, north, up (the same for velocities)."""
    enu = np.asarray(enu, dtype=float)
    return np.stack([enu[..., 1], enu[..., 0], -enu[..., 2]], axis=-1)


ned_to_enu = enu_to_ned
"""The swap is its own inverse."""
