"""The control period: one exchange per period, the vehicles' inner loop and collisions at every physics step.

Without zenoh: the world's vehicles (world.flight) and collision tests (world.collisions), as the
world runs them between two frames, and the scenario's <controlPeriod> as the loader reads it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers.commands import ROOT, utsim

from utsim.errors import ScenarioError
from utsim.messages import MOTORS, POWERED
from utsim.neighbours import NeighbourList
from utsim.scenario import Uav, UavType, loads
from utsim.scenario.values import Source
from world import collisions
from world.fleet import Fleet
from world.flight import Flight
from world.scene import Scene

DT_S = 0.02
SOURCE = Source("test", None)


def head_on(gap_m: float, speed_mps: float) -> Fleet:
    """Two UAVs `gap_m` apart along x at 30 m, flying at each other at `speed_mps`, holding that speed."""
    kind = UavType(max_speed_mps=speed_mps)
    uavs = [Uav(1, "west", kind, (-gap_m / 2, 0.0, 30.0), (0.0, 0.0, 0.0), (), SOURCE),
            Uav(2, "east", kind, (gap_m / 2, 0.0, 30.0), (0.0, 0.0, 0.0), (), SOURCE)]
    fleet = Fleet.of(uavs)
    fleet.velocity[:] = [[speed_mps, 0.0, 0.0], [-speed_mps, 0.0, 0.0]]
    fleet.apply_commands(np.arange(2), fleet.velocity.copy(), np.zeros(2), np.full(2, POWERED | MOTORS, np.uint32),
                         np.ones(2, np.float32))
    return fleet


def test_a_collision_between_two_frames_is_found_and_stamped_with_its_physics_step() -> None:
    # 2 m apart closing at 30 m/s: the 0.6 m contact comes 1.4 m later, 0.047 s in, in the third step
    fleet = head_on(2.0, 15.0)
    path = Flight(fleet, DT_S).fly(5)  # one 0.1 s control period
    end_gap = float(np.linalg.norm(path.position[-1, 0] - path.position[-1, 1]))
    assert end_gap > 0.6  # at the frame they have passed through each other: a test at frames alone misses it
    near = NeighbourList(20.0, 6.0, 0.6)
    pairs = near.contact_candidates(path.position, np.arange(2))
    with Scene((), inflate_m=0.3) as scene:
        hits = collisions.detect(scene, fleet.names, fleet.radius_m, path, pairs)
    assert [(h.row, h.other, h.step) for h in hits] == [(0, "east", 2), (1, "west", 2)]
    # what the world stamps on the event: the end of that physics step, 0.06 s into the period
    assert (hits[0].step + 1) * DT_S == pytest.approx(0.06)


def test_pairs_that_stay_apart_along_the_whole_period_do_not_collide() -> None:
    fleet = head_on(2.0, 15.0)
    fleet.position[1, 1] = 0.7  # offset sideways by more than the two radii: they pass, never touch
    path = Flight(fleet, DT_S).fly(5)
    with Scene((), inflate_m=0.3) as scene:
        assert collisions.detect(scene, fleet.names, fleet.radius_m, path) == []


def test_a_uav_collides_once_at_its_first_hit_and_later_pairs_do_not_count() -> None:
    """West meets east in step 2; a third UAV that west's path would have reached later is not hit by it."""
    fleet = head_on(2.0, 15.0)
    third = Fleet.of([Uav(3, "beyond", UavType(), (2.0, 0.3, 30.0), (0.0, 0.0, 0.0), (), SOURCE)])
    for name in ("ids", "mass_kg", "drag_n_per_mps", "radius_m", "position", "velocity", "force", "status", "battery",
                 "max_thrust_n", "yaw_rad", "max_yaw_rate_rps", "setpoint_mps", "yaw_setpoint_rad", "thrust_mean_n"):
        setattr(fleet, name, np.concatenate([getattr(fleet, name), getattr(third, name)]))
    fleet.ids = np.arange(1, 4, dtype=np.uint32)
    fleet.names = ("west", "east", "beyond")
    path = Flight(fleet, DT_S).fly(5)
    with Scene((), inflate_m=0.3) as scene:
        hits = collisions.detect(scene, fleet.names, fleet.radius_m, path)
    assert [(h.row, h.other) for h in hits] == [(0, "east"), (1, "west")]


def scenario(period: str | None, step: str = "0.02", periodic: str = "5") -> bytes:
    control = f"<controlPeriod>{period}</controlPeriod>" if period is not None else ""
    return f"""<?xml version="1.0" encoding="utf-8"?>
<ArrayOfObjectState xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
  <environment>
    <periodicMessagePeriod>{periodic}</periodicMessagePeriod>
    <physicsStep>{step}</physicsStep>
    {control}
  </environment>
  <objectState xsi:type="uavObjectState">
    <position><x>0</x><y>10</y><z>0</z></position>
    <scale><x>1</x><y>1</y><z>1</z></scale>
    <rotation><x>0</x><y>0</y><z>0</z></rotation>
    <name>drone 1</name>
    <prefabName>basicDrone</prefabName>
    <cmdList><string>move x10 y10 z0</string></cmdList>
  </objectState>
</ArrayOfObjectState>""".encode()


@pytest.mark.parametrize("period, step, expected_s", [
    (None, "0.02", 0.1),    # the default: 0.1 s
    (None, "0.03", 0.09),   # the most whole steps within 0.1 s
    (None, "0.25", 0.25),   # a step longer than 0.1 s: one step
    ("0.2", "0.02", 0.2),
    ("0.02", "0.02", 0.02),
])
def test_the_control_period_is_a_whole_number_of_physics_steps(period: str | None, step: str,
                                                               expected_s: float) -> None:
    s = loads(scenario(period, step), "period.xml")
    assert s.control_period_s == pytest.approx(expected_s)
    assert s.substeps * s.step_s == pytest.approx(s.control_period_s)


@pytest.mark.parametrize("period, why", [
    ("0", "must be positive"),
    ("-0.1", "must be positive"),
    ("0.05", "not a whole number of physics steps of 0.02 s"),
    ("6", "longer than the scenario's shortest message period, 0.2 s"),
    ("nan", "controlPeriod"),
])
def test_a_bad_control_period_is_one_error_naming_its_line(period: str, why: str) -> None:
    with pytest.raises(ScenarioError) as caught:
        loads(scenario(period), "period.xml")
    assert caught.value.line == 6 and why in str(caught.value)


def test_an_override_of_the_control_period_is_checked_as_the_file_is() -> None:
    s = loads(scenario(None), "period.xml")
    assert s.with_control_period(0.04).control_period_s == pytest.approx(0.04)
    with pytest.raises(ScenarioError, match="--control-period 0.03: the control period 0.03 s is not a whole number"):
        s.with_control_period(0.03)


@pytest.mark.parametrize("period, why", [
    ("0.03", "is not a whole number of physics steps of 0.02 s"),
    ("-1", "must be positive"),
    ("10", "longer than the scenario's shortest message period"),
])
def test_utsim_run_refuses_a_bad_control_period_in_one_line_before_starting_anything(
        period: str, why: str, tmp_path: Path) -> None:
    out = tmp_path / "run"
    result = utsim(["run", str(ROOT / "scenarios" / "paper" / "basic.xml"), "--out", str(out),
                    "--control-period", period])
    assert result.returncode == 2
    line, = result.stderr.strip().splitlines()
    assert f"--control-period {float(period):g}" in line and why in line
    assert not out.exists()  # no process started, nothing written
