"""The scenario's plain values: coordinates, orientations, where something was written.

They sit below the model (utsim.scenario.model), its actions and its frames, which all use them.
"""

from __future__ import annotations

from dataclasses import dataclass

Vec = tuple[float, float, float]

MAX_COORDINATE_M = 1.0e7
"""The largest magnitude of a scenario coordinate: the world frame is a local plane in metres (float32 on the wire)."""


def coordinate_problem(value: float, what: str) -> str | None:
    """Why `value` cannot be a scenario coordinate (None: it can)."""
    if abs(value) > MAX_COORDINATE_M:
        return f"{what}: {value:g} is beyond the largest coordinate, {MAX_COORDINATE_M:g} m"
    return None

Quat = tuple[float, float, float, float]
"""Quaternion (x, y, z, w), as pybullet takes it."""

GRAVITY_MPS2 = 9.81


@dataclass(frozen=True)
class Source:
    """Where something was written: file and 1-based line (never part of model equality)."""

    path: str
    line: int | None

    def __str__(self) -> str:
        return f"{self.path}:{self.line}" if self.line else self.path
