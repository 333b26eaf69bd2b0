"""The vehicles' model as a plug-in (world.flight.VehicleDynamics): a scenario's <dynamics> replaces the point mass.

tests/data/kinematic.py: each flying UAV moves at its velocity setpoint at once, times `scale`
(no inertia, no inner loop), so where it is after a period is a closed form.
"""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import numpy as np
import pytest
from helpers.commands import rid, utsim

from utsim.errors import ScenarioError
from utsim.messages import MOTORS, POWERED
from utsim.scenario import load
from world.core import Simulation
from world.fleet import Fleet
from world.flight import Flight
from world.scene import Scene

DATA = Path(__file__).parent / "data"


def scenario_with(tmp_path: Path, dynamics: str) -> Path:
    shutil.copy(DATA / "kinematic.py", tmp_path / "kinematic.py")
    path = tmp_path / "kinematic.xml"
    path.write_text(f"""<?xml version="1.0" encoding="utf-8"?>
<ArrayOfObjectState xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
  <environment>
    {dynamics}
  </environment>
  <objectState xsi:type="uavObjectState">
    <position><x>0</x><y>10</y><z>0</z></position>
    <scale><x>1</x><y>1</y><z>1</z></scale><rotation><x>0</x><y>0</y><z>0</z></rotation>
    <name>k</name><prefabName>basicDrone</prefabName>
    <cmdList><string>setSpeed 5</string><string>move x40 y10 z0</string></cmdList>
  </objectState>
</ArrayOfObjectState>
""")
    return path


def test_the_scenarios_dynamics_plug_in_flies_the_fleet_with_its_parameters(tmp_path: Path) -> None:
    scenario = load(scenario_with(tmp_path, '<dynamics file="kinematic.py" class="Kinematic" scale="0.5"/>'))
    fleet = Fleet.from_scenario(scenario)
    scene = Scene(scenario.objects, inflate_m=float(fleet.radius_m.max()))
    try:
        sim = Simulation(scenario, fleet, scene, 0)
        assert type(sim.flight).__name__ == "Kinematic" and sim.flight.scale == 0.5  # type: ignore[attr-defined]
        fleet.apply_commands(np.array([0]), np.array([[4.0, 0.0, 0.0]]), np.zeros(1),
                             np.array([POWERED | MOTORS], np.uint32), np.ones(1))
        path = sim.flight.fly(5)
        assert np.allclose(path.position[-1, 0], [5 * 0.02 * 4.0 * 0.5, 0.0, 10.0])
        assert path.position.shape == (6, 1, 3) and path.moving.tolist() == [True]
    finally:
        scene.close()
    plain = load(scenario_with(tmp_path, ""))
    assert plain.dynamics is None
    fleet = Fleet.from_scenario(plain)
    scene = Scene(plain.objects, inflate_m=0.3)
    try:
        assert isinstance(Simulation(plain, fleet, scene, 0).flight, Flight)  # the built-in point mass
    finally:
        scene.close()


def test_a_dynamics_plug_in_without_fly_or_of_no_known_name_is_a_line_naming_the_scenario(tmp_path: Path) -> None:
    path = scenario_with(tmp_path, '<dynamics file="kinematic.py" class="NoFly"/>')
    scenario = load(path)
    fleet = Fleet.from_scenario(scenario)
    scene = Scene(scenario.objects, inflate_m=0.3)
    try:
        with pytest.raises(ScenarioError, match=r"kinematic\.xml:4: .*no fly method.*VehicleDynamics"):
            Simulation(scenario, fleet, scene, 0)
        unknown = load(scenario_with(tmp_path, '<dynamics name="fixedWingOfNobody"/>'))
        with pytest.raises(ScenarioError, match=r"unknown algorithm 'fixedWingOfNobody'.*pointMass"):
            Simulation(unknown, Fleet.from_scenario(unknown), scene, 0)
    finally:
        scene.close()


def test_utsim_run_flies_the_scenarios_dynamics(tmp_path: Path, no_orphans: list[str]) -> None:
    """With the kinematic model the UAV is at cruise from its first period (the point mass takes seconds)."""
    no_orphans.append(rid("kinematic"))
    path = scenario_with(tmp_path, '<dynamics file="kinematic.py" class="Kinematic"/>')
    done = utsim(["run", str(path), "--out", str(tmp_path / "run"), "--until", "6", "--run-id", rid("kinematic")])
    assert done.returncode == 0, done.stderr
    logs = utsim(["logs", str(tmp_path / "run" / "run.mcap"), "--out", str(tmp_path / "logs")])
    assert logs.returncode == 0, logs.stderr
    with open(tmp_path / "logs" / "trajectories.csv", newline="") as stream:
        rows = {float(r["time_s"]): r for r in csv.DictReader(stream)}
    assert float(rows[1.0]["vx_mps"]) == pytest.approx(5.0, abs=0.01)
    assert float(rows[2.0]["x_m"]) - float(rows[1.0]["x_m"]) == pytest.approx(5.0, abs=0.01)
