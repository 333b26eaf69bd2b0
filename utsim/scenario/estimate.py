"""A rough duration of a scenario, and a one-paragraph description (for `utsim check`)."""

from __future__ import annotations

import math
from collections import Counter

from utsim.scenario.actions import GotoStation, Land, Move, Recharge, SetSpeed, TakeOff, Wait
from utsim.scenario.model import Scenario, Uav

DEFAULT_CRUISE_MPS = 5.0
VERTICAL_MPS = 1.5
SETTLE_S = 3.0
"""Per leg: acceleration, the slow approach to the target."""


def plan_duration_s(uav: Uav, scenario: Scenario) -> float:
    """Seconds the UAV's command list takes, flying straight legs at its set speed."""
    position = list(uav.position)
    speed = DEFAULT_CRUISE_MPS
    total = 0.0
    for action in uav.actions:
        if isinstance(action, SetSpeed):
            speed = max(action.speed_mps, 0.1)
        elif isinstance(action, Wait):
            total += action.seconds
        elif isinstance(action, TakeOff):
            total += abs(action.altitude_m - position[2]) / min(speed, uav.type.max_speed_mps) + SETTLE_S
            position[2] = action.altitude_m
        elif isinstance(action, Land):
            total += position[2] / VERTICAL_MPS + SETTLE_S
            position[2] = 0.0
        elif isinstance(action, (Move, GotoStation)):
            station = scenario.station(action.station) if isinstance(action, GotoStation) else None
            target = station.position if station else action.target  # type: ignore[union-attr]
            total += math.dist(position, target) / speed + SETTLE_S
            position = list(target)
        elif isinstance(action, Recharge):
            total += next((s.charge_time_s for s in scenario.stations), 0.0)
    return total


def estimated_s(scenario: Scenario) -> float:
    """Sim seconds until the longest plan is done (0 for no UAVs)."""
    return max((plan_duration_s(u, scenario) for u in scenario.uavs), default=0.0)


def counted(n: int, noun: str) -> str:
    """'1 UAV', '3 UAVs', '0 satellites'."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def describe(scenario: Scenario) -> str:
    """One paragraph: what is in the scenario and how long it should run."""
    types = Counter(u.type.name for u in scenario.uavs)
    shapes = Counter(("moving " if o.moving else "") + o.shape for o in scenario.objects)
    sites = Counter(s.kind for s in scenario.radio_sites)
    durations = [(plan_duration_s(u, scenario), u.name) for u in scenario.uavs]
    longest, who = max(durations)
    parts = [
        f"{scenario.name}: {counted(len(scenario.uavs), 'UAV')} ({', '.join(f'{n} {t}' for t, n in types.items())})",
        counted(len(scenario.objects), "object") + (f" ({', '.join(f'{n} {s}' for s, n in shapes.items())})"
                                                     if shapes else ""),
        counted(len(scenario.stations), "station"),
        counted(sites.get("groundStation", 0), "ground station"),
        counted(sites.get("satellite", 0), "satellite"),
    ]
    weather = scenario.weather
    wind = math.hypot(*weather.wind_mps)
    text = ", ".join(parts) + (
        f"; periodic messages every {scenario.periodic_period_s:g} s, physics step {scenario.step_s:g} s, "
        f"control period {scenario.control_period_s:g} s, seed {scenario.seed}")
    if wind or weather.gust_mps or weather.rain_mm_per_h:
        text += f"; wind {wind:.1f} m/s, gusts {weather.gust_mps:g} m/s, rain {weather.rain_mm_per_h:g} mm/h"
    air = scenario.airspace
    if air.zones or air.layers or air.corridors:
        kinds = Counter(z.kind for z in air.zones)
        text += (f"; airspace: {counted(len(air.zones), 'zone')}"
                 + (f" ({', '.join(f'{n} {k}' for k, n in kinds.items())})" if kinds else "")
                 + f", {counted(len(air.layers), 'layer')}, {counted(len(air.corridors), 'corridor')}"
                 + (f"; geofence breach: {air.geofence}" if any(z.kind in ("no-fly", "keep-in") for z in air.zones)
                    else ""))
    if air.uspace is not None:
        text += ("; U-space service: flights need its authorisation" if air.uspace.authorisation
                 else "; U-space service: no authorisation")
    text += f". Estimated duration about {longest:.0f} s of sim time (longest plan: {who})."
    return text
