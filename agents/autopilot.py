"""The autopilots of one host: one vectorized step per tick, no zenoh in sight.

Per tick: the end of every UAV's running command is checked at once; per-UAV Python
runs only for the rows whose command just ended (the command handler goes on with
the command's next leg, then the plan or the mission issues the next command);
guidance turns each UAV's mode and target into a desired velocity, the velocity PID
turns that into thrust, the battery drains (or charges at a station), the battery
failsafe fires where the charge is critical, and the periodic broadcast goes out
when due.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from agents.battery import Battery
from agents.broadcast import PeriodicBroadcaster
from agents.commands import CommandHandler
from agents.control import ControlGains, VelocityController
from agents.fleet import Fleet, owned_uavs
from agents.guidance import GuidanceGains, landing, toward
from agents.mission import Missions
from agents.nav import POSITION_MODES, Driver, Mode, Nav, Until
from agents.params import Params
from agents.plan import DEFAULT_CRUISE_MPS, Plan
from agents.received import ReceivedTable
from agents.rows import Observation
from pymavlink.dialects.v20 import common as mav

from utsim import messages
from utsim.clock import s_to_ns
from utsim.proto.utsim_pb2 import MESSAGE_EMERGENCY
from utsim.scenario import Scenario, Uav
from utsim.scenario.model import GeoOrigin, Station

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

    def __init__(self, fleet: Fleet, actions: Sequence[Sequence[object]], powered: np.ndarray,
                 periodic_period_ns: int, gains: Gains = Gains(), origin: GeoOrigin = GeoOrigin(),
                 stations: Sequence[Station] = ()) -> None:
        self.fleet = fleet
        self.gains = gains
        self.nav = Nav(fleet, powered, np.full(fleet.size, DEFAULT_CRUISE_MPS))
        self.params = Params(fleet.size, fleet.ids.astype(float), DEFAULT_CRUISE_MPS)
        self.battery = Battery(fleet)
        self.handler = CommandHandler(self.nav, self.params, self.battery, origin, stations)
        self.plan = Plan(self.handler, actions)  # type: ignore[arg-type]
        self.missions = Missions(self.handler)
        self.controller = VelocityController(fleet, gains.control)
        self.broadcaster = PeriodicBroadcaster(fleet, periodic_period_ns)
        self.received = ReceivedTable(fleet.ids)
        self.never_done = np.zeros(fleet.size, dtype=bool)
        """(N,) rows that never report PLAN_DONE (vehicles a ground station may fly)."""
        self.emergencies: list[tuple[int, str]] = []
        """(row, reason) of emergencies not yet transmitted."""
        self.emergency_notes: list[tuple[int, str]] = []
        """(row, reason) of emergencies transmitted, for the MAVLink side (which empties it)."""
        self.started = False
        self.last_force = np.zeros((fleet.size, 3))
        """(N, 3) newtons: the thrust commanded at the last tick (what the reported attitude follows)."""

    @classmethod
    def for_scenario(cls, scenario: Scenario, ids: Sequence[int] | np.ndarray,
                     gains: Gains = Gains()) -> Autopilots:
        """Autopilots for the UAVs `ids` of `scenario`; raises AgentError on an unknown id."""
        return cls.for_uavs(owned_uavs(scenario, [int(i) for i in ids]), s_to_ns(scenario.periodic_period_s), gains,
                            scenario.origin, scenario.stations)

    @classmethod
    def for_uavs(cls, uavs: Sequence[Uav], periodic_period_ns: int, gains: Gains = Gains(),
                 origin: GeoOrigin = GeoOrigin(), stations: Sequence[Station] = ()) -> Autopilots:
        """Autopilots for `uavs` (any order: rows come out sorted by id)."""
        ordered = sorted(uavs, key=lambda u: u.id)
        fleet = Fleet.of(ordered)
        return cls(fleet, [u.actions for u in ordered], np.array([u.powered for u in ordered], dtype=bool),
                   periodic_period_ns, gains, origin, stations)

    @property
    def ids(self) -> np.ndarray:
        return self.fleet.ids

    def command_events(self) -> list[messages.Event]:
        """Every command the autopilots handled since the last call, as EVENT_COMMAND events (in order)."""
        journal, self.handler.journal = self.handler.journal, []
        out = []
        for row, command, result, driver, note in journal:
            what = note or _enum_name(mav.enums["MAV_CMD"], command, "MAV_CMD_")
            out.append(messages.Event(kind=messages.EventKind.EVENT_COMMAND, uav=int(self.fleet.ids[row]),
                                      uav_name=self.fleet.names[row] if self.fleet.names else "",
                                      other=Driver(driver).name.lower(),
                                      detail=f"{what}: {_enum_name(mav.enums['MAV_RESULT'], result, 'MAV_RESULT_')}"))
        return out

    def receive(self, batch: messages.DeliveryBatch) -> None:
        """Take in messages the medium delivered to this host's UAVs."""
        self.received.add(batch)

    def observe(self, obs: Observation) -> None:
        """Take in where the UAVs are; on the first call, start every plan."""
        nav = self.nav
        hit = ((obs.status & messages.COLLIDED) != 0) & ~nav.collided
        for row in np.flatnonzero(hit):
            log.info("uav %d collided: stops its plan", self.fleet.ids[row])
        nav.collided |= hit
        nav.mode[hit] = Mode.IDLE
        nav.until[hit] = Until.NOTHING
        nav.armed[hit] = False
        nav.observe(obs.position, obs.velocity, obs.status, obs.sim_time_ns)
        if not self.started:
            self.started = True
            nav.target[:] = obs.position
            nav.home[:] = obs.position
            nav.home[:, 2] = np.where(nav.airborne, 0.0, obs.position[:, 2])
            nav.armed[:] = nav.powered & nav.airborne & ~nav.collided
            nav.mode[:] = np.where(nav.armed, Mode.HOLD, Mode.IDLE)
            for row in np.flatnonzero(~nav.collided):
                self.plan.advance(int(row))
            return
        for row in np.flatnonzero(nav.ended()):
            row = int(row)
            if not self.handler.finish(row):
                continue
            if nav.driver[row] == Driver.PLAN:
                self.plan.advance(row)
            elif nav.driver[row] == Driver.MISSION:
                self.missions.advance(row)

    def step(self, obs: Observation) -> Command:
        """The answer to one tick: forces, flags, battery and transmissions."""
        self.observe(obs)
        nav = self.nav
        dt_s = obs.step_ns * 1e-9
        self._failsafe()
        desired = self._desired_velocity(obs)
        flying = nav.flying()
        force = self.controller.force(desired, obs.velocity, flying, dt_s)
        self.last_force = force
        charging = nav.charge_rate_per_s > 0
        if charging.any():
            self.battery.charge[charging] = np.minimum(self.battery.charge[charging]
                                                       + nav.charge_rate_per_s[charging] * dt_s, 1.0)
        charge = self.battery.drain(force, nav.powered & ~charging, dt_s)
        done = self.plan.done & ~self.never_done
        flags = (np.where(nav.powered, messages.POWERED, 0) | np.where(done, messages.PLAN_DONE, 0)
                 | np.where(nav.failsafe, messages.EMERGENCY, 0))
        transmissions: list[messages.UavMessage] = []
        if self.broadcaster.due(obs.sim_time_ns, obs.step_ns):
            senders = nav.powered & ~nav.collided
            transmissions = self.broadcaster.messages(senders, obs.tick, obs.sim_time_ns, obs.position,
                                                      obs.velocity, charge)
        transmissions += self._emergency_messages(obs)
        return Command(force.astype(np.float32), flags.astype(np.uint32), charge.astype(np.float32),
                       transmissions)

    def _failsafe(self) -> None:
        """Critical battery: return (or land) per COM_LOW_BAT_ACT, once; emergency charge: land."""
        nav, params = self.nav, self.params
        charge = self.battery.charge
        action = params.column("COM_LOW_BAT_ACT")
        live = nav.armed & nav.airborne & ~nav.collided
        critical = live & ~nav.failsafe & (charge <= params.column("BAT_CRIT_THR")) & (action > 0)
        for row in np.flatnonzero(critical):
            row = int(row)
            nav.failsafe[row] = True
            nav.driver[row] = Driver.OPERATOR
            if action[row] == 2:
                self.handler.land(row)
                what = "land"
            else:
                self.handler.return_to_launch(row)
                what = "return to launch"
            reason = f"battery critical ({charge[row]:.0%}): {what}"
            log.warning("uav %d: %s", self.fleet.ids[row], reason)
            self.emergencies.append((row, reason))
        emergency = live & nav.failsafe & (charge <= params.column("BAT_EMERGEN_THR")) & (action == 3) \
            & (nav.mode != Mode.LAND)
        for row in np.flatnonzero(emergency):
            self.handler.land(int(row))
            self.emergencies.append((int(row), f"battery emergency ({charge[row]:.0%}): land"))

    def _emergency_messages(self, obs: Observation) -> list[messages.UavMessage]:
        out = []
        for row, _reason in self.emergencies:
            self.broadcaster.sequence[row] += np.uint64(1)
            uid = int(self.fleet.ids[row])
            out.append(messages.UavMessage(
                msg_id=(uid << 32) | int(self.broadcaster.sequence[row]), kind=MESSAGE_EMERGENCY, sender=uid,
                receiver=0, tick=obs.tick, sim_time_ns=obs.sim_time_ns, position=messages.vec3(obs.position[row]),
                direction=messages.vec3(np.zeros(3)), speed_mps=float(np.linalg.norm(obs.velocity[row])),
                priority=int(self.fleet.priority[row]), battery=float(self.battery.charge[row])))
        self.emergency_notes += self.emergencies
        del self.emergency_notes[:-100]
        self.emergencies = []
        return out

    def _desired_velocity(self, obs: Observation) -> np.ndarray:
        """(N, 3) m/s: what guidance asks of each UAV in its mode (zero when idle)."""
        nav = self.nav
        g = self.gains.guidance
        desired = toward(obs.position, nav.target, nav.cruise_mps, g.approach_gain_per_s)
        land = nav.mode == Mode.LAND
        if land.any():
            desired[land] = landing(obs.position[land], nav.target[land], self.fleet.max_speed_mps[land], g)
        velocity = nav.mode == Mode.VELOCITY
        if velocity.any():
            desired[velocity] = nav.velocity_target[velocity]
        desired[~np.isin(nav.mode, POSITION_MODES) & ~land & ~velocity] = 0.0
        return desired


def _enum_name(enum: dict[int, object], value: int, prefix: str) -> str:
    entry = enum.get(value)
    name = getattr(entry, "name", None)
    return str(name).removeprefix(prefix) if name else str(value)
