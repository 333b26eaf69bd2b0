"""The autopilots of one host: one vectorized step per control tick, no zenoh in sight.

These are the navigator and commander of each vehicle (as PX4's): the velocity
controller that turns their setpoints into thrust is the vehicle's inner loop, in the
world (world.control), which runs it at every physics step.

Per tick: the end of every UAV's running command is checked at once; per-UAV Python
runs only for the rows whose command just ended (the command handler goes on with
the command's next leg, then the plan or the mission issues the next command);
guidance turns each UAV's mode and target into a velocity and heading setpoint, the
battery drains by the thrust the world reports for the last period (or charges at a
station), the battery failsafe fires where the charge is critical, the offboard loss
failsafe where a ground station's setpoints stopped (agents.safety.offboard), and the
periodic broadcast goes out when due.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
from pymavlink.dialects.v20 import common as mav

from agents.comms.announce import Announcements
from agents.comms.broadcast import PeriodicBroadcaster
from agents.comms.received import ReceivedTable
from agents.comms.remote_id import RemoteId
from agents.comms.requests import Answers, Radio, ack_message, comply, message
from agents.comms.rows import Observation, lookup
from agents.comms.sites import RadioSites
from agents.comms.status import StatusChanges
from agents.core.airframes import Airframes, owned_uavs
from agents.core.battery import Battery
from agents.core.commands import CommandHandler
from agents.core.guidance import GuidanceGains, desired_velocity, heading
from agents.core.mission import Missions
from agents.core.nav import DISARMED_BY_CRASH, Driver, Mode, Nav, Until
from agents.core.params import INDEX, Params
from agents.core.plan import DEFAULT_CRUISE_MPS, Plan
from agents.errors import AgentError
from agents.planning.authorisation import FlightAuthorisation, constraints_of
from agents.planning.authorisation import flags as awaiting_flags
from agents.safety import offboard
from agents.safety.autodisarm import AutoDisarm
from agents.safety.failsafe import battery_failsafe
from agents.safety.geofence import Fence, Geofence
from agents.safety.malfunction import Malfunctions
from utsim import messages
from utsim.clock import s_to_ns
from utsim.geo import GeoOrigin
from utsim.proto.utsim_pb2 import MESSAGE_EMERGENCY, MESSAGE_REQUEST, MESSAGE_STATUS
from utsim.scenario import Scenario, Uav
from utsim.scenario.model import GEOFENCE_ACTIONS, Airspace, Malfunction, MessageRules, Station, Zone

if TYPE_CHECKING:
    from agents.avoidance.runner import AvoidanceRunner
    from agents.planning.route import Routes

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Gains:
    """Every tunable of the autopilots."""

    guidance: GuidanceGains = field(default_factory=GuidanceGains)


@dataclass(frozen=True)
class AgentRadio:
    """How the autopilots talk: message rules, injected malfunctions, the sites they run, names for events."""

    rules: MessageRules = field(default_factory=MessageRules)
    malfunctions: tuple[Malfunction, ...] = ()
    seed: int = 0
    sensing_range_m: np.ndarray | None = None
    """(N,) metres per row, for status-change detections (None: each UAV type's)."""
    sites: RadioSites | None = None
    names: Mapping[int, str] = field(default_factory=dict)
    uav_count: int | None = None
    """UAVs in the run (ids above are radio sites, not traffic); None: unknown."""


@dataclass
class Command:
    """What the host answers for one tick, rows in id order."""

    velocity: np.ndarray  # (N, 3) float32 m/s, world frame: the setpoint of the world's inner loop
    flags: np.ndarray     # (N,) uint32 bits of messages.AGENT_FLAGS (MOTORS: the inner loop flies it)
    battery: np.ndarray   # (N,) float32 charge 0..1
    transmissions: messages.Transmissions
    yaw: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    """(N,) float32 radians: the heading setpoint, counterclockwise from east."""
    intents: list[messages.OperationalIntent] = field(default_factory=list)
    """Operational intents submitted (or ended) this tick, for the U-space service."""


class Autopilots:
    """N simulated autopilots flying their UTSim plans, rows sorted by UAV id."""

    def __init__(self, fleet: Airframes, actions: Sequence[Sequence[object]], powered: np.ndarray,
                 periodic_period_ns: int, gains: Gains = Gains(), origin: GeoOrigin = GeoOrigin(),
                 stations: Sequence[Station] = (), radio: AgentRadio | None = None,
                 airspace: Airspace = Airspace()) -> None:
        self.fleet = fleet
        self.gains = gains
        self.nav = Nav(fleet, powered, np.full(fleet.size, DEFAULT_CRUISE_MPS))
        self.params = Params(fleet.size, fleet.ids.astype(float), DEFAULT_CRUISE_MPS)
        self.battery = Battery(fleet)
        self.handler = CommandHandler(self.nav, self.params, self.battery, origin, stations)
        self.plan = Plan(self.handler, actions)  # type: ignore[arg-type]
        self.missions = Missions(self.handler)
        self.broadcaster = PeriodicBroadcaster(fleet, periodic_period_ns)
        self.remote_id = RemoteId(fleet, self.broadcaster) if airspace.remote_id else None
        """Broadcast Remote ID at 1 Hz (agents.comms.remote_id), when the scenario asks for it."""
        self.received = ReceivedTable(fleet.ids, (radio or AgentRadio()).uav_count, keeps_traffic=False)
        """Counts what each UAV heard; keeps the traffic once sense-and-avoid needs it (`avoidance` is set)."""
        self.never_done = self.nav.attended
        """(N,) rows that never report PLAN_DONE (vehicles a ground station may fly)."""
        self.auto_disarm = AutoDisarm(self.nav, self.params, self.handler)
        self.params.values[:, INDEX["GF_ACTION"]] = GEOFENCE_ACTIONS.index(airspace.geofence)
        self._origin = origin
        self._static_zones = tuple(z for z in airspace.zones if not z.dynamic)
        self.constraints: tuple[Zone, ...] = ()
        """The U-space service's dynamic constraints in force (agents.planning.authorisation), for the fence and the planner."""
        self.geofence = Geofence(self.handler, Fence.of_airspace(self._static_zones, origin))
        """Each vehicle's geofence (agents.safety.geofence): the scenario's zones (and the U-space service's
        constraints) until a ground station uploads one."""
        rules = airspace.uspace
        self.authorisation = FlightAuthorisation(self.plan, rules, gains.guidance,
                                                 airspace.layers if airspace.assign_layers else ()) \
            if rules is not None and rules.authorisation else None
        """Flights wait for the U-space service's approval (agents.planning.authorisation); None: they need none."""
        self.handler.arming_check = self.geofence.arming_refused
        self.handler.notify = lambda row, severity, text: self.notices.append((row, severity, text))
        self.emergencies: list[tuple[int, str]] = []
        """(row, reason) of emergencies not yet transmitted."""
        self.notices: deque[tuple[int, int, str]] = deque(maxlen=100)
        """(row, MAV_SEVERITY, text) for the MAVLink side's STATUSTEXT (which empties it), the last 100:
        emergencies once transmitted, the offboard loss failsafe's switches, and (agents.comms.announce)
        arming, disarming, takeoff, landing, return and the end of a mission."""
        self.announcements = Announcements(self.nav, self.missions.finished)
        self.started = False
        radio = radio or AgentRadio()
        sensing = radio.sensing_range_m if radio.sensing_range_m is not None else np.full(fleet.size, 20.0)
        self.status = StatusChanges(fleet, radio.rules, sensing)
        self.malfunctions = Malfunctions(fleet.ids, radio.malfunctions, radio.seed)
        self.sites = radio.sites
        """The ground stations and satellites this host runs (None: none)."""
        self.names = dict(radio.names)
        """Every UAV's and site's name by id, for events."""
        self.answers = Answers()
        self._requests: list[tuple[int, messages.UavMessage]] = []
        """(row, request) heard since the last tick, answered at the next."""
        self.events: list[messages.Event] = []
        """Emergencies raised and requests answered since the host last drained them."""
        self._avoidance: AvoidanceRunner | None = None
        self.routes: Routes | None = None
        """Path planning (agents.planning): moves that would cross an obstacle fly waypoints; None: straight."""

    @classmethod
    def for_scenario(cls, scenario: Scenario, ids: Sequence[int] | np.ndarray,
                     gains: Gains = Gains(), seed: int | None = None, site_ids: Sequence[int] = ()) -> Autopilots:
        """Autopilots for the UAVs `ids` of `scenario` (and the radio sites `site_ids`); AgentError on an unknown id."""
        names = {u.id: u.name for u in scenario.uavs} | {s.id: s.name for s in scenario.radio_sites}
        wanted = {int(i) for i in site_ids}
        unknown = wanted - {s.id for s in scenario.radio_sites}
        if unknown:
            raise AgentError(f"scenario {scenario.name!r} has no radio site with id {sorted(unknown)}")
        sites = RadioSites([s for s in scenario.radio_sites if s.id in wanted], scenario.messages, names) \
            if wanted else None
        owned = owned_uavs(scenario, [int(i) for i in ids])
        radio = AgentRadio(scenario.messages, scenario.malfunctions, scenario.seed if seed is None else int(seed),
                           np.array([u.type.sensing_range_m for u in owned]), sites, names, len(scenario.uavs))
        return cls.for_uavs(owned, s_to_ns(scenario.periodic_period_s), gains, scenario.origin, scenario.stations,
                            radio, scenario.airspace)

    @classmethod
    def for_uavs(cls, uavs: Sequence[Uav], periodic_period_ns: int, gains: Gains = Gains(),
                 origin: GeoOrigin = GeoOrigin(), stations: Sequence[Station] = (),
                 radio: AgentRadio | None = None, airspace: Airspace = Airspace()) -> Autopilots:
        """Autopilots for `uavs` (any order: rows come out sorted by id; `radio` rows as given, in id order)."""
        ordered = sorted(uavs, key=lambda u: u.id)
        fleet = Airframes.of(ordered)
        if radio is not None and radio.sensing_range_m is None:
            radio = replace(radio, sensing_range_m=np.array([u.type.sensing_range_m for u in ordered]))
        return cls(fleet, [u.actions for u in ordered], np.array([u.powered for u in ordered], dtype=bool),
                   periodic_period_ns, gains, origin, stations, radio, airspace)

    @property
    def site_ids(self) -> np.ndarray:
        """(S,) uint32 ids of the radio sites this host runs."""
        return self.sites.ids if self.sites is not None else np.zeros(0, np.uint32)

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
        out += self.events
        self.events = []
        if self.sites is not None:
            out += self.sites.drain_events()
        for source in (self.routes, self.avoidance):
            if source is not None:
                out += source.drain_events()
        return out

    @property
    def avoidance(self) -> AvoidanceRunner | None:
        """Sense-and-avoid (agents.avoidance): corrects the desired velocity; None: none."""
        return self._avoidance

    @avoidance.setter
    def avoidance(self, runner: AvoidanceRunner | None) -> None:
        self._avoidance = runner
        if runner is not None:  # it reads the traffic each UAV heard: keep it from now on
            self.received.keeps_traffic = True

    def receive(self, batch: messages.DeliveryBatch) -> None:
        """Take in messages the medium delivered to this host's UAVs (and sites)."""
        if batch.receivers.size == 0:
            return
        self.received.add(batch)
        kind = batch.messages.kind[batch.message_index]  # (D,) per delivery
        if self.sites is not None:
            self.sites.receive(batch, kind)
        asked = np.flatnonzero(kind == MESSAGE_REQUEST)
        if not asked.size:
            return
        rows, found = lookup(self.fleet.ids, batch.receivers[asked].astype(np.uint32))
        for i, row in zip(asked[found].tolist(), rows[found].tolist()):
            msg = batch.messages[int(batch.message_index[i])]
            if msg.receiver == batch.receivers[i]:
                self._requests.append((row, msg))

    def take_uspace(self, step: messages.UspaceStep) -> None:
        """The U-space service's answer: its decisions on this host's flights, the constraints in force."""
        if self.authorisation is not None:
            self.authorisation.take(step)
        constraints = constraints_of(step)
        if constraints != self.constraints:
            self.constraints = constraints
            self.geofence.shared = Fence.of_airspace((*self._static_zones, *constraints), self._origin)
            if self.routes is not None:
                self.routes.constraints = constraints

    def observe(self, obs: Observation) -> None:
        """Take in where the UAVs are; on the first call, start every plan."""
        nav = self.nav
        hit = ((obs.status & messages.COLLIDED) != 0) & ~nav.collided
        for row in np.flatnonzero(hit).tolist():
            log.info("uav %d collided: stops its plan", self.fleet.ids[row])
        nav.collided |= hit
        nav.mode[hit] = Mode.IDLE
        nav.until[hit] = Until.NOTHING
        nav.disarmed_by[hit & nav.armed] = DISARMED_BY_CRASH
        nav.armed[hit] = False
        nav.observe(obs.position, obs.velocity, obs.status, obs.sim_time_ns, obs.yaw, obs.thrust)
        if not self.started:
            self.started = True
            nav.target[:] = obs.position
            nav.home[:] = obs.position
            nav.home[:, 2] = np.where(nav.airborne, 0.0, obs.position[:, 2])
            nav.armed[:] = nav.powered & nav.airborne & ~nav.collided
            nav.mode[:] = np.where(nav.armed, Mode.HOLD, Mode.IDLE)
            for row in np.flatnonzero(nav.attended & ~nav.collided).tolist():
                self.plan.show_as_mission(row)
            for row in np.flatnonzero(~nav.collided).tolist():
                self.plan.advance(row)
            return
        for row in np.flatnonzero(nav.ended()).tolist():
            if not self.handler.finish(row):
                continue
            if nav.driver[row] == Driver.PLAN:
                self.plan.advance(row)
            elif nav.driver[row] == Driver.MISSION:
                self.missions.advance(row)

    def step(self, obs: Observation) -> Command:
        """The answer to one tick: setpoints, flags, battery and transmissions."""
        self.observe(obs)
        nav = self.nav
        dt_s = obs.step_ns * 1e-9
        charging = nav.charge_rate_per_s > 0
        if charging.any():
            self.battery.charge[charging] = np.minimum(self.battery.charge[charging]
                                                       + nav.charge_rate_per_s[charging] * dt_s, 1.0)
        charge = self.battery.drain(obs.thrust, nav.powered & ~charging, dt_s)  # what the last period used
        self._failsafe()
        self._offboard_loss()
        self.notices.extend(self.geofence.check(obs.sim_time_ns))
        self._strike(obs.sim_time_ns)
        intents: list[messages.OperationalIntent] = []
        if self.authorisation is not None:
            self.authorisation.step(obs.sim_time_ns / 1e9)
            self.notices.extend(self.authorisation.notices)
            self.authorisation.notices.clear()
            intents = self.authorisation.drain()
        desired = self._desired_velocity(obs)
        flying = nav.flying()
        desired[~flying] = 0.0
        yaw = heading(desired, nav.yaw_target, obs.yaw)
        landed_in_emergency = (nav.failsafe | self.geofence.took) & (nav.mode == Mode.IDLE) & ~nav.airborne
        done = (self.plan.done | landed_in_emergency) & ~self.never_done
        flags = (np.where(nav.powered, messages.POWERED, 0) | np.where(done, messages.PLAN_DONE, 0)
                 | np.where(nav.failsafe, messages.EMERGENCY, 0) | np.where(flying, messages.MOTORS, 0)
                 | np.where(self.never_done, messages.ATTENDED, 0) | awaiting_flags(self.authorisation, nav.size))
        sent: list[messages.Transmissions] = []
        if self.broadcaster.due(obs.sim_time_ns, obs.step_ns):
            senders = nav.powered & ~nav.collided
            sent.append(self.broadcaster.messages(senders, obs.tick, obs.sim_time_ns, obs.position, obs.velocity,
                                                  charge))
        if self.remote_id is not None and self.remote_id.due(obs.sim_time_ns, obs.step_ns):
            sent.append(self.remote_id.messages(nav.powered & ~nav.collided, obs.tick, obs.sim_time_ns, obs.position,
                                                obs.velocity, charge, nav.home))
        sent.append(self._status_messages(obs, charge))
        one_by_one = self._emergency_messages(obs) + self._answers(obs)
        if self.sites is not None:
            one_by_one += self.sites.step(obs.tick, obs.sim_time_ns)
        if one_by_one:
            sent.append(messages.Transmissions.of(one_by_one))
        if self.never_done.any():  # vehicles with a MAVLink endpoint: what changed, as STATUSTEXT
            self.auto_disarm.check(obs.sim_time_ns)
            self.notices.extend(self.announcements.check(np.flatnonzero(self.never_done)))
        return Command(desired.astype(np.float32), flags.astype(np.uint32), charge.astype(np.float32),
                       messages.Transmissions.concatenate(sent), yaw.astype(np.float32), intents)

    def _failsafe(self) -> None:
        """Critical battery: return (or land) per COM_LOW_BAT_ACT, once; emergency charge: land."""
        self.emergencies += battery_failsafe(self.handler, self.battery.charge)

    def _offboard_loss(self) -> None:
        """OFFBOARD without a ground station's setpoint for COM_OF_LOSS_T: the COM_OBL_RC_ACT mode, and a notice."""
        for row in offboard.lost(self.handler).tolist():
            self.notices.append((row, *offboard.leave(self.handler, row)))

    def _strike(self, now_ns: int) -> None:
        """Injected malfunctions whose time has come: an emergency, then the scenario's response."""
        self.emergencies += self.malfunctions.strike(now_ns, self.handler)

    def _status_messages(self, obs: Observation, charge: np.ndarray) -> messages.Transmissions:
        rows, texts = self.status.check(obs)
        if rows.size == 0:
            return messages.Transmissions.empty()
        senders = np.zeros(self.fleet.size, bool)
        senders[rows] = True
        out = self.broadcaster.messages(senders, obs.tick, obs.sim_time_ns, obs.position, obs.velocity, charge,
                                        MESSAGE_STATUS)
        if len(texts) != len(out):
            raise AgentError(f"{len(texts)} status texts for {len(out)} status messages")
        out.text[:] = texts  # rows come ascending, as the messages do
        return out

    def _answers(self, obs: Observation) -> list[messages.UavMessage]:
        """One acknowledgement per request heard; a request is acted on the first time only."""
        out = []
        requests, self._requests = self._requests, []
        for row, request in requests:
            uid = int(self.fleet.ids[row])
            if not self.nav.powered[row] or self.nav.collided[row]:
                continue  # cannot transmit: the sender will retry, then give up
            known = self.answers.known(uid, request)
            if known is None:
                known = comply(self.handler, self.plan, row, request, self._name(request.sender))
                self.answers.record(uid, request, *known)
                self.events.append(messages.Event(
                    kind=messages.EventKind.EVENT_COMMAND, uav=uid, uav_name=self._name(uid),
                    other=self._name(request.sender),
                    detail=f"request {request.text}: {'accepted' if known[0] else 'refused: ' + known[1]}",
                    position=messages.vec3(obs.position[row])))
            self.broadcaster.sequence[row] += np.uint64(1)
            radio = Radio(uid, obs.position[row], obs.velocity[row], int(self.fleet.priority[row]),
                          float(self.battery.charge[row]))
            out.append(ack_message(radio, (uid << 32) | int(self.broadcaster.sequence[row]), request, known[0],
                                   known[1], obs.tick, obs.sim_time_ns))
        return out

    def _name(self, uid: int) -> str:
        return self.names.get(int(uid), str(uid))

    def _emergency_messages(self, obs: Observation) -> list[messages.UavMessage]:
        out = []
        for row, reason in self.emergencies:
            uid = int(self.fleet.ids[row])
            self.events.append(messages.Event(kind=messages.EventKind.EVENT_EMERGENCY, uav=uid,
                                              uav_name=self._name(uid), detail=reason,
                                              position=messages.vec3(obs.position[row])))
            self.broadcaster.sequence[row] += np.uint64(1)
            radio = Radio(uid, obs.position[row], obs.velocity[row], int(self.fleet.priority[row]),
                          float(self.battery.charge[row]))
            out.append(message(MESSAGE_EMERGENCY, radio, (uid << 32) | int(self.broadcaster.sequence[row]), obs.tick,
                               obs.sim_time_ns, text=reason))
        self.notices.extend((row, mav.MAV_SEVERITY_CRITICAL, reason) for row, reason in self.emergencies)
        self.emergencies = []
        return out

    def _desired_velocity(self, obs: Observation) -> np.ndarray:
        """(N, 3) m/s: what guidance asks of each UAV in its mode (zero when idle), along its planned route and
        corrected by sense-and-avoid."""
        nav = self.nav
        if self.routes is not None:
            self.routes.update(nav)
        desired = desired_velocity(nav, obs.position, obs.velocity, obs.hold_lead_s, self.gains.guidance)
        if self.avoidance is not None:
            desired = self.avoidance.correct(desired, obs.position, obs.velocity, nav, self.received,
                                             obs.sim_time_ns)
        return desired


def _enum_name(enum: dict[int, object], value: int, prefix: str) -> str:
    entry = enum.get(value)
    name = getattr(entry, "name", None)
    return str(name).removeprefix(prefix) if name else str(value)
