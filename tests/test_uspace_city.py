"""The city of deliveries under U-space (utsim/scenario/city.py, `utsim generate city`) and the study that
compares separation management in it (scenarios/uspace/study.toml, the `uspace` factor)."""

from __future__ import annotations

import csv
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from helpers.commands import utsim

from cli.studies.cases import build, plan
from cli.studies.factors import FACTORS
from cli.studies.study_file import read_study
from utsim.scenario import Land, Move, TakeOff, Wait, load
from utsim.scenario.airspace import plan_warnings
from utsim.scenario.city import MIN_TRIP_M, city_scenario
from utsim.scenario.model import Zone

ROOT = Path(__file__).resolve().parent.parent


def inside_building(point: np.ndarray, scenario_objects: tuple) -> bool:
    return any(abs(point[0] - o.position[0]) <= o.half_extents[0] and abs(point[1] - o.position[1]) <= o.half_extents[1]
               for o in scenario_objects)


def test_the_city_flies_every_delivery_on_streets_around_its_no_fly_zones(tmp_path: Path) -> None:
    out = tmp_path / "city.xml"
    done = utsim(["generate", "city", "--uavs", "200", "--seed", "4", "--out", str(out)])
    assert done.returncode == 0, done.stderr
    scenario = load(out)
    assert len(scenario.uavs) == 200 and len(scenario.objects) > 40
    air = scenario.airspace
    assert sorted(z.name for z in air.zones) == ["airport", "hospital"] and all(z.kind == "no-fly" for z in air.zones)
    assert len(air.layers) == 4 and air.assign_layers and len(air.corridors) == 2
    assert air.uspace is not None and air.uspace.authorisation
    assert plan_warnings(scenario) == []  # no leg crosses a no-fly zone, and each keeps 20 m from one (a fence
    for craft in scenario.uavs:          # that predicts its braking holds a UAV that flies close)
        points = np.array([craft.position[:2], *(a.target[:2] for a in craft.actions if isinstance(a, Move))])
        for zone in air.zones:
            centre = np.array(zone.centre)
            for a, b in zip(points[:-1], points[1:]):
                t = np.clip((centre - a) @ (b - a) / max(float((b - a) @ (b - a)), 1e-9), 0.0, 1.0)
                assert np.linalg.norm(a + t * (b - a) - centre) >= zone.radius_m + 20.0, (craft.name, zone.name)
    starts = np.array([u.position for u in scenario.uavs])
    goals = np.array([u.actions[-2].target for u in scenario.uavs])  # type: ignore[attr-defined]
    ends = np.vstack([starts[:, :2], goals[:, :2]])  # nobody lands on a UAV waiting, or on another's place
    gaps = np.linalg.norm(ends[:, None] - ends[None, :], axis=2) + np.eye(len(ends)) * 1e9
    assert (starts[:, 2] == 0).all() and gaps.min() >= 10.0
    for craft in scenario.uavs:
        kinds = [type(a) for a in craft.actions]
        assert kinds[-3:] == [Move, Move, Land][-3:] or kinds[-2:] == [Move, Land]
        assert TakeOff in kinds and (Wait in kinds or craft.actions[1].__class__ is TakeOff)
        goal = np.array(craft.actions[-2].target[:2])  # type: ignore[attr-defined]
        assert np.linalg.norm(goal - starts[craft.id - 1, :2]) >= MIN_TRIP_M
        assert not inside_building(starts[craft.id - 1], scenario.objects) and not inside_building(goal,
                                                                                                   scenario.objects)
        assert all(math.dist(goal, z.centre) > z.radius_m for z in air.zones)  # type: ignore[arg-type]
    assert city_scenario(200, 4) == city_scenario(200, 4) != city_scenario(200, 5)  # the seed makes the city


def test_the_uspace_factor_adds_or_removes_the_service() -> None:
    base = city_scenario(5, 1)
    crane = Zone("crane", "no-fly", 0.0, 50.0, centre=(0.0, 0.0), radius_m=5.0, dynamic=True)
    with_crane = replace(base, airspace=replace(base.airspace, zones=(*base.airspace.zones, crane)))
    off = FACTORS["uspace"].scenario(with_crane, "none")  # type: ignore[misc]
    assert off.airspace.uspace is None and "crane" not in [z.name for z in off.airspace.zones]
    on = FACTORS["uspace"].scenario(off, "required")  # type: ignore[misc]
    assert on.airspace.uspace is not None and on.airspace.uspace.authorisation
    kept = FACTORS["uspace"].scenario(base, "required")  # type: ignore[misc]
    assert kept.airspace.uspace == base.airspace.uspace  # the scenario's own buffers stay


def test_the_shipped_study_compares_the_four_managements_over_three_cities() -> None:
    study = plan(read_study(ROOT / "scenarios" / "uspace" / "study.toml"))
    managements = {(dict(c.values)["uspace"], dict(c.values)["avoid"]) for c in study.cases}
    assert managements == {("none", "none"), ("none", "mvp"), ("required", "none"), ("required", "mvp")}
    assert len(study.cases) == 12 and len(build(study.study, study.cases[0].values).uavs) == 1000


SMALL = """\
[study]
name = "small-city"

[scenario]
generator = "city"
uavs = 8
area_m = 800
blocks = 4
departures_s = 5

[factors]
uspace = ["none", "required"]
seed = [2]
"""


def test_a_small_city_study_reports_the_delays_of_the_flights_it_authorised(tmp_path: Path) -> None:
    (tmp_path / "study.toml").write_text(SMALL)
    done = utsim(["study", "run", str(tmp_path / "study.toml"), "--out", str(tmp_path / "out"), "--jobs", "2"],
                 timeout_s=300)
    assert done.returncode == 0, done.stderr
    with open(tmp_path / "out" / "results.csv", newline="") as stream:
        rows = {r["uspace"]: r for r in csv.DictReader(stream)}
    free, managed = rows["none"], rows["required"]
    assert free["flights_authorised"] == "" and int(managed["flights_authorised"]) == 8
    assert int(managed["flights_rejected"]) == 0 and float(managed["delay_mean_s"]) >= 0
    assert int(free["finished"]) == int(managed["finished"]) == 8 and int(managed["nonconforming"]) == 0


def test_the_flight_time_runs_from_the_take_off_to_the_plan_s_end_over_every_move(tmp_path: Path) -> None:
    """A delivery that waits 10 s (for its departure, or its authorisation), flies 100 m then 50 m at 10 m/s in
    30 s: its overhead is 30 / 15, whatever it waited."""
    from cli.studies.metrics import flight_times
    from recorder.mcap_file import McapRecording
    from utsim.messages import EventBatch
    from utsim.proto.utsim_pb2 import EVENT_PLAN_DONE, EVENT_TOOK_OFF, Event
    from utsim.scenario import loads

    xml = (ROOT / "tests" / "data" / "uspace.xml").read_bytes()
    scenario = loads(xml.replace(b"<string>move x60 y20 z0</string>", b"<string>move x40 y20 z0</string>"
                                 b"<string>move x40 y20 z50</string>"), "two-legs.xml")
    path = tmp_path / "run.mcap"
    recording = McapRecording.create(path)
    for at_s, kind in ((10.0, EVENT_TOOK_OFF), (40.0, EVENT_PLAN_DONE)):
        batch = EventBatch(tick=int(at_s * 10), sim_time_ns=int(at_s * 1e9), events=[Event(kind=kind, uav=1)])
        recording.write("utsim/r/world/events", "utsim.v1.EventBatch", int(at_s * 1e9), 0, batch.SerializeToString())
    recording.finish()
    got = flight_times(path, scenario)
    a = scenario.uavs[0]
    assert a.position == (-60.0, 0.0, 0.0) and got["finished"] == 1  # (-60, 0) -> (40, 0) -> (40, 50) at 20 m
    legs = math.dist(a.position, (40.0, 0.0, 20.0)) + 50.0
    assert got["flight_time_overhead"] == pytest.approx(30.0 / (legs / 10.0), abs=1e-4)
