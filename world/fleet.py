"""The world's fleet: one row per UAV, struct-of-arrays, world frame (x east, y north, z up).

What the agents set (each control period, from their AgentStep): the velocity and yaw
setpoints and the agent-owned status bits (POWERED, MOTORS, PLAN_DONE, EMERGENCY). What
the world's vehicle model keeps: position, velocity, yaw, the thrust of the inner loop.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from utsim.messages import AGENT_FLAGS, AIRBORNE, ATTENDED, COLLIDED, LOST, MOTORS, PLAN_DONE, POWERED
from utsim.scenario import Scenario, Uav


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
    force: np.ndarray        # (N, 3) newtons, the thrust of the last physics step
    status: np.ndarray       # (N,) uint32 StatusBit flags
    battery: np.ndarray      # (N,) state of charge as reported by the agent
    max_thrust_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(N,) newtons: the most thrust each type can give (the inner loop clips to it)."""
    yaw_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(N,) radians, heading counterclockwise from east, in -pi..pi."""
    max_yaw_rate_rps: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(N,) radians per second: how fast each type turns its heading."""
    setpoint_mps: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    """(N, 3) m/s: the velocity the inner loop flies, from the host's last AgentStep."""
    yaw_setpoint_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """(N,) radians: the heading the vehicle turns to."""
    thrust_mean_n: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    """(N, 3) newtons: the mean thrust over the last control period (the frame reports it)."""

    def __post_init__(self) -> None:
        n = self.size
        for name, shape in (("max_thrust_n", (n,)), ("yaw_rad", (n,)), ("max_yaw_rate_rps", (n,)),
                            ("setpoint_mps", (n, 3)), ("yaw_setpoint_rad", (n,)), ("thrust_mean_n", (n, 3))):
            if getattr(self, name).shape != shape:
                setattr(self, name, np.zeros(shape))
        if not self.max_thrust_n.any():
            self.max_thrust_n = np.full(n, np.inf)
        self.yaw_setpoint_rad = self.yaw_rad.copy()

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Fleet:
        return cls.of(scenario.uavs)

    @classmethod
    def of(cls, uavs: Sequence[Uav]) -> Fleet:
        """The fleet of `uavs`, row i the i-th (ids are given 1..N in that order)."""
        n = len(uavs)
        position = np.array([u.position for u in uavs], dtype=np.float64).reshape(n, 3)
        status = np.where(position[:, 2] > 0.0, AIRBORNE, 0).astype(np.uint32)
        status |= np.array([POWERED if u.powered else 0 for u in uavs], dtype=np.uint32)
        # One that starts in the air with power hovers until its autopilot's first answer says otherwise
        # (the autopilot arms it at once): a host late for the first ticks does not drop it.
        status |= np.where((status & (AIRBORNE | POWERED)) == (AIRBORNE | POWERED), MOTORS, 0).astype(np.uint32)
        return cls(
            ids=np.arange(1, n + 1, dtype=np.uint32),
            names=tuple(u.name for u in uavs),
            mass_kg=np.array([u.type.mass_kg for u in uavs], dtype=np.float64),
            drag_n_per_mps=np.array([u.type.drag_n_per_mps for u in uavs], dtype=np.float64),
            radius_m=np.array([u.type.radius_m for u in uavs], dtype=np.float64),
            position=position,
            velocity=np.zeros((n, 3), dtype=np.float64),
            force=np.zeros((n, 3), dtype=np.float64),
            status=status,
            battery=np.ones(n, dtype=np.float32),
            max_thrust_n=np.array([u.type.max_thrust_n for u in uavs], dtype=np.float64),
            yaw_rad=np.array([float(wrap_angle(u.yaw_rad)) for u in uavs], dtype=np.float64),
            max_yaw_rate_rps=np.radians([u.type.max_yaw_rate_dps for u in uavs]),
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
        """(N,) bool: UAVs that finished their plan, collided or were lost; one a ground station may fly
        (ATTENDED) is done only when lost: a crashed MAVLink vehicle stays on its station's map."""
        status = self.status
        return ((status & LOST) != 0) | (((status & (COLLIDED | PLAN_DONE)) != 0) & ((status & ATTENDED) == 0))

    @property
    def pushing(self) -> np.ndarray:
        """(N,) bool: UAVs whose inner loop runs (flying, powered, motors on)."""
        return self.flying & ((self.status & (POWERED | MOTORS)) == (POWERED | MOTORS))

    def apply_commands(self, rows: np.ndarray, velocity_mps: np.ndarray, yaw_rad: np.ndarray, flags: np.ndarray,
                       battery: np.ndarray) -> None:
        """Take an agent host's answer for its rows: setpoints, agent-owned status bits, battery."""
        self.setpoint_mps[rows] = velocity_mps
        self.yaw_setpoint_rad[rows] = wrap_angle(np.asarray(yaw_rad, dtype=np.float64))
        self.status[rows] = (self.status[rows] & ~np.uint32(AGENT_FLAGS)) | (flags.astype(np.uint32) & AGENT_FLAGS)
        self.battery[rows] = battery

    def stop(self, rows: np.ndarray) -> None:
        """Rows taken out of the sky (collided, lost): still, no thrust, no setpoint."""
        self.force[rows] = 0.0
        self.velocity[rows] = 0.0
        self.setpoint_mps[rows] = 0.0

    def mark_lost(self, rows: np.ndarray) -> None:
        self.status[rows] |= LOST
        self.stop(rows)


def wrap_angle(angle_rad: np.ndarray | float) -> np.ndarray:
    """Angles in -pi..pi."""
    return np.remainder(np.asarray(angle_rad, dtype=np.float64) + np.pi, 2 * np.pi) - np.pi
