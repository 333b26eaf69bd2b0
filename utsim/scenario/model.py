"""Frozen dataclasses of a loaded scenario, in the world frame (x east, y north, z up, metres)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING, Any

from utsim.geo import GeoOrigin
from utsim.scenario.values import GRAVITY_MPS2, Quat, Source, Vec

if TYPE_CHECKING:
    from utsim.scenario.actions import Action

@dataclass(frozen=True)
class UavType:
    """A UAV type of the catalogue; per-UAV `uavData` overrides make a modified copy."""

    name: str = "basicDrone"
    aircraft_type: str = "multirotor"
    mass_kg: float = 1.5
    height_m: float = 0.2
    radius_m: float = 0.3
    """Collision radius: half the largest horizontal dimension."""
    sensing_range_m: float = 20.0
    tx_range_m: float = 50.0
    max_speed_mps: float = 15.0
    max_elevation_m: float = 120.0
    max_thrust_per_weight: float = 2.5
    max_yaw_rate_dps: float = 90.0
    """How fast the vehicle turns its heading, degrees per second (the world's inner loop limits it)."""
    drag_n_per_mps: float = 0.3
    """Linear drag coefficient: drag force = -drag * velocity."""
    battery_wh: float = 100.0
    hover_power_w: float = 150.0
    """Electrical power drawn while hovering; drain scales with thrust over weight."""
    fuel_kg: float = 0.0
    """Fuel capacity, for fuel-powered types (0: electric)."""
    fuel_burn_kg_per_s: float = 0.0
    """Fuel burnt per second while hovering."""
    priority: int = 1
    processing_radius_m: float = 0.0
    """Radius within which the UAV processes received messages (0: no limit)."""
    processing_radius_per_mps: float = 0.0
    """Growth of the processing radius with speed, metres per (m/s): faster UAVs look farther."""
    sensor_range_m: float = 0.0
    """Range of the non-cooperative sensor an avoidance algorithm sees through (0: sensing_range_m)."""
    sensor_fov_deg: float = 360.0
    """Full field of view of that sensor, centred on the direction of flight (360: all around)."""
    sensor_noise_m: float = 0.0
    """Standard deviation of the sensor's position error, per axis, metres."""
    sensor_p_detect: float = 1.0
    """Probability that the sensor reports an object in range and view, per look."""

    @property
    def max_thrust_n(self) -> float:
        return self.max_thrust_per_weight * self.mass_kg * GRAVITY_MPS2

    def overridden(self, values: dict[str, Any]) -> UavType:
        return replace(self, **values)

    @classmethod
    def field_names(cls) -> dict[str, type]:
        """Numeric fields (the ones a catalogue entry or uavData may set), with their types."""
        return {f.name: type(getattr(cls(), f.name)) for f in fields(cls) if f.name not in ("name", "aircraft_type")}


@dataclass(frozen=True)
class Uav:
    id: int
    """1..N, in file order."""
    name: str
    type: UavType
    position: Vec
    rotation_deg: Vec
    """Unity Euler angles as written in the file."""
    actions: tuple[Action, ...]
    source: Source = field(compare=False)
    powered: bool = True

    @property
    def yaw_rad(self) -> float:
        """Heading about the world's up axis, counter-clockwise from east.

        Unity's yaw (rotation about y) turns its forward axis, +z (north), clockwise toward +x (east).
        """
        return math.pi / 2 - math.radians(self.rotation_deg[1])


@dataclass(frozen=True)
class PassiveObject:
    """An obstacle: a box, an upright cylinder or a sphere (Unity's primitive shapes and sizes)."""

    name: str
    shape: str
    """'Cube', 'Cylinder' or 'Sphere'."""
    position: Vec
    """Centre, metres."""
    half_extents: Vec
    """Half size along the object's own axes, metres (a cylinder: radius, radius, half height)."""
    rotation_deg: Vec
    """Unity Euler angles as written in the file."""
    orientation: Quat
    """The same rotation in the world frame."""
    source: Source = field(compare=False)
    waypoints: tuple[Vec, ...] = ()
    """Moving objects (birds): the loop of points the centre follows; empty for static objects."""
    speed_mps: float = 0.0

    @property
    def moving(self) -> bool:
        return bool(self.waypoints) and self.speed_mps > 0


@dataclass(frozen=True)
class Station:
    """A named landing and charging point."""

    name: str
    position: Vec
    """World frame, metres (z: the landing surface)."""
    charge_time_s: float
    """Time to recharge an empty battery to full."""
    source: Source = field(compare=False)


@dataclass(frozen=True)
class ScriptItem:
    """One scripted transmission of a radio site."""

    time_s: float
    kind: str
    """'request' (to one UAV, acknowledged) or 'broadcast' (an advisory to every UAV in range)."""
    text: str
    """The request's action (e.g. 'setAltitude 80') or the advisory's text."""
    source: Source = field(compare=False)
    target: int = 0
    """Requests: the id of the UAV asked."""


@dataclass(frozen=True)
class RadioSite:
    """A control ground station or a satellite: a fixed transmitter/receiver with a range.

    Sites take part in the medium like UAVs, with ids after the UAVs' (N+1, N+2, ... in file order).
    """

    name: str
    kind: str
    """'groundStation' or 'satellite'."""
    position: Vec
    range_m: float
    """Radio range of a ground station; footprint radius (on the ground) of a satellite."""
    source: Source = field(compare=False)
    id: int = 0
    script: tuple[ScriptItem, ...] = ()

    @property
    def radio_position(self) -> Vec:
        """Where the medium measures from: a satellite's footprint is centred on the ground below it."""
        return (self.position[0], self.position[1], 0.0) if self.kind == "satellite" else self.position


@dataclass(frozen=True)
class MessageRules:
    """When status-change messages go out and how requests are retried."""

    status_check_s: float = 0.2
    """How often each UAV compares its state with what it last reported."""
    altitude_change_m: float = 2.0
    direction_change_deg: float = 15.0
    speed_change_mps: float = 1.0
    status_min_interval_s: float = 1.0
    """At most one status message per UAV per interval."""
    request_timeout_s: float = 1.0
    """A request not acknowledged within this time is sent again."""
    request_retries: int = 3
    """Transmissions after the first before a request is given up."""


@dataclass(frozen=True)
class Malfunction:
    """An injected equipment malfunction: an emergency broadcast, then the response."""

    what: str
    response: str
    """'land', 'returnToLaunch' or 'continue'."""
    source: Source = field(compare=False)
    uav: int = 0
    """The UAV's id; 0: every UAV."""
    time_s: float | None = None
    """At this sim time; None: at random, `rate_per_h` per UAV per hour of sim time (seeded)."""
    rate_per_h: float = 0.0


@dataclass(frozen=True)
class Weather:
    wind_mps: Vec = (0.0, 0.0, 0.0)
    """Mean wind, world frame."""
    gust_mps: float = 0.0
    """Standard deviation of the gusts around the mean wind."""
    rain_mm_per_h: float = 0.0
    """Rain rate; the medium shortens radio range with it."""


ZONE_KINDS = ("no-fly", "restricted", "keep-in")
"""What a zone is: flights stay out of it, need leave to enter it, or stay inside it."""


@dataclass(frozen=True)
class Zone:
    """A volume of airspace: a prism over a polygon or a circle (world frame, metres) from `floor_m` to
    `ceiling_m` above the ground, active from `active_from_s` until `active_until_s` of sim time (None:
    from the start, to the end)."""

    name: str
    kind: str
    """One of ZONE_KINDS."""
    floor_m: float
    ceiling_m: float
    polygon: tuple[tuple[float, float], ...] = ()
    """(x east, y north) of its corners in order; empty for a circle."""
    centre: tuple[float, float] | None = None
    radius_m: float = 0.0
    active_from_s: float | None = None
    active_until_s: float | None = None
    source: Source = field(default=Source("", None), compare=False)
    dynamic: bool = False
    """A dynamic constraint (`publishedBy="uspace"`): the autopilots know it only once the U-space service
    publishes it, while it is active."""


@dataclass(frozen=True)
class Uspace:
    """The scenario's U-space service (`<uspace>` in `<airspace>`; uspace/, docs/uspace.md): its presence starts
    the service. With `authorisation` every UAV's flight waits, on the ground, for the service to approve its
    operational intent: the track of its plan, each piece of at most `piece_s` widened by `buffer_m` horizontally,
    `vertical_buffer_m` vertically and `time_buffer_s` before and after; a flight that cannot start within
    `max_delay_s` of asking is rejected. A UAV farther than `conformance_margin_m` outside its intent's volumes
    does not conform."""

    authorisation: bool = True
    buffer_m: float = 20.0
    vertical_buffer_m: float = 10.0
    time_buffer_s: float = 15.0
    max_delay_s: float = 900.0
    piece_s: float = 10.0
    conformance_margin_m: float = 0.0
    source: Source = field(default=Source("", None), compare=False)


@dataclass(frozen=True)
class Layer:
    """An altitude band for the flights whose heading lies in a sector: from `from_deg` clockwise to `to_deg`
    (degrees clockwise from north, 0 to 360; the sector may wrap through north)."""

    floor_m: float
    ceiling_m: float
    from_deg: float
    to_deg: float
    source: Source = field(default=Source("", None), compare=False)


@dataclass(frozen=True)
class Corridor:
    """A route of airspace: a polyline (world frame, metres) `width_m` wide, from `floor_m` to `ceiling_m`,
    flown from its first point to its last (`forward`) or both ways (`both`)."""

    name: str
    points: tuple[tuple[float, float], ...]
    width_m: float
    floor_m: float
    ceiling_m: float
    direction: str = "both"
    source: Source = field(default=Source("", None), compare=False)


GEOFENCE_ACTIONS = ("none", "warning", "hold", "return", "terminate", "land")
"""PX4's GF_ACTION values 0 to 5, by name."""


@dataclass(frozen=True)
class Airspace:
    """The scenario's `<airspace>`: its zones, altitude layers and corridors (utsim/scenario/airspace.py)."""

    zones: tuple[Zone, ...] = ()
    layers: tuple[Layer, ...] = ()
    corridors: tuple[Corridor, ...] = ()
    geofence: str = "hold"
    """What every vehicle does when it breaches its geofence (the no-fly and keep-in zones): one of
    GEOFENCE_ACTIONS, PX4's GF_ACTION by name (its default, hold); a ground station may set GF_ACTION after."""
    assign_layers: bool = False
    """Each leg of a flight cruises in the layer of its heading (agents.planning.airspace)."""
    remote_id: bool = False
    """Every UAV broadcasts its Remote ID at 1 Hz (agents.comms.remote_id)."""
    uspace: Uspace | None = None
    """The U-space service of the run; None: none."""


@dataclass(frozen=True)
class Separation:
    """The volumes and look-ahead of the world's safety metrics (docs/safety.md).

    A pair of airborne UAVs has lost separation while it is closer than `horizontal_m`
    horizontally and `vertical_m` vertically at once (centre to centre), a near mid-air
    collision (NMAC) while inside the smaller NMAC volume, and is in conflict while, at
    its current velocities, it would lose separation within `lookahead_s` (0: conflicts
    are not detected).
    """

    horizontal_m: float = 32.0
    """Metropolis 2's drone-to-drone minimum in its BlueSky simulations of Vienna (0.0172786 NM)."""
    vertical_m: float = 7.62
    """25 ft, Metropolis 2's vertical minimum."""
    nmac_horizontal_m: float = 10.0
    """A few body lengths of a small multirotor, a third of the horizontal minimum."""
    nmac_vertical_m: float = 4.57
    """15 ft, the vertical extent of the small-UAS NMAC (Weinert et al. 2018, ASTM F3442)."""
    lookahead_s: float = 15.0
    """The look-ahead of state-based conflict detection (BlueSky's is 300 s, for airliners)."""
    conflict_period_s: float = 1.0
    """How often conflicts are detected (BlueSky's asas_dt); losses of separation are found every physics step."""


@dataclass(frozen=True)
class Radio:
    """The communication medium's models (see medium/fading.py, congestion.py, latency.py)."""

    fading: str = "disk"
    """'disk' or 'logDistance'."""
    path_loss_exponent: float = 2.7
    shadowing_db: float = 4.0
    rain_db_per_km_per_mm_h: float = 0.5
    decode_rate_per_s: float = 0.0
    """Messages a receiver decodes per second of sim time (0: no limit); each control tick is a slot of
    round(rate * period) messages, at least one. A file's slotCapacity (messages per physics step, its
    meaning when every physics step was a slot) is read as slotCapacity / physicsStep per second."""
    latency_s: float = 0.0
    latency_per_km_s: float = 0.0

    def slot_capacity(self, period_s: float) -> int:
        """Messages a receiver decodes in one control period of `period_s` (0: no limit)."""
        if self.decode_rate_per_s <= 0:
            return 0
        return max(1, int(round(self.decode_rate_per_s * period_s)))


@dataclass(frozen=True)
class Area:
    """Bounds of the simulated sky, world frame; the ground is z = 0."""

    low: Vec
    high: Vec

    def contains(self, point: Vec) -> bool:
        return all(lo <= p <= hi for lo, p, hi in zip(self.low, point, self.high))


@dataclass(frozen=True)
class AlgorithmRef:
    """A sense-and-avoid or path-planning algorithm a scenario picks (``<avoidance>`` / ``<planner>``).

    Either `name` (registered under the entry-point group ``utsim.avoidance`` or ``utsim.planners``)
    or `file` (a Python file, relative to the scenario's folder) and `class_name` (what to take from it).
    """

    name: str = ""
    file: str = ""
    class_name: str = ""
    rate_hz: float = 0.0
    """How often the algorithm is called (0: its default)."""
    params: tuple[tuple[str, str], ...] = ()
    """Further attributes of the element, passed to the algorithm's factory as keyword arguments."""
    source: Source = field(default=Source("<default>", None), compare=False)

    def describe(self) -> str:
        return self.name or f"{self.file}:{self.class_name}"


DEFAULT_CONTROL_PERIOD_S = 0.1


def default_control_period_s(step_s: float) -> float:
    """The default control period for a physics step: the most whole steps within 0.1 s (at least one)."""
    return max(1, int(DEFAULT_CONTROL_PERIOD_S / step_s + 1e-9)) * step_s


def control_period_problem(period_s: float, step_s: float, shortest_period_s: float) -> str | None:
    """Why `period_s` cannot be the control period of a run whose physics step is `step_s` (None: it can).

    `shortest_period_s`: the scenario's shortest message period (periodic broadcasts, status checks).
    """
    if not period_s > 0:
        return f"the control period must be positive, got {period_s:g} s"
    steps = period_s / step_s
    if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
        return f"the control period {period_s:g} s is not a whole number of physics steps of {step_s:g} s"
    if period_s > shortest_period_s + 1e-9:
        return (f"the control period {period_s:g} s is longer than the scenario's shortest message period, "
                f"{shortest_period_s:g} s")
    return None


@dataclass(frozen=True)
class Scenario:
    path: str = field(compare=False)
    name: str = field(compare=False)
    uavs: tuple[Uav, ...]
    objects: tuple[PassiveObject, ...]
    periodic_period_s: float = 5.0
    step_s: float = 0.02
    """The physics step: the world integrates the vehicles, the wind and the moving objects this often."""
    control_period_s: float = 0.1
    """The exchange: one state frame, one AgentStep per host, one medium delivery per period (a whole
    number of physics steps; see `default_control_period_s`)."""
    seed: int = 0
    origin: GeoOrigin = field(default_factory=GeoOrigin)
    stations: tuple[Station, ...] = ()
    radio_sites: tuple[RadioSite, ...] = ()
    messages: MessageRules = field(default_factory=MessageRules)
    malfunctions: tuple[Malfunction, ...] = ()
    weather: Weather = field(default_factory=Weather)
    radio: Radio = field(default_factory=Radio)
    separation: Separation = field(default_factory=Separation)
    airspace: Airspace = field(default_factory=Airspace)
    area: Area | None = None
    """None: unbounded."""
    uav_types: tuple[UavType, ...] = ()
    """The catalogue the scenario was read with (referenced or built in)."""
    extras: dict[str, str] = field(default_factory=dict)
    avoidance: AlgorithmRef | None = None
    """The sense-and-avoid algorithm of the agents (None: none)."""
    planner: AlgorithmRef | None = None
    """The path planner of moves that would cross an obstacle (None: fly straight)."""
    dynamics: AlgorithmRef | None = None
    """The vehicles' model (world.flight.VehicleDynamics); None: the built-in point mass."""

    def with_control_period(self, period_s: float | None, what: str = "--control-period",
                            line: int | None = None) -> Scenario:
        """This scenario with its control period set to `period_s` (None: as it is); ScenarioError if it cannot be.

        `what` and `line` say where the period was given (a flag, or an element of the file).
        """
        if period_s is None:
            return self
        problem = control_period_problem(period_s, self.step_s, self.shortest_message_period_s)
        if problem:
            from utsim.errors import ScenarioError
            raise ScenarioError(self.path, line, f"{what} {period_s:g}: {problem}")
        return replace(self, control_period_s=round(period_s / self.step_s) * self.step_s)

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return max(1, int(round(self.control_period_s / self.step_s)))

    @property
    def shortest_message_period_s(self) -> float:
        """The shortest period at which UAVs send or check what to send (periodic broadcasts, status checks)."""
        return min(self.periodic_period_s, self.messages.status_check_s)

    def station(self, name: str) -> Station | None:
        return next((s for s in self.stations if s.name == name), None)

    def uav(self, uav_id: int) -> Uav:
        return self.uavs[uav_id - 1]

    def site(self, site_id: int) -> RadioSite:
        return self.radio_sites[site_id - len(self.uavs) - 1]
