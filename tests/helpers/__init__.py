"""What many tests share: a UAV from a few commands, the autopilots for them, and a world to fly them in.

`PointMassWorld` steps the world's own vehicle model (world.flight: the inner loop and the point
mass) on the autopilots' setpoints, one tick per physics step unless a test says otherwise:

    a = F/m + (0, 0, -g) - (drag/m) v,  semi-implicit Euler, dt = 0.02 s, ground at z = 0
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from agents.autopilot import Autopilots, Command
from agents.comms.rows import Observation
from utsim import messages
from utsim.scenario import Uav, UavType, parse_action
from utsim.scenario.values import Source
from world.fleet import Fleet as WorldFleet
from world.flight import Flight

STEP_NS = 20_000_000
DT_S = STEP_NS * 1e-9
TICKS_PER_S = 50
SOURCE = Source("test.xml", 1)


def uav(uav_id: int, position: Sequence[float] | np.ndarray, commands: Sequence[str] = (), *,
        kind: UavType | None = None, powered: bool = True) -> Uav:
    actions = tuple(parse_action(c, SOURCE) for c in commands)
    x, y, z = (float(p) for p in position)
    return Uav(uav_id, f"uav {uav_id}", kind or UavType(), (x, y, z), (0.0, 0.0, 0.0), actions, SOURCE,
               powered=powered)


def autopilots(uavs: Sequence[Uav], period_s: float = 5.0) -> Autopilots:
    return Autopilots.for_uavs(uavs, int(period_s * 1e9))


class PointMassWorld:
    """The world's vehicles for N UAVs (rows in id order), stepped as the world steps them, and their frames.

    `mass_factor` makes every UAV that much heavier than its inner loop believes; `substeps` physics
    steps of DT_S make one tick.
    """

    def __init__(self, uavs: Sequence[Uav], mass_factor: float = 1.0, substeps: int = 1) -> None:
        self.fleet = WorldFleet.of(uavs)
        self.flight = Flight(self.fleet, DT_S)
        self.fleet.mass_kg = self.fleet.mass_kg * mass_factor  # the inner loop keeps the modelled masses
        self.substeps = substeps
        self.collided = np.zeros(len(uavs), dtype=bool)
        self.tick = 0

    @property
    def position(self) -> np.ndarray:
        return self.fleet.position

    @property
    def velocity(self) -> np.ndarray:
        return self.fleet.velocity

    @property
    def step_ns(self) -> int:
        return STEP_NS * self.substeps

    def airborne(self) -> np.ndarray:
        return self.position[:, 2] > 0.0

    def observe(self, sim_time_offset_ns: int = 0) -> Observation:
        self.fleet.status[self.collided] |= messages.COLLIDED
        status = self.fleet.status & (messages.AIRBORNE | messages.COLLIDED)
        f = self.fleet
        return Observation(self.tick, self.tick * self.step_ns + sim_time_offset_ns, self.step_ns,
                           f.position.astype(np.float32).astype(float), f.velocity.astype(np.float32).astype(float),
                           status.astype(np.uint32), None, f.yaw_rad.astype(np.float32).astype(float),
                           f.thrust_mean_n.astype(np.float32).astype(float))

    def apply(self, command: Command) -> None:
        """One tick: the command's setpoints flown for `substeps` physics steps."""
        self.fly(np.arange(self.fleet.size), command.velocity, command.yaw, command.flags, command.battery)

    def fly(self, rows: np.ndarray, velocity: np.ndarray, yaw: np.ndarray, flags: np.ndarray,
            battery: np.ndarray) -> None:
        """One tick: the setpoints of `rows` (as an AgentStep gives them) flown for `substeps` physics steps."""
        self.fleet.apply_commands(rows, velocity, yaw, flags, battery)
        self.flight.fly(self.substeps)
        self.tick += 1


def fly(pilots: Autopilots, world: PointMassWorld, seconds: float) -> list[tuple[Observation, Command]]:
    """Run the closed loop; returns what was observed and commanded at every tick."""
    log = []
    for _ in range(int(seconds * TICKS_PER_S)):
        obs = world.observe()
        command = pilots.step(obs)
        log.append((obs, command))
        world.apply(command)
    return log


def first_tick(log: list[tuple[Observation, Command]], flag: int, row: int = 0) -> int | None:
    return next((obs.tick for obs, cmd in log if cmd.flags[row] & flag), None)


# -- control -----------------------------------------------------------------------------------
