"""Shipped scenarios, the writer's round trip, the catalogue, `utsim check` and `utsim generate`."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from helpers.commands import ROOT, rid, utsim
from test_scenario import PAPER_EXAMPLE

from utsim.errors import ScenarioError
from utsim.scenario import GotoStation, Move, PowerOn, Wait, dumps, load, loads
from utsim.scenario.generate import random_scenario

SHIPPED = sorted((ROOT / "scenarios").rglob("*.xml"))
SCENARIOS = [p for p in SHIPPED if p.name != "uav_types.xml"]


def test_every_shipped_scenario_is_found() -> None:
    names = {p.relative_to(ROOT / "scenarios").as_posix() for p in SCENARIOS}
    assert {"paper/basic.xml", "paper/periodic.xml", "city/city.xml"} <= names


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_shipped_scenarios_round_trip(path: Path) -> None:
    scenario = load(path)
    again = loads(dumps(scenario), "rewritten.xml")
    assert again == scenario


def test_the_papers_example_round_trips() -> None:
    scenario = loads(PAPER_EXAMPLE, "example.xml")
    text = dumps(scenario)
    assert loads(text, "again.xml") == scenario
    assert loads(dumps(loads(text, "again.xml")), "third.xml") == scenario


def test_city_uses_the_catalogue_beside_it_and_everything_in_the_environment() -> None:
    city = load(ROOT / "scenarios" / "city" / "city.xml")
    types = {t.name: t for t in city.uav_types}
    assert set(types) == {"basicDrone", "courier", "medical", "surveyor"}
    assert types["medical"].max_speed_mps == 18 and types["medical"].sensing_range_m == 30  # base: courier
    assert types["surveyor"].aircraft_type == "vtol" and types["surveyor"].fuel_kg == 1.2
    assert types["courier"].radius_m == pytest.approx(0.4)
    courier2 = next(u for u in city.uavs if u.name == "courier 2")
    assert courier2.type.mass_kg == 4.2 and courier2.type.name == "courier"
    assert {s.name for s in city.stations} == {"depot", "hospital", "airfield"}
    assert [s.kind for s in city.radio_sites] == ["groundStation", "satellite"]
    assert city.weather.wind_mps == (3.0, 0.5, 0.0) and city.weather.rain_mm_per_h == 2.5
    birds = [o for o in city.objects if o.moving]
    assert len(birds) == 2 and all(len(b.waypoints) == 3 and b.shape == "Sphere" for b in birds)
    tower = next(o for o in city.objects if o.shape == "Cylinder")
    assert tower.half_extents == (10.0, 10.0, 55.0)  # Unity's cylinder is two units tall
    assert city.area is not None and city.area.high[2] == 150.0
    assert city.radio.fading == "logDistance" and city.radio.decode_rate_per_s == 1000  # slotCapacity 20 per 0.02 s step and city.radio.latency_s == 0.002
    assert any(isinstance(a, GotoStation) for u in city.uavs for a in u.actions)


def test_a_referenced_catalogue_and_inline_types(tmp_path: Path) -> None:
    (tmp_path / "fleet.xml").write_text('<uavTypes><uavType name="heavy"><mass>9</mass></uavType></uavTypes>')
    text = PAPER_EXAMPLE.replace(b"<prefabName>basicDrone</prefabName>", b"<prefabName>light</prefabName>")
    text = text.replace(b'XMLSchema">', b'XMLSchema">\n<environment><uavTypes>fleet.xml</uavTypes>'
                                        b'<uavType name="light" base="heavy"><maxSpeed>3</maxSpeed></uavType>'
                                        b'</environment>', 1)
    (tmp_path / "s.xml").write_bytes(text.replace(b"setSpeed 5", b"setSpeed 2"))
    uav = load(tmp_path / "s.xml").uavs[0]
    assert uav.type.name == "light" and uav.type.max_speed_mps == 3 and uav.type.mass_kg == 4  # uavData wins


def test_a_bad_catalogue_names_its_own_file_and_line(tmp_path: Path) -> None:
    (tmp_path / "uav_types.xml").write_text('<uavTypes>\n<uavType name="x">\n<mass>-1</mass></uavType></uavTypes>')
    (tmp_path / "s.xml").write_bytes(PAPER_EXAMPLE)
    with pytest.raises(ScenarioError) as info:
        load(tmp_path / "s.xml")
    assert info.value.path.endswith("uav_types.xml") and info.value.line == 3


def test_the_second_scenario_launches_ten_uavs_over_130_seconds() -> None:
    periodic = load(ROOT / "scenarios" / "paper" / "periodic.xml")
    assert len(periodic.uavs) == 10 and periodic.periodic_period_s == 10
    launches = [sum(a.seconds for a in u.actions if isinstance(a, Wait)) for u in periodic.uavs]
    assert launches[0] == 0 and max(launches) == pytest.approx(130)
    assert not any(u.powered for u in periodic.uavs)  # off (and silent) until their powerOn
    assert all(isinstance(u.actions[1 if launch else 0], PowerOn) for u, launch in zip(periodic.uavs, launches))
    starts = np.array([u.position for u in periodic.uavs])
    assert np.linalg.norm(starts[:, :2], axis=1).max() <= 2.5  # one launch pad


def test_utsim_check_describes_a_scenario() -> None:
    result = utsim(["check", "scenarios/city/city.xml"], timeout_s=60)
    assert result.returncode == 0, result.stderr
    line = result.stdout.strip()
    assert "\n" not in line and "4 UAVs" in line and "3 stations" in line and "Estimated duration" in line
    one_each = utsim(["check", "scenarios/messages/stations.xml"], timeout_s=60).stdout
    assert "0 objects, 0 stations, 1 ground station, 1 satellite;" in one_each


def test_utsim_check_rejects_a_bad_scenario(tmp_path: Path) -> None:
    bad = tmp_path / "bad.xml"
    bad.write_bytes(PAPER_EXAMPLE.replace(b"setSpeed 5", b"setSpeed 99"))
    result = utsim(["check", str(bad)], timeout_s=60)
    assert result.returncode == 2 and f"{bad}:18:" in result.stderr and "at most 15 m/s" in result.stderr


def test_generated_third_scenario(tmp_path: Path) -> None:
    out = tmp_path / "r.xml"
    result = utsim(["generate", "random", "--uavs", "300", "--area", "1000", "--altitude", "50", "--seed", "4",
                    "--out", str(out)], timeout_s=60)
    assert result.returncode == 0, result.stderr
    scenario = load(out)
    assert len(scenario.uavs) == 300 and scenario.periodic_period_s == 1.0
    starts = np.array([u.position for u in scenario.uavs])
    targets = np.array([[a.target for a in u.actions if isinstance(a, Move)][0] for u in scenario.uavs])
    assert (np.abs(starts[:, :2]) <= 500).all() and (np.abs(targets[:, :2]) <= 500).all()
    assert (starts[:, 2] == 50).all() and (targets[:, 2] == 50).all()
    gaps = np.linalg.norm(starts[:, None, :] - starts[None, :, :], axis=2) + np.eye(300) * 1e9
    assert gaps.min() > 2 * scenario.uavs[0].type.radius_m
    assert dumps(random_scenario(300, 1000, 50, 4)) == out.read_bytes()  # same seed, same file
    assert dumps(random_scenario(300, 1000, 50, 5)) != out.read_bytes()


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_every_shipped_scenario_runs(path: Path, tmp_path: Path, no_orphans: list[str]) -> None:
    run_id = rid(f"shipped-{path.stem}")
    no_orphans.append(run_id)
    result = utsim(["run", str(path), "--out", str(tmp_path), "--until", "8", "--run-id", run_id])
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["uavs"] == len(load(path).uavs) and summary["collided"] == 0
    assert summary["sim_time_s"] == pytest.approx(8.0) or summary["end_reason"] == "all UAVs done"


def test_generate_makes_the_folders_of_out_and_replaces_a_file_only_when_forced(tmp_path: Path) -> None:
    args = ["generate", "random", "--uavs", "5", "--seed", "2", "--out"]
    nested = tmp_path / "new" / "sub" / "x.xml"
    assert utsim([*args, str(nested)], timeout_s=60).returncode == 0 and len(load(nested).uavs) == 5
    existing = tmp_path / "existing.txt"
    existing.write_text("notes\n")
    refused = utsim([*args, str(existing)], timeout_s=60)
    assert refused.returncode == 2 and refused.stderr.strip().splitlines() == [
        f"utsim generate: --out {existing}: the file exists; pass --force to replace it"]
    assert existing.read_text() == "notes\n"
    assert utsim([*args, str(existing), "--force"], timeout_s=60).returncode == 0 and len(load(existing).uavs) == 5
    folder = utsim([*args, str(tmp_path)], timeout_s=60)
    assert folder.returncode == 2 and "is a folder" in folder.stderr and "Traceback" not in folder.stderr


@pytest.mark.parametrize(("args", "says"), [
    (["--altitude", "500"], "--altitude 500: basicDrone flies at most 120 m high"),
    (["--cruise", "50"], "--cruise 50: basicDrone flies at most 15 m/s"),
])
def test_generate_refuses_what_check_would_reject(tmp_path: Path, args: list[str], says: str) -> None:
    done = utsim(["generate", "random", "--uavs", "3", *args, "--out", str(tmp_path / "g.xml")], timeout_s=60)
    assert done.returncode == 2 and says in done.stderr, done.stderr
    assert not (tmp_path / "g.xml").exists()


def test_check_warns_of_uavs_that_collide_at_their_start(tmp_path: Path) -> None:
    from utsim.scenario import dumps, load
    from utsim.scenario.model import PassiveObject

    base = load(ROOT / "scenarios" / "paper" / "basic.xml")
    first, second, third = base.uavs
    building = next(o for o in base.objects if isinstance(o, PassiveObject))
    moved = (replace(second, position=first.position),                 # on top of drone 1
             replace(third, position=(building.position[0], building.position[1], 1.0)))  # inside the building
    path = tmp_path / "bad-starts.xml"
    path.write_bytes(dumps(replace(base, uavs=(first, *moved))))
    done = utsim(["check", str(path)], timeout_s=60)
    assert done.returncode == 0, done.stderr
    warnings = [line for line in done.stderr.splitlines() if line.startswith("warning: ")]
    assert warnings == [
        f"warning: {path}: {third.name} starts inside {building.name}: it collides at t=0",
        f"warning: {path}: {first.name} and {second.name} start 0.00 m apart, closer than their collision spheres "
        "(0.6 m): they collide at t=0"], done.stderr
    clean = utsim(["check", str(ROOT / "scenarios" / "paper" / "basic.xml")], timeout_s=60)
    assert clean.returncode == 0 and "warning" not in clean.stderr


def test_the_docs_smallest_complete_file_loads_and_flies(tmp_path: Path) -> None:
    import re

    text = (ROOT / "docs" / "scenarios.md").read_text()
    block = re.search(r"The smallest complete file.*?```xml\n(.*?)```", text, re.S)
    assert block, "docs/scenarios.md lost its smallest complete file"
    path = tmp_path / "minimal.xml"
    path.write_text(block.group(1))
    done = utsim(["run", str(path), "--out", str(tmp_path / "run"), "--run-id", rid("minimal")], timeout_s=120)
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["end_reason"] == "all UAVs done" and summary["uavs"] == 1
