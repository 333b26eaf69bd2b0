"""The factors a study may vary: a registry of name -> what one value changes (docs/studies.md lists them).

Each factor checks a value of the study file (`value`) and changes the case's scenario
(`scenario`: a small function of the scenario and the value), or is an argument of the
study's generator (`generator_argument`), or both (`seed`); `run_option` is the `utsim run`
option the value is also passed as. A value the scenario cannot take raises ValueRejected;
the plan names the study file's line and key.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Generic, TypeVar

from cli.studies import values
from cli.studies.values import ValueRejected
from utsim.errors import ScenarioError
from utsim.scenario import Scenario, SetSpeed
from utsim.scenario.model import AlgorithmRef, Uspace
from utsim.scenario.values import Source

V = TypeVar("V", int, float, str)
STUDY_SOURCE = Source("<study>", None)
NO_PLANNER = "none"
"""The `planner` value that flies every move straight (no planner), as a scenario without <planner>."""


@dataclass(frozen=True)
class Factor(Generic[V]):
    value: Callable[[object], V]
    """The study file's value, checked, in its canonical type."""
    scenario: Callable[[Scenario, V], Scenario] | None = None
    """What the value changes in the case's scenario (None: nothing beyond the generator's argument)."""
    generator_argument: bool = False
    """Also (or only) the study generator's argument of the factor's name; a file scenario has none."""
    run_option: str | None = None
    """The `utsim run` option the value is passed as too."""


def _avoidance_names() -> list[str]:
    from utsim.plugins import AVOIDANCE_GROUP, names

    return names(AVOIDANCE_GROUP)


def _planner_names() -> list[str]:
    from utsim.plugins import PLANNER_GROUP, names

    return [NO_PLANNER, *names(PLANNER_GROUP)]


def _seed(scenario: Scenario, seed: int) -> Scenario:
    return replace(scenario, seed=seed)


def _avoid(scenario: Scenario, name: str) -> Scenario:
    return replace(scenario, avoidance=AlgorithmRef(name=name, source=STUDY_SOURCE))


def _planner(scenario: Scenario, name: str) -> Scenario:
    return replace(scenario, planner=None if name == NO_PLANNER else AlgorithmRef(name=name, source=STUDY_SOURCE))


USPACE_VALUES = ("none", "required")


def _uspace(scenario: Scenario, value: str) -> Scenario:
    """`none`: no U-space service (and none of the zones only it publishes); `required`: flights need its
    authorisation (the scenario's own <uspace> settings kept, if it has one)."""
    air = scenario.airspace
    if value == "none":
        return replace(scenario, airspace=replace(air, uspace=None, zones=tuple(z for z in air.zones if not z.dynamic)))
    rules = air.uspace if air.uspace is not None else Uspace(source=STUDY_SOURCE)
    return replace(scenario, airspace=replace(air, uspace=replace(rules, authorisation=True)))


def _cruise_speed(scenario: Scenario, speed_mps: float) -> Scenario:
    """Every setSpeed of every UAV's plan flies `speed_mps` instead (a UAV without one keeps its default)."""
    fleet = []
    for uav in scenario.uavs:
        if speed_mps > uav.type.max_speed_mps and any(isinstance(a, SetSpeed) for a in uav.actions):
            raise ValueRejected(f"{uav.name} ({uav.type.name}) flies at most {uav.type.max_speed_mps:g} m/s")
        actions = tuple(SetSpeed(f"setSpeed {speed_mps:g}", a.source, speed_mps) if isinstance(a, SetSpeed) else a
                        for a in uav.actions)
        fleet.append(replace(uav, actions=actions))
    return replace(scenario, uavs=tuple(fleet))


def _sensing_range(scenario: Scenario, range_m: float) -> Scenario:
    """Every UAV type's sensing range (the catalogue's entries and each UAV's own type)."""
    return replace(scenario, uavs=tuple(replace(u, type=replace(u.type, sensing_range_m=range_m)) for u in scenario.uavs),
                   uav_types=tuple(replace(t, sensing_range_m=range_m) for t in scenario.uav_types))


def _control_period(scenario: Scenario, period_s: float) -> Scenario:
    try:
        return scenario.with_control_period(period_s, "control_period_s")
    except ScenarioError as exc:
        raise ValueRejected(exc.what.removeprefix(f"control_period_s {period_s:g}: ")) from None


def _radio(name: str) -> Callable[[Scenario, Any], Scenario]:
    def apply(scenario: Scenario, value: Any) -> Scenario:
        return replace(scenario, radio=replace(scenario.radio, **{name: value}))

    return apply


def _separation(name: str) -> Callable[[Scenario, float], Scenario]:
    def apply(scenario: Scenario, value: float) -> Scenario:
        return replace(scenario, separation=replace(scenario.separation, **{name: value}))

    return apply


FACTORS: dict[str, Factor[Any]] = {
    "uavs": Factor(values.count, generator_argument=True),
    "seed": Factor(values.seed, _seed, generator_argument=True, run_option="--seed"),
    "avoid": Factor(values.one_of(_avoidance_names, "sense-and-avoid algorithm"), _avoid),
    "planner": Factor(values.one_of(_planner_names, "path planner"), _planner),
    "uspace": Factor(values.one_of(lambda: USPACE_VALUES, "U-space setting"), _uspace),
    "cruise_speed_mps": Factor(values.positive, _cruise_speed),
    "altitude_m": Factor(values.positive, generator_argument=True),
    "control_period_s": Factor(values.positive, _control_period),
    "sensing_range_m": Factor(values.positive, _sensing_range),
    "fading": Factor(values.one_of(lambda: ("disk", "logDistance"), "fading model"), _radio("fading")),
    "path_loss_exponent": Factor(values.positive, _radio("path_loss_exponent")),
    "shadowing_db": Factor(values.non_negative, _radio("shadowing_db")),
    "decode_rate_per_s": Factor(values.non_negative, _radio("decode_rate_per_s")),
    "latency_s": Factor(values.non_negative, _radio("latency_s")),
    "separation_horizontal_m": Factor(values.positive, _separation("horizontal_m")),
    "separation_vertical_m": Factor(values.positive, _separation("vertical_m")),
    "nmac_horizontal_m": Factor(values.positive, _separation("nmac_horizontal_m")),
    "nmac_vertical_m": Factor(values.positive, _separation("nmac_vertical_m")),
    "lookahead_s": Factor(values.non_negative, _separation("lookahead_s")),
}

SEPARATION_FACTORS = ("separation_horizontal_m", "separation_vertical_m", "nmac_horizontal_m", "nmac_vertical_m")


def separation_problem(scenario: Scenario) -> str | None:
    """Why the case's separation minima cannot be (None: they can): the NMAC volume lies inside the separation one,
    as the scenario loader requires. Checked once every factor is applied, whatever their order."""
    sep = scenario.separation
    for small, large, a, b in (("nmac_horizontal_m", "separation_horizontal_m", sep.nmac_horizontal_m, sep.horizontal_m),
                               ("nmac_vertical_m", "separation_vertical_m", sep.nmac_vertical_m, sep.vertical_m)):
        if a > b:
            return f"{small} {a:g} m is larger than {large} {b:g} m: the NMAC volume lies inside the separation one"
    return None
