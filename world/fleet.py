"""The world's fleet: one row per UAV, struct-of-arrays, world frame (x east, y north, z up)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from utsim.messages import AGENT_FLAGS, AIRBORNE, COLLIDED, LOST, PLAN_DONE, POWERED
from utsim.scenario import Scenario
from utsim.spatial import row_norm


@dataclass
class Fleet:
    """Row i is the UAV with id ids[i] (ids are 1..N, so row = id - 1)."""

    ids: np.ndarray          # (N,) uint32
    names: tuple[str, ...]
    mass_kg: np.ndarray      # (N,)
    drag_n_per_mps: np.ndarray  # (N,)
    radius_m: np.ndarray     # (N,)
    position: np.ndarray     # (N, 3) metres
    velocity: np.ndarray     # (N, 3) metres per second
    force: np.ndarray        # (N, 3) newtons, the latest commanded thrust
    status: np.ndarray       # (N,) uint32 StatusBit flags
    battery: np.ndarray      # (N,) state of charge as reported by the agent
    max_thrust_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(N,) newtons: the most thrust each type can give (commands beyond it are cut to it)."""

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Fleet:
        n = len(scenario.uavs)
        position = np.array([u.position for u in scenario.uavs], dtype=np.float64).reshape(n, 3)
        status = np.where(position[:, 2] > 0.0, AIRBORNE, 0).astype(np.uint32)
        status |= np.array([POWERED if u.powered else 0 for u in scenario.uavs], dtype=np.uint32)
        return cls(
            ids=np.arange(1, n + 1, dtype=np.uint32),
            names=tuple(u.name for u in scenario.uavs),
            mass_kg=np.array([u.type.mass_kg for u in scenario.uavs], dtype=np.float64),
            drag_n_per_mps=np.array([u.type.drag_n_per_mps for u in scenario.uavs], dtype=np.float64),
            radius_m=np.array([u.type.radius_m for u in scenario.uavs], dtype=np.float64),
            position=position,
            velocity=np.zeros((n, 3), dtype=np.float64),
            force=np.zeros((n, 3), dtype=np.float64),
            status=status,
            battery=np.ones(n, dtype=np.float32),
            max_thrust_n=np.array([u.type.max_thrust_n for u in scenario.uavs], dtype=np.float64),
        )

    @property
    def size(self) -> int:
        return int(self.ids.size)

    @property
    def flying(self) -> np.ndarray:
        """(N,) bool: UAVs the physics moves (not collided, not lost)."""
        return (self.status & (COLLIDED | LOST)) == 0

    @property
    def done(self) -> np.ndarray:
        """(N,) bool: UAVs that finished their plan, collided or were lost."""
        return (self.status & (COLLIDED | LOST | PLAN_DONE)) != 0

    def apply_commands(self, rows: np.ndarray, force: np.ndarray, flags: np.ndarray, battery: np.ndarray) -> None:
        """Take an agent host's answer for its rows; collided and lost UAVs keep no thrust.

        Thrust beyond what the UAV's type can give is cut to that (a command cannot launch a UAV out of the sky).
        """
        force = np.asarray(force, dtype=np.float64)
        if self.max_thrust_n.size:
            norm = row_norm(force)
            limit = self.max_thrust_n[rows]
            over = norm > limit
            if over.any():
                force = force.copy()
                force[over] *= (limit[over] / norm[over])[:, None]
        self.force[rows] = force
        self.status[rows] = (self.status[rows] & ~np.uint32(AGENT_FLAGS)) | (flags.astype(np.uint32) & AGENT_FLAGS)
        self.battery[rows] = battery
        self.force[~self.flying] = 0.0

    def mark_lost(self, rows: np.ndarray) -> None:
        self.status[rows] |= LOST
        self.force[rows] = 0.0
        self.velocity[rows] = 0.0
