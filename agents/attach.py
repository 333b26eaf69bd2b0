"""Giving a host's autopilots the scenario's sense-and-avoid algorithm and path planner."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from agents.autopilot import Autopilots
from agents.avoidance.runner import AvoidanceRunner
from agents.core.airframes import owned_uavs
from agents.planning.route import Routes
from utsim.plugins import AVOIDANCE_GROUP, PLANNER_GROUP, load
from utsim.scenario import Scenario
from utsim.scenario.model import AlgorithmRef
from utsim.scenario.values import Source

log = logging.getLogger(__name__)


def attach(autopilots: Autopilots, scenario: Scenario, scenario_dir: str | Path | None = None, seed: int = 0,
           avoid: str | None = None) -> None:
    """Set `autopilots.avoidance` and `.routes` from the scenario (`avoid`: a name overriding its <avoidance>).

    `none` attaches nothing (a zero correction needs no call). Raises ScenarioError naming the
    scenario line when an algorithm cannot be found or made.
    """
    ref = scenario.avoidance
    if avoid and (ref is None or ref.name != avoid):
        ref = AlgorithmRef(name=avoid, source=Source("--avoid", None))
    uavs = sorted(owned_uavs(scenario, [int(i) for i in autopilots.ids]), key=lambda u: u.id)
    if ref is not None and ref.name != "none":
        algorithm = load(ref, AVOIDANCE_GROUP, scenario_dir)
        autopilots.avoidance = AvoidanceRunner(algorithm, uavs, ref.describe(), ref.rate_hz, scenario.objects,
                                               scenario.uavs, seed)
        log.info("sense-and-avoid: %s at %.3g Hz", ref.describe(), 1e9 / autopilots.avoidance.period_ns)
    air = scenario.airspace
    if scenario.planner is not None or air.assign_layers:
        planner = load(scenario.planner, PLANNER_GROUP, scenario_dir) if scenario.planner is not None else None
        name = scenario.planner.describe() if scenario.planner is not None else "layers"
        autopilots.routes = Routes(planner, scenario.objects, np.array([u.type.radius_m for u in uavs]),
                                   [u.name for u in uavs], name, air)
        log.info("path planning: %s%s", name, ", each leg in its heading's layer" if air.assign_layers else "")
