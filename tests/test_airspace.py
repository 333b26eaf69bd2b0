"""`<airspace>` in a scenario: zones, altitude layers and corridors read into the world frame, written back,
every impossible one a one-line FILE:LINE error, `utsim check` warning of plans that cross a no-fly zone; the
world's entries into and exits from the zones, and what the summary and the logs make of them."""

from __future__ import annotations

import csv
import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from helpers.commands import rid, utsim

from utsim.errors import ScenarioError
from utsim.scenario import dumps, load, loads
from utsim.scenario.airspace import inside_polygon, layer_for, polygon_area, segment_enters, self_intersection
from utsim.scenario.model import Airspace, Corridor, Layer, Uspace, Zone
from world.airspace import ZoneMonitor

HEAD = b"""<?xml version="1.0" encoding="utf-8"?>
<ArrayOfObjectState xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
  <environment>
    <area><min><x>-500</x><y>0</y><z>-500</z></min><max><x>500</x><y>150</y><z>500</z></max></area>
    <airspace>
"""
TAIL = b"""
    </airspace>
  </environment>
  <objectState xsi:type="uavObjectState">
    <position><x>-200</x><y>50</y><z>0</z></position>
    <scale><x>1</x><y>1</y><z>1</z></scale>
    <rotation><x>0</x><y>0</y><z>0</z></rotation>
    <name>drone 1</name>
    <prefabName>basicDrone</prefabName>
    <cmdList>
      <string>setSpeed 5</string>
      <string>move x200 y50 z0</string>
      <string>move x200 y50 z300</string>
    </cmdList>
  </objectState>
</ArrayOfObjectState>
"""
HOSPITAL = b"""      <zone name="hospital" kind="no-fly" floor="0" ceiling="120" from="60" until="600">
        <point x="-50" z="-50"/><point x="50" z="-50"/><point x="50" z="50"/><point x="-50" z="50"/>
      </zone>"""
AIRSPACE = HOSPITAL + b"""
      <zone name="stadium" kind="restricted" floor="0" ceiling="80"><circle x="300" z="300" radius="40"/></zone>
      <layer floor="30" ceiling="40" fromHeading="0" toHeading="180"/>
      <layer floor="40" ceiling="50" fromHeading="180" toHeading="360"/>
      <corridor name="east" width="20" floor="50" ceiling="60" direction="forward">
        <point x="-400" z="100"/><point x="400" z="100"/>
      </corridor>"""


def scenario_bytes(body: bytes) -> bytes:
    return HEAD + body + TAIL


def test_the_airspace_is_read_into_the_world_frame_and_written_back() -> None:
    scenario = loads(scenario_bytes(AIRSPACE), "city.xml")
    hospital, stadium = scenario.airspace.zones
    assert hospital == Zone("hospital", "no-fly", 0.0, 120.0, ((-50, -50), (50, -50), (50, 50), (-50, 50)),
                            active_from_s=60.0, active_until_s=600.0)
    assert stadium == Zone("stadium", "restricted", 0.0, 80.0, centre=(300.0, 300.0), radius_m=40.0)
    assert scenario.airspace.layers == (Layer(30.0, 40.0, 0.0, 180.0), Layer(40.0, 50.0, 180.0, 0.0))
    assert scenario.airspace.corridors == (Corridor("east", ((-400, 100), (400, 100)), 20.0, 50.0, 60.0, "forward"),)
    assert hospital.source.line == 6  # where it was written, for the errors and warnings that name it
    assert loads(dumps(scenario), "again.xml") == scenario
    assert loads(scenario_bytes(b""), "none.xml").airspace == Airspace()
    served = loads(scenario_bytes(b'<uspace buffer="12" timeBuffer="4" authorisation="none"/>\n<zone name="crane" '
                                  b'kind="no-fly" floor="0" ceiling="50" publishedBy="uspace">'
                                  b'<circle x="0" z="0" radius="4"/></zone>'), "served.xml")
    rules = served.airspace.uspace
    assert rules is not None and (rules.buffer_m, rules.time_buffer_s, rules.authorisation) == (12.0, 4.0, False)
    assert rules.vertical_buffer_m == Uspace().vertical_buffer_m and served.airspace.zones[0].dynamic
    assert loads(dumps(served), "again.xml") == served


def _line_of(data: bytes, marker: bytes) -> int:
    return data[: data.index(marker)].count(b"\n") + 1


# (the <airspace> body, text on the line the error must name, words the message must hold)
MALFORMED = [
    (b'<zone name="z" kind="no-fly" floor="50" ceiling="50"><circle x="0" z="0" radius="9"/></zone>',
     b'<zone name="z"', "its floor 50 m is not below its ceiling 50 m"),
    (b'<zone name="z" kind="no-fly" floor="0" ceiling="50" from="90" until="30">'
     b'<circle x="0" z="0" radius="9"/></zone>', b'<zone name="z"', "active from 90 s until 30 s is no time"),
    (b'<zone name="bow" kind="no-fly" floor="0" ceiling="50">\n<point x="0" z="0"/>\n<point x="10" z="10"/>\n'
     b'<point x="10" z="0"/>\n<point x="0" z="10"/></zone>', b'<point x="10" z="0"/>',
     "zone 'bow': its polygon crosses itself (edge 1 and edge 3)"),
    (b'<zone name="flat" kind="no-fly" floor="0" ceiling="50"><point x="0" z="0"/><point x="5" z="5"/>'
     b'<point x="10" z="10"/></zone>', b'<zone name="flat"', "its polygon has no area"),
    (b'<zone name="z" kind="no-fly" floor="0" ceiling="50"><point x="0" z="0"/><point x="5" z="5"/></zone>',
     b'<zone name="z"', "Expected is ( point )"),
    (b'<zone name="z" kind="nofly" floor="0" ceiling="50"><circle x="0" z="0" radius="9"/></zone>',
     b'<zone name="z"', "enumeration"),
    (b'<zone name="z" kind="no-fly" floor="0" ceiling="50"><circle x="0" z="0" radius="0"/></zone>',
     b"<circle", "minExclusive"),
    (b'<zone name="z" kind="no-fly" floor="0" ceiling="50"><circle x="0" z="0" radius="4"/></zone>\n'
     b'<corridor name="z" width="5" floor="10" ceiling="20"><point x="0" z="0"/><point x="9" z="0"/></corridor>',
     b'<corridor name="z"', "'z' is already the name of the zone or corridor at line"),
    (b'<layer floor="30" ceiling="40" fromHeading="0" toHeading="90"/>\n'
     b'<layer floor="40" ceiling="50" fromHeading="45" toHeading="180"/>', b'fromHeading="45"',
     "both take heading 45 degrees"),
    (b'<layer floor="30" ceiling="40" fromHeading="90" toHeading="90"/>', b"<layer", "make no sector"),
    (b'<layer floor="30" ceiling="40" fromHeading="0" toHeading="400"/>', b"<layer", "maxInclusive"),
    (b'<corridor name="far" width="20" floor="50" ceiling="60">\n<point x="0" z="0"/>\n<point x="900" z="0"/>'
     b"</corridor>", b'<point x="900"', "corridor 'far': (900, 0) from 50 to 60 m is outside the area"),
    (b'<corridor name="high" width="20" floor="140" ceiling="160"><point x="0" z="0"/><point x="9" z="0"/>'
     b"</corridor>", b'<corridor name="high"', "from 140 to 160 m is outside the area"),
    (b'<corridor name="c" width="20" floor="10" ceiling="20">\n<point x="0" z="0"/>\n<point x="0" z="0"/>'
     b"</corridor>", b'<point x="0" z="0"/></corridor>', "point 2 repeats point 1"),
    (b'<corridor name="c" width="20" floor="10" ceiling="20" direction="up"><point x="0" z="0"/>'
     b'<point x="9" z="0"/></corridor>', b"<corridor", "enumeration"),
    (b'<ceiling height="9"/>', b"<ceiling", "not expected"),
    (b'<uspace buffer="10"/>\n<uspace buffer="20"/>', b'<uspace buffer="20"', "a second <uspace>"),
    (b'<uspace authorisation="maybe"/>', b"<uspace", "enumeration"),
    (b'<uspace timeBuffer="-5"/>', b"<uspace", "minInclusive"),
    (b'<zone name="crane" kind="no-fly" floor="0" ceiling="50" publishedBy="uspace"><circle x="0" z="0" radius="4"/>'
     b"</zone>", b'<zone name="crane"', "zone 'crane' is published by the U-space service, and the airspace has no"),
]


@pytest.mark.parametrize("body, marker, message", MALFORMED)
def test_an_impossible_airspace_is_one_line_naming_the_file_and_line(body: bytes, marker: bytes, message: str,
                                                                   tmp_path: Path) -> None:
    data = scenario_bytes(body)
    path = tmp_path / "bad.xml"
    path.write_bytes(data)
    with pytest.raises(ScenarioError, match=re.escape(message)) as info:
        load(path)
    assert info.value.line == _line_of(data, marker), str(info.value)
    assert str(info.value).startswith(f"{path}:{info.value.line}: ") and "\n" not in str(info.value)


def test_utsim_check_warns_of_each_leg_that_crosses_a_no_fly_zone(tmp_path: Path) -> None:
    path = tmp_path / "city.xml"
    data = scenario_bytes(AIRSPACE)
    path.write_bytes(data)
    done = utsim(["check", str(path)], timeout_s=60)
    assert done.returncode == 0, done.stderr
    assert "airspace: 2 zones (1 no-fly, 1 restricted), 2 layers, 1 corridor" in done.stdout
    warnings = [line for line in done.stderr.splitlines() if "no-fly" in line]
    # the first leg flies through the hospital; the second (north along x = 200) passes it and the stadium is
    # only restricted
    move, zone = _line_of(data, b"move x200 y50 z0"), _line_of(data, b'<zone name="hospital"')
    assert warnings == [f"warning: {path}: line {move}: drone 1's 'move x200 y50 z0' crosses no-fly zone "
                        f"'hospital' (active from 60 s until 600 s), declared at line {zone}"]
    above = scenario_bytes(HOSPITAL.replace(b'ceiling="120"', b'ceiling="40"'))
    path.write_bytes(above)
    assert "no-fly" not in utsim(["check", str(path)], timeout_s=60).stderr  # the leg flies over it at 50 m


def test_the_plane_geometry_in_closed_form() -> None:
    square = ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0))
    assert polygon_area(square) == 100.0 and polygon_area(square[::-1]) == -100.0
    assert self_intersection(square) is None
    assert self_intersection(((0.0, 0.0), (10.0, 10.0), (10.0, 0.0), (0.0, 10.0))) == (0, 2)
    assert inside_polygon((5.0, 5.0), square) and not inside_polygon((15.0, 5.0), square)
    zone = Zone("z", "no-fly", 0.0, 10.0, square)
    assert segment_enters(zone, (-5.0, 5.0), (15.0, 5.0))          # straight through
    assert segment_enters(zone, (5.0, 5.0), (50.0, 50.0))          # from inside
    assert not segment_enters(zone, (-5.0, 15.0), (15.0, 15.0))    # along, outside
    circle = Zone("c", "no-fly", 0.0, 10.0, centre=(0.0, 0.0), radius_m=5.0)
    assert segment_enters(circle, (-10.0, 4.9), (10.0, 4.9)) and not segment_enters(circle, (-10.0, 5.1), (10.0, 5.1))
    layers = (Layer(30.0, 40.0, 0.0, 180.0), Layer(40.0, 50.0, 180.0, 0.0))
    assert layer_for(90.0, layers) == layers[0] and layer_for(270.0, layers) == layers[1]
    assert layer_for(360.0, layers) == layers[0] and layer_for(180.0, layers) == layers[1]  # [from, to)
    assert layer_for(90.0, (Layer(30.0, 40.0, 315.0, 45.0),)) is None                      # a wrapping sector
    assert layer_for(10.0, (Layer(30.0, 40.0, 315.0, 45.0),)) is not None


# --- the world sees the zones ----------------------------------------------------------------------------------

STEP_NS = 20_000_000


def _fly(zones: tuple[Zone, ...], start: np.ndarray, velocity: np.ndarray, seconds: float,
         airborne: bool = True) -> list[tuple[float, int, int, bool, str]]:
    """(time s, row, zone, entered, why) of every change of straight flights fed to the monitor period by period."""
    monitor = ZoneMonitor(zones, len(start), STEP_NS)
    out = []
    for period in range(round(seconds / 0.1)):
        t = (period * 5 + np.arange(6)) * 0.02
        path = start[None] + t[:, None, None] * velocity[None]
        counted = np.full((5, len(start)), airborne)
        for c in monitor.along(path, counted, period * 5 * STEP_NS):
            out.append(((period * 5 + c.step + 1) * 0.02, c.row, c.zone, c.entered, c.why))
    out += [(seconds, c.row, c.zone, c.entered, c.why) for c in monitor.finish()]
    return out


def test_a_uav_crossing_a_zone_enters_and_leaves_at_the_closed_form_times_within_a_physics_step() -> None:
    """From x = -100 at 5 m/s through a 20 m square from x = -10 to 10: in over (90 / 5, 110 / 5] = 18 s to 22 s;
    through a 10 m circle at x = 100: 38 s to 42 s; one UAV above the ceiling never enters."""
    square = Zone("square", "no-fly", 0.0, 60.0, ((-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 10.0)))
    circle = Zone("circle", "restricted", 0.0, 60.0, centre=(100.0, 0.0), radius_m=10.0)
    start = np.array([[-100.0, 0.0, 50.0], [-100.0, 0.0, 70.0]])
    changes = _fly((square, circle), start, np.array([[5.0, 0.0, 0.0], [5.0, 0.0, 0.0]]), 50.0)
    assert [(row, zone, entered) for _, row, zone, entered, _ in changes] == [
        (0, 0, True), (0, 0, False), (0, 1, True), (0, 1, False)]
    for (t, *_), exact in zip(changes, (18.0, 22.0, 38.0, 42.0)):
        assert exact <= t <= exact + 0.02 + 1e-9


def test_a_zone_counts_only_in_its_window_and_a_stay_open_at_the_end_ends_with_the_run() -> None:
    zone = Zone("later", "no-fly", 0.0, 60.0, ((-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 10.0)),
                active_from_s=2.0, active_until_s=4.0)
    changes = _fly((zone,), np.array([[0.0, 0.0, 50.0]]), np.zeros((1, 3)), 5.0)  # hovering inside it
    assert [(round(t, 2), entered, why) for t, _, _, entered, why in changes] == [
        (2.0, True, ""), (4.0, False, "the zone closed")]
    assert [why for *_, why in _fly((replace(zone, active_until_s=None),), np.array([[0.0, 0.0, 50.0]]),
                                    np.zeros((1, 3)), 5.0)] == ["", "the run ended"]
    assert _fly((zone,), np.array([[0.0, 0.0, 50.0]]), np.zeros((1, 3)), 5.0, airborne=False) == []  # on the ground


def test_a_run_through_a_no_fly_zone_is_an_infringement_in_its_summary_logs_and_uav_log(
        tmp_path: Path, no_orphans: list[str]) -> None:
    no_orphans.append(rid("zones"))
    always = HOSPITAL.replace(b' from="60" until="600"', b"")
    path = tmp_path / "through.xml"
    path.write_bytes(scenario_bytes(always).replace(b"<airspace>", b'<airspace geofence="none">'))  # no fence
    done = utsim(["run", str(path), "--out", str(tmp_path / "run"), "--until", "60", "--run-id", rid("zones")])
    assert done.returncode == 0, done.stderr
    safety = json.loads((tmp_path / "run" / "summary.json").read_text())["safety"]
    assert (safety["infringements"], safety["no_fly_entries"]) == (1, 1)
    logs = utsim(["logs", str(tmp_path / "run" / "run.mcap"), "--out", str(tmp_path / "logs")])
    assert logs.returncode == 0, logs.stderr
    with open(tmp_path / "logs" / "zones.csv", newline="") as stream:
        [stay] = list(csv.DictReader(stream))
    assert (stay["uav"], stay["zone"], stay["kind"], stay["why_left"]) == ("drone 1", "hospital", "no-fly", "")
    # 100 m across at about 5 m/s once at cruise: about 20 s inside
    assert 19.0 < float(stay["duration_s"]) < 21.0 and safety["no_fly_time_s"] == pytest.approx(
        float(stay["duration_s"]), abs=0.01)
    with open(tmp_path / "logs" / "uav" / "drone 1.csv", newline="") as stream:
        events = [(r["event"], r["other"]) for r in csv.DictReader(stream) if r["event"].startswith("zone")]
    assert events == [("zone_entered", "hospital"), ("zone_left", "hospital")]


def test_the_recordings_scene_holds_each_zone_as_its_prism_and_each_corridor_as_its_line() -> None:
    """Foxglove's 3-D panel: the floor and ceiling outlines of each zone, the edges between, coloured by kind."""
    import math as m

    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    from utsim.foxglove import CIRCLE_SIDES, SCENE_STATIC, VisualLayer

    scenario = load(Path(__file__).resolve().parents[1] / "scenarios" / "airspace" / "zones.xml")
    [static] = [v for v in VisualLayer(scenario).static(0) if v.topic == SCENE_STATIC]
    update = SceneUpdate.FromString(static.data)
    entities = {e.id: e for e in update.entities}
    assert {"zone/hospital", "zone/stadium", "corridor/east"} <= set(entities)
    floor, ceiling, _ = entities["zone/hospital"].lines
    assert [(p.x, p.y, p.z) for p in floor.points] == [(-50, -50, 0), (50, -50, 0), (50, 50, 0), (-50, 50, 0)]
    assert {p.z for p in ceiling.points} == {120.0}
    ring = entities["zone/stadium"].lines[0].points
    assert len(ring) == CIRCLE_SIDES and all(abs(m.hypot(p.x - 300, p.y - 300) - 40) < 1e-9 for p in ring)
    [line] = entities["corridor/east"].lines
    assert [(p.x, p.y, p.z) for p in line.points] == [(-400, 100, 55), (400, 100, 55)] and line.thickness == 20


def test_with_the_default_geofence_the_scripted_uav_holds_where_it_breached_the_zone(
        tmp_path: Path, no_orphans: list[str]) -> None:
    """The scenario's zones are every vehicle's geofence (GF_ACTION hold by default): drone 1 is seen inside at
    the first 0.2 s check past the edge at x = -50 and holds there until the run ends."""
    no_orphans.append(rid("fenced"))
    path = tmp_path / "fenced.xml"
    path.write_bytes(scenario_bytes(HOSPITAL.replace(b' from="60" until="600"', b"")))
    done = utsim(["run", str(path), "--out", str(tmp_path / "run"), "--until", "40", "--run-id", rid("fenced")])
    assert done.returncode == 0, done.stderr
    logs = utsim(["logs", str(tmp_path / "run" / "run.mcap"), "--out", str(tmp_path / "logs")])
    assert logs.returncode == 0, logs.stderr
    with open(tmp_path / "logs" / "zones.csv", newline="") as stream:
        [stay] = list(csv.DictReader(stream))
    assert stay["why_left"] == "the run ended"
    with open(tmp_path / "logs" / "uav" / "drone 1.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert [r["detail"] for r in rows if "geofence" in r["detail"]] == ["geofence breach: ACCEPTED"]
    with open(tmp_path / "logs" / "trajectories.csv", newline="") as stream:
        last = list(csv.DictReader(stream))[-1]
    # held within a check's flight (1 m) past the edge, braked back to it, and still
    assert -50.0 <= float(last["x_m"]) <= -48.9 and abs(float(last["vx_mps"])) < 0.05
