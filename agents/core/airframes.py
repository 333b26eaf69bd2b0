"""The airframes of the UAVs one host flies: their static parameters, as struct-of-arrays.

Every array has one row per owned UAV, rows sorted by UAV id. The values come from
the scenario's UAV types (with their ``uavData`` overrides) and never change during
a run.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from agents.errors import AgentError
from utsim.scenario import Scenario, Uav, UavType
from utsim.scenario.values import GRAVITY_MPS2

__all__ = ["GRAVITY_MPS2", "Airframes", "owned_uavs"]


@dataclass(frozen=True)
class Airframes:
    """Parameters of N UAVs; every field is an (N,) array, rows sorted by id."""

    ids: np.ndarray             # (N,) uint32 UAV ids, ascending
    mass_kg: np.ndarray         # (N,) float64 kilograms
    max_speed_mps: np.ndarray   # (N,) float64 metres per second
    max_thrust_n: np.ndarray    # (N,) float64 newtons, norm of the thrust vector
    drag_n_per_mps: np.ndarray  # (N,) float64 linear drag coefficient, N per m/s
    max_elevation_m: np.ndarray  # (N,) float64 metres above the ground
    battery_wh: np.ndarray      # (N,) float64 watt-hours
    hover_power_w: np.ndarray   # (N,) float64 watts drawn while hovering
    priority: np.ndarray        # (N,) uint32 message priority of the type
    names: tuple[str, ...] = ()
    """The UAVs' names, in row order (empty when built without them)."""

    @property
    def size(self) -> int:
        return int(self.ids.size)

    @property
    def weight_n(self) -> np.ndarray:
        """(N,) newtons: m g."""
        return self.mass_kg * GRAVITY_MPS2

    @classmethod
    def of(cls, uavs: Sequence[Uav]) -> Airframes:
        """The parameters of `uavs` (any order; rows come out sorted by id)."""
        ordered = sorted(uavs, key=lambda u: u.id)

        def col(get: Callable[[UavType], float], dtype: type) -> np.ndarray:
            return np.array([get(u.type) for u in ordered], dtype=dtype)

        return cls(
            ids=np.array([u.id for u in ordered], dtype=np.uint32),
            mass_kg=col(lambda t: t.mass_kg, np.float64),
            max_speed_mps=col(lambda t: t.max_speed_mps, np.float64),
            max_thrust_n=col(lambda t: t.max_thrust_n, np.float64),
            drag_n_per_mps=col(lambda t: t.drag_n_per_mps, np.float64),
            max_elevation_m=col(lambda t: t.max_elevation_m, np.float64),
            battery_wh=col(lambda t: t.battery_wh, np.float64),
            hover_power_w=col(lambda t: t.hover_power_w, np.float64),
            priority=col(lambda t: t.priority, np.uint32),
            names=tuple(u.name for u in ordered),
        )


def owned_uavs(scenario: Scenario, ids: Sequence[int]) -> list[Uav]:
    """The scenario's UAVs with the given ids, sorted by id; raises AgentError on an unknown id."""
    known = {u.id: u for u in scenario.uavs}
    unknown = sorted(set(int(i) for i in ids) - known.keys())
    if unknown:
        raise AgentError(f"scenario {scenario.name!r} has no UAV with id {', '.join(map(str, unknown))} "
                         f"(ids 1..{len(scenario.uavs)})")
    return [known[i] for i in sorted(set(int(i) for i in ids))]
