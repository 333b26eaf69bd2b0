"""Frozen dataclasses of a loaded scenario, in the world frame (x east, y north, z up, metres)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from utsim.scenario.actions import Action

Vec = tuple[float, float, float]
Quat = tuple[float, float, float, float]
"""Quaternion (x, y, z, w), as pybullet takes it."""

GRAVITY_MPS2 = 9.81


@dataclass(frozen=True)
class Source:
    """Where something was written: file and 1-based line."""

    path: str
    line: int | None

    def __str__(self) -> str:
        return f"{self.path}:{self.line}" if self.line else self.path


@dataclass(frozen=True)
class UavType:
    """A UAV type of the catalogue; per-UAV `uavData` overrides make a modified copy."""

    name: str = "basicDrone"
    mass_kg: float = 1.5
    radius_m: float = 0.3
    """Collision radius: half the largest horizontal dimension."""
    sensing_range_m: float = 20.0
    tx_range_m: float = 50.0
    max_speed_mps: float = 15.0
    max_elevation_m: float = 120.0
    max_thrust_per_weight: float = 2.5
    drag_n_per_mps: float = 0.3
    """Linear drag coefficient: drag force = -drag * velocity."""
    battery_wh: float = 100.0
    hover_power_w: float = 150.0
    priority: int = 1

    @property
    def max_thrust_n(self) -> float:
        return self.max_thrust_per_weight * self.mass_kg * GRAVITY_MPS2

    def overridden(self, values: dict[str, float]) -> UavType:
        return replace(self, **values)

    @classmethod
    def field_names(cls) -> dict[str, type]:
        return {f.name: type(getattr(cls(), f.name)) for f in fields(cls) if f.name != "name"}


@dataclass(frozen=True)
class Uav:
    id: int
    """1..N, in file order."""
    name: str
    type: UavType
    position: Vec
    yaw_rad: float
    actions: tuple[Action, ...]
    source: Source
    powered: bool = True


@dataclass(frozen=True)
class PassiveObject:
    """A static obstacle, a box in the world scene."""

    name: str
    shape: str
    position: Vec
    """Centre, metres."""
    half_extents: Vec
    orientation: Quat
    source: Source


@dataclass(frozen=True)
class GeoOrigin:
    """The geodetic point of the world frame's origin (WGS-84): local metres map to lat/lon/alt from here."""

    lat_deg: float = 47.397742
    lon_deg: float = 8.545594
    alt_m: float = 488.0
    """Altitude above mean sea level of the ground at the origin (PX4 SITL's default home)."""


@dataclass(frozen=True)
class Station:
    """A named landing and charging point."""

    name: str
    position: Vec
    """World frame, metres (z: the landing surface)."""
    charge_time_s: float
    """Time to recharge an empty battery to full."""
    source: Source


@dataclass(frozen=True)
class Scenario:
    path: str
    name: str
    uavs: tuple[Uav, ...]
    objects: tuple[PassiveObject, ...]
    periodic_period_s: float = 5.0
    step_s: float = 0.02
    seed: int = 0
    origin: GeoOrigin = field(default_factory=GeoOrigin)
    stations: tuple[Station, ...] = ()
    extras: dict[str, str] = field(default_factory=dict)

    def station(self, name: str) -> Station | None:
        return next((s for s in self.stations if s.name == name), None)

    def uav(self, uav_id: int) -> Uav:
        return self.uavs[uav_id - 1]
