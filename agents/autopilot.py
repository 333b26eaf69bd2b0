"""The autopilots of one host: one vectorized step per tick, no zenoh in sight.

Per tick: the plan advances (per-UAV Python only where a command ended), guidance
turns each UAV's mode and target into a desired velocity, the velocity PID turns
that into thrust, the battery drains, and the periodic broadcast goes out when due.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from agents.battery import Battery
from agents.broadcast import PeriodicBroadcaster
from agents.control import ControlGains, VelocityController
from agents.fleet import Fleet, owned_uavs
from agents.guidance import GuidanceGains, landing, toward
from agents.plan import POSITION_MODES, Mode, Plan
from agents.received import ReceivedTable
from agents.rows import Observation
from utsim import messages
from utsim.clock import s_to_ns
from utsim.scenario import Scenario, Uav

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Gains:
    """Every tunable of the autopilots."""

    guidance: GuidanceGains = field(default_factory=GuidanceGains)
    control: ControlGains = field(default_factory=ControlGains)


@dataclass
class Command:
    """What the host answers for one tick, rows in id order."""

    force: np.ndarray   # (N, 3) float32 newtons, world frame
    flags: np.ndarray   # (N,) uint32 bits of messages.AGENT_FLAGS
    battery: np.ndarray  # (N,) float32 charge 0..1
    transmissions: list[messages.UavMessage]


class Autopilots:
    """N simulated autopilots flying their UTSim plans, rows sorted by UAV id."""

    def __init__(self, fleet: Fleet, plan: Plan, periodic_period_ns: int, gains: Gains = Gains()) -> None:
        self.fleet = fleet
        self.plan = plan
        self.gains = gains
        self.controller = VelocityController(fleet, gains.control)
        self.battery = Battery(fleet)
        self.broadcaster = PeriodicBroadcaster(fleet, periodic_period_ns)
        self.received = ReceivedTable(fleet.ids)

    @classmethod
    def for_scenario(cls, scenario: Scenario, ids: Sequence[int] | np.ndarray,
                     gains: Gains = Gains()) -> Autopilots:
        """Autopilots for the UAVs `ids` of `scenario`; raises AgentError on an unknown id."""
        return cls.for_uavs(owned_uavs(scenario, [int(i) for i in ids]), s_to_ns(scenario.periodic_period_s), gains)

    @classmethod
    def for_uavs(cls, uavs: Sequence[Uav], periodic_period_ns: int, gains: Gains = Gains()) -> Autopilots:
        """Autopilots for `uavs` (any order: rows come out sorted by id)."""
        ordered = sorted(uavs, key=lambda u: u.id)
        fleet = Fleet.of(ordered)
        plan = Plan(fleet, [u.actions for u in ordered], np.array([u.powered for u in ordered], dtype=bool))
        return cls(fleet, plan, periodic_period_ns, gains)

    @property
    def ids(self) -> np.ndarray:
        return self.fleet.ids

    def receive(self, batch: messages.DeliveryBatch) -> None:
        """Take in messages the medium delivered to this host's UAVs."""
        self.received.add(batch)

    def step(self, obs: Observation) -> Command:
        """The answer to one tick: forces, flags, battery and transmissions."""
        plan = self.plan
        plan.update(obs.position, obs.velocity, obs.status, obs.sim_time_ns)
        dt_s = obs.step_ns * 1e-9
        desired = self._desired_velocity(obs)
        flying = plan.powered & ~plan.collided & (plan.mode != Mode.IDLE)
        force = self.controller.force(desired, obs.velocity, flying, dt_s)
        charge = self.battery.drain(force, plan.powered, dt_s)
        flags = np.where(plan.powered, messages.POWERED, 0) | np.where(plan.done, messages.PLAN_DONE, 0)
        transmissions: list[messages.UavMessage] = []
        if self.broadcaster.due(obs.sim_time_ns, obs.step_ns):
            senders = plan.powered & ~plan.collided
            transmissions = self.broadcaster.messages(senders, obs.tick, obs.sim_time_ns, obs.position,
                                                      obs.velocity, charge)
        return Command(force.astype(np.float32), flags.astype(np.uint32), charge.astype(np.float32),
                       transmissions)

    def _desired_velocity(self, obs: Observation) -> np.ndarray:
        """(N, 3) m/s: what guidance asks of each UAV in its mode (zero when idle)."""
        plan = self.plan
        g = self.gains.guidance
        desired = toward(obs.position, plan.target, plan.cruise_mps, g.approach_gain_per_s)
        land = plan.mode == Mode.LAND
        if land.any():
            desired[land] = landing(obs.position[land], plan.target[land], self.fleet.max_speed_mps[land], g)
        desired[~np.isin(plan.mode, POSITION_MODES) & ~land] = 0.0
        return desired
