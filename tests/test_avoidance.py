"""Sense-and-avoid and path planning: built-ins on a head-on encounter, A* around a building, plug-ins, sweep."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from helpers.avoidance_loop import Loop, uav, with_avoidance
from helpers.commands import rid, utsim

from agents.planning.astar import AStar, PlanningError
from agents.planning.grid import blocked, inflate
from agents.planning.route import Routes
from utsim.errors import ScenarioError
from utsim.messages import EventKind
from utsim.plugins import AVOIDANCE_GROUP, PLANNER_GROUP, load, names
from utsim.scenario.model import AlgorithmRef, PassiveObject
from utsim.scenario.values import Source

DATA = Path(__file__).parent / "data" / "avoidance"
WEST, EAST = (-40.0, 0.0, 30.0), (40.0, 0.0, 30.0)


def head_on(name: str, medium: bool = True, **params: str) -> tuple[Loop, list]:
    uavs = [uav(1, WEST, ["move x40 y30 z0"]), uav(2, EAST, ["move x-40 y30 z0"])]
    pilots = with_avoidance(uavs, name, **params)
    loop = Loop(pilots, uavs)
    if not medium:
        loop.tx_range[:] = 0.0
    loop.run(22.0)
    return loop, [e for e in pilots.command_events() if e.kind == EventKind.EVENT_AVOIDANCE]


def test_without_avoidance_the_head_on_pair_collides() -> None:
    loop, events = head_on("none")
    assert loop.collided and not events


@pytest.mark.parametrize("name, params", [("tcas", {}), ("tcas", {"escape": "horizontal"}), ("mvp", {}),
                                          ("mvp", {"use_messages": "false"})])
def test_each_builtin_avoids_the_head_on_collision_and_both_arrive(name: str, params: dict[str, str]) -> None:
    loop, events = head_on(name, **params)
    assert not loop.collided, f"{name} {params}: closest gap {loop.min_gap_m:.2f} m"
    assert loop.min_gap_m > 0.5
    assert np.allclose(loop.position, [EAST, WEST], atol=0.5), "both UAVs still reach their targets"
    assert events, "the algorithm's decisions are recorded"


def test_tcas_uses_only_received_messages_and_one_uav_gives_way() -> None:
    deaf, _ = head_on("tcas", medium=False)
    assert deaf.collided, "without messages TCAS knows of no traffic"
    loop, events = head_on("tcas")
    ras = [(e.uav, e.detail) for e in events if "RA" in e.detail]
    assert ras == [(2, "tcas: RA climb")], "equal priority: the higher id gives way, climbing by default"
    climbed = max(p[1, 2] for p in loop.track) - WEST[2]
    assert climbed > 1.0 and max(p[0, 2] for p in loop.track) - WEST[2] < 0.3


def test_mvp_also_sees_through_the_non_cooperative_sensor() -> None:
    loop, _ = head_on("mvp", medium=False)
    assert not loop.collided


def test_a_per_uav_algorithm_runs_through_the_adapter(tmp_path: Path) -> None:
    from agents.avoidance.protocol import per_uav

    seen: list[int] = []

    def sidestep(one):  # type: ignore[no-untyped-def]
        seen.append(one.uav_id)
        return np.array([0.0, 2.0, 0.0]) if one.uav_id == 1 and one.sensed.size else np.zeros(3)

    uavs = [uav(1, WEST, ["move x40 y30 z0"]), uav(2, EAST, ["move x-40 y30 z0"])]
    pilots = with_avoidance(uavs, "")
    from agents.avoidance.runner import AvoidanceRunner

    pilots.avoidance = AvoidanceRunner(per_uav(sidestep), uavs, "sidestep", 10.0)
    loop = Loop(pilots, uavs).run(22.0)
    assert not loop.collided and set(seen) == {1, 2}


# --- path planning ----------------------------------------------------------------------

BUILDING = PassiveObject("tower", "Cube", (0.0, 0.0, 20.0), (5.0, 8.0, 20.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0),
                         Source("test.xml", 3))


def test_astar_routes_around_a_building_and_reaches_the_goal() -> None:
    start, goal = np.array([-30.0, 0.0, 10.0]), np.array([30.0, 1.0, 10.0])
    path = AStar()(start, goal, [BUILDING], clearance_m=2.3)
    assert np.array_equal(path[-1], goal) and 2 <= len(path) <= 6
    dense = np.vstack([np.linspace(a, b, 200) for a, b in zip(np.vstack([start, path[:-1]]), path)])
    assert not blocked(inflate([BUILDING], 2.0), dense).any(), "every point of the path clears the building"
    assert np.array_equal(AStar()(start, start + [0, 30, 0], [BUILDING], 2.3), [start + [0, 30, 0]]), \
        "a clear straight line is the path"
    with pytest.raises(PlanningError, match="within"):
        AStar()(start, np.array([0.0, 0.0, 10.0]), [BUILDING], 2.3)


@pytest.mark.parametrize("planned", [True, False])
def test_a_move_through_a_building_flies_the_planned_route(planned: bool) -> None:
    uavs = [uav(1, (-30.0, 0.0, 10.0), ["move x30 y10 z1"])]
    pilots = with_avoidance(uavs, "")
    if planned:
        pilots.routes = Routes(load(AlgorithmRef(name="astar"), PLANNER_GROUP), [BUILDING], np.array([0.3]),
                               name="astar")
    loop = Loop(pilots, uavs).run(30.0)
    inside = blocked(inflate([BUILDING], 0.3), np.array(loop.track)[:, 0]).any()
    assert inside is not planned
    if planned:
        assert np.allclose(loop.position[0], [30.0, 1.0, 10.0], atol=0.5)
        assert any("astar: route of" in e.detail for e in pilots.command_events())


# --- finding algorithms -----------------------------------------------------------------

def test_builtins_are_registered() -> None:
    assert {"none", "tcas", "mvp"} <= set(names(AVOIDANCE_GROUP)) and "astar" in names(PLANNER_GROUP)


@pytest.mark.parametrize("ref, message", [
    (AlgorithmRef(name="nosuch"), r"s\.xml:7: unknown algorithm 'nosuch'.*known: .*mvp"),
    (AlgorithmRef(file="missing.py", class_name="A"), r"s\.xml:7: algorithm file .*missing\.py.*no such file"),
    (AlgorithmRef(file="plug.py", class_name="Nope"), r"s\.xml:7: .*plug\.py' has no 'Nope' \(it defines: Good"),
    (AlgorithmRef(file="plug.py", class_name="NotCallable"), r"s\.xml:7: .*not callable.*Avoidance protocol"),
    (AlgorithmRef(name="tcas", params=(("escape", "sideways"),)), r"s\.xml:7: tcas: bad parameters"),
])
def test_algorithms_that_cannot_be_had_are_clear_errors(tmp_path: Path, ref: AlgorithmRef, message: str) -> None:
    (tmp_path / "plug.py").write_text("class Good:\n    def __call__(self, s):\n        return 0\n\n"
                                      "class NotCallable:\n    pass\n")
    from dataclasses import replace

    with pytest.raises(ScenarioError, match=message):
        load(replace(ref, source=Source("s.xml", 7)), AVOIDANCE_GROUP, tmp_path)


# --- end to end -------------------------------------------------------------------------

PLUGIN = '''
import numpy as np


class OddClimbs:
    """Odd ids climb while their sensor sees anything; even ids fly on."""

    def __init__(self, climb_mps=2.0):
        self.climb_mps = climb_mps

    def __call__(self, situation):
        out = np.zeros((situation.own.size, 3))
        seeing = np.zeros(situation.own.size, dtype=bool)
        seeing[situation.sensed.row] = True
        out[seeing & (situation.own.ids % 2 == 1), 2] = self.climb_mps
        return out
'''


def test_a_plugin_file_named_by_the_scenario_runs_end_to_end(tmp_path: Path, no_orphans: list[str]) -> None:
    (tmp_path / "my_avoid.py").write_text(PLUGIN)
    text = (DATA / "headon.xml").read_text().replace(
        "<seed>1</seed>", '<seed>1</seed>\n    <avoidance file="my_avoid.py" class="OddClimbs" climb_mps="2.5"/>')
    (tmp_path / "headon.xml").write_text(text)
    results = {}
    for avoid in ("plugin", "none"):
        run_id = rid(f"avoid-{avoid}")
        no_orphans.append(run_id)
        extra = ["--avoid", "none"] if avoid == "none" else []
        done = utsim(["--log-level", "WARNING", "run", str(tmp_path / "headon.xml"), "--out", str(tmp_path / avoid),
                      "--run-id", run_id, "--until", "14", *extra], timeout_s=120)
        assert done.returncode == 0, done.stderr
        results[avoid] = json.loads((tmp_path / avoid / "summary.json").read_text())
    assert results["none"]["collided"] == 2
    assert results["plugin"]["collided"] == 0
    final = results["plugin"]["final_positions"]
    assert final["1"][0] == pytest.approx(25.0, abs=0.5) and final["2"][0] == pytest.approx(-25.0, abs=0.5)


def test_a_missing_plugin_file_fails_before_the_run_naming_the_line(tmp_path: Path) -> None:
    text = (DATA / "headon.xml").read_text().replace(
        "<seed>1</seed>", '<seed>1</seed>\n    <avoidance file="gone.py" class="X"/>')
    (tmp_path / "bad.xml").write_text(text)
    done = utsim(["run", str(tmp_path / "bad.xml"), "--out", str(tmp_path / "out")], timeout_s=60)
    assert done.returncode == 2
    assert "bad.xml:7: algorithm file" in done.stderr and "gone.py" in done.stderr


def test_sweep_smoke_writes_the_csv_and_the_report_plots_it(tmp_path: Path, no_orphans: list[str]) -> None:
    out = tmp_path / "sweep"
    no_orphans.append(str(out))  # every run's command line names its folder in this test's own directory
    from helpers.commands import on_a_terminal

    code, shown = on_a_terminal(["--log-level", "WARNING", "sweep", "--uavs", "2,4", "--avoid", "none,mvp", "--seeds",
                                 "1", "--jobs", "2", "--area", "50", "--until", "12", "--out", str(out)], timeout_s=200)
    assert code == 0, shown
    progress = [part for part in shown.split("\r") if part.startswith("utsim sweep: ")]
    assert progress[0].startswith("utsim sweep: 0/4 runs done") and "4/4 runs done (0 failed)" in progress[-1], shown
    with open(out / "sweep.csv", newline="") as stream:
        rows = list(csv.DictReader(stream))
    assert {"uavs", "avoid", "seed", "collided", "percent_collided", "periodic_messages", "total_messages",
            "flight_time_overhead", "wall_s"} <= set(rows[0])
    assert sorted((int(r["uavs"]), r["avoid"]) for r in rows) == [(2, "mvp"), (2, "none"), (4, "mvp"), (4, "none")]
    for r in rows:
        assert int(r["exit_code"]) == 0 and int(r["periodic_messages"]) > 0 and float(r["wall_s"]) > 0
        assert 100 * int(r["collided"]) / int(r["uavs"]) == pytest.approx(float(r["percent_collided"]))
        finished = int(r["finished"])
        # a ratio: none when no UAV finished, never a 0 that reads as "no overhead at all"
        assert (finished == 0) == (r["flight_time_overhead"] == "")
        assert finished == 0 or float(r["flight_time_overhead"]) >= 0.99
    report = utsim(["report", str(out / "sweep.csv"), "--out", str(tmp_path / "report")], timeout_s=120)
    assert report.returncode == 0, report.stderr
    assert (tmp_path / "report" / "collided.png").stat().st_size > 1000


def test_tcas_in_a_real_run_resolves_from_messages_through_the_medium(tmp_path: Path,
                                                                       no_orphans: list[str]) -> None:
    from utsim.recording import records

    run_id = rid("avoid-tcas")
    no_orphans.append(run_id)
    done = utsim(["--log-level", "WARNING", "run", str(DATA / "headon.xml"), "--out", str(tmp_path), "--run-id",
                  run_id, "--until", "14", "--avoid", "tcas"], timeout_s=120)
    assert done.returncode == 0, done.stderr
    assert json.loads((tmp_path / "summary.json").read_text())["collided"] == 0
    advisories = [(e.uav, e.other, e.detail) for r in records(tmp_path / "run.mcap", ["EventBatch"])
                  for e in r.decode().events if e.kind == EventKind.EVENT_AVOIDANCE]
    assert (2, "1", "tcas: RA climb") in advisories and (1, "2", "tcas: TA") in advisories


def test_a_ctrl_c_to_a_sweep_stops_its_runs_and_keeps_the_finished_rows(tmp_path: Path) -> None:
    """SIGINT to the sweep's process group, as a terminal sends it (each run has a group of its own)."""
    import os
    import signal
    import time

    import psutil
    from helpers.commands import start

    out = tmp_path / "sweep"
    sweep = start(["--log-level", "WARNING", "sweep", "--uavs", "2", "--seeds", "2", "--jobs", "1", "--until", "60",
                   "--area", "2000", "--out", str(out)], tmp_path / "sweep.log")  # 60 s: no UAV gets across
    seen: set[psutil.Process] = set()
    try:
        deadline = time.monotonic() + 180
        rows: list[dict[str, str]] = []
        while not rows and time.monotonic() < deadline and sweep.poll() is None:
            seen.update(psutil.Process(sweep.pid).children(recursive=True))
            if (out / "sweep.csv").is_file():
                with open(out / "sweep.csv", newline="") as stream:
                    rows = list(csv.DictReader(stream))
            time.sleep(0.1)
        assert [r["seed"] for r in rows] == ["1"], (tmp_path / "sweep.log").read_text()
        second = out / "runs" / "n2-none-s2"
        while not (second / "run.mcap").is_file() and sweep.poll() is None:  # the second run is recording
            seen.update(psutil.Process(sweep.pid).children(recursive=True))
            time.sleep(0.05)
        seen.update(psutil.Process(sweep.pid).children(recursive=True))
        os.killpg(sweep.pid, signal.SIGINT)
        assert sweep.wait(60) == 130
    finally:
        if sweep.poll() is None:
            os.killpg(sweep.pid, signal.SIGKILL)
            sweep.wait()
    with open(out / "sweep.csv", newline="") as stream:
        assert [r["seed"] for r in csv.DictReader(stream)] == ["1"]
    assert json.loads((second / "summary.json").read_text())["interrupted"] == "SIGTERM"
    _, alive = psutil.wait_procs(list(seen), timeout=15)
    assert not alive, [p.pid for p in alive]


def test_the_flight_time_overhead_of_a_run_in_which_no_uav_finished_is_none_not_zero(tmp_path: Path,
                                                                                     no_orphans: list[str]) -> None:
    from helpers.commands import BASIC

    from cli.sweep import flight_times
    from utsim.scenario import load

    run_id = rid("overhead-none")
    no_orphans.append(run_id)
    done = utsim(["run", str(BASIC), "--out", str(tmp_path), "--until", "2", "--run-id", run_id], timeout_s=120)
    assert done.returncode == 0, done.stderr
    assert flight_times(tmp_path / "run.mcap", load(BASIC)) == {"finished": 0, "flight_time_overhead": None,
                                                                 "advisories": 0}
