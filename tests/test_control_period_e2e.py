"""The same scenario exchanged every physics step (0.02 s) and every control period (0.1 s) flies the same.

Each scenario runs twice through `utsim run`, with `--control-period 0.02` and with the default 0.1 s;
from the two recordings: the same UAVs finish their plans and the same collide, every UAV runs the same
commands, each arrival (the time from one command to the next, and to the plan's end) comes within 0.2 s
of the other run's, and every UAV ends within 0.5 m of where it ended in the other run.

Arrivals are compared leg by leg: the autopilots see their UAVs once per control period, so each leg
ends up to one period later than it would have been seen at the physics step (on average half of it),
and a plan of many legs (the city's couriers land and take off again) adds those up.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
from helpers.commands import ROOT, rid, start, utsim

from utsim.messages import EventKind
from utsim.recording import decoded
from utsim.scenario import dumps
from utsim.scenario.generate import random_scenario

PERIODS = ("0.02", "0.1")


Outcome = tuple[dict[int, list[tuple[str, float]]], set[int], dict[int, np.ndarray], int]


def outcome(mcap: Path) -> Outcome:
    """(each UAV's commands and plan end, with their times; collided UAVs; final positions; the frames' step ns)."""
    legs: dict[int, list[tuple[str, float]]] = defaultdict(list)
    collided: set[int] = set()
    for t, batch in decoded(mcap, "EventBatch"):
        for event in batch.events:
            if event.kind == EventKind.EVENT_COMMAND and event.uav:
                legs[event.uav].append((event.detail, t / 1e9))
            elif event.kind == EventKind.EVENT_PLAN_DONE:
                legs[event.uav].append(("plan done", t / 1e9))
            elif event.kind == EventKind.EVENT_COLLIDED:
                collided.add(event.uav)
    *_, (_, last) = decoded(mcap, "StateFrame")
    return dict(legs), collided, {int(i): p.astype(float) for i, p in zip(last.ids, last.position)}, last.step_ns


def fly_both(scenario: Path, out: Path, *extra: str) -> list[Outcome]:
    """The scenario at both periods, the two runs at once (each is four processes waiting on each other in turn)."""
    runs = []
    for period in PERIODS:
        folder = out / period
        folder.mkdir(parents=True, exist_ok=True)
        # a long answer timeout: on a busy machine a late answer must not lose a participant and change the run
        runs.append((folder, start(["run", str(scenario), "--out", str(folder), "--control-period", period,
                                    "--run-id", rid(f"period-{period}"), "--timeout", "60", *extra],
                                   folder / "utsim-run.log")))
    results = []
    for folder, run in runs:
        try:
            assert run.wait(600) == 0, (folder / "utsim-run.log").read_text()[-3000:]
        finally:
            if run.poll() is None:
                run.kill()
                run.wait()
        results.append(outcome(folder / "run.mcap"))
    return results


def same_flight(fine: Outcome, coarse: Outcome) -> None:
    (legs_f, hit_f, end_f, step_f), (legs_c, hit_c, end_c, step_c) = fine, coarse
    assert (step_f, step_c) == (20_000_000, 100_000_000)
    assert hit_f == hit_c
    assert {u: [what for what, _ in legs] for u, legs in legs_f.items()} == \
        {u: [what for what, _ in legs] for u, legs in legs_c.items()}
    late = {}
    for uav, legs in legs_f.items():
        took_f, took_c = np.diff([t for _, t in legs]), np.diff([t for _, t in legs_c[uav]])
        for (what, _), a, b in zip(legs[1:], took_f, took_c):
            if abs(a - b) > 0.2:
                late[(uav, what)] = (round(float(a), 3), round(float(b), 3))
    assert not late, f"arrivals more than 0.2 s apart (seconds from the command before): {late}"
    off = {u: round(float(np.linalg.norm(end_c[u] - end_f[u])), 3) for u in end_f
           if np.linalg.norm(end_c[u] - end_f[u]) > 0.5}
    assert not off, f"final positions more than 0.5 m apart: {off}"


def test_the_city_flies_the_same_at_both_periods(tmp_path: Path) -> None:
    """The city's couriers land, wait, recharge and take off again: many legs, each up to a period late. To
    t=201 s: three plans are done and the fourth courier is on its slow way down to the airfield."""
    fine, coarse = fly_both(ROOT / "scenarios" / "city" / "city.xml", tmp_path, "--until", "201")
    assert any(what == "plan done" for legs in fine[0].values() for what, _ in legs), "some plan finishes"
    same_flight(fine, coarse)


def test_a_generated_100_uav_fleet_flies_the_same_at_both_periods(tmp_path: Path) -> None:
    path = tmp_path / "random-100.xml"
    path.write_bytes(dumps(random_scenario(100, 400.0, 50.0, 3)))
    fine, coarse = fly_both(path, tmp_path, "--until", "90")
    done = [legs[-1][1] for legs in fine[0].values() if legs[-1][0] == "plan done"]
    assert len(done) > 20 and len(set(done)) > 10  # many plans end within the 90 s, at many times
    same_flight(fine, coarse)


HEAD_ON = """<?xml version="1.0" encoding="utf-8"?>
<ArrayOfObjectState xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
  <objectState xsi:type="uavObjectState">
    <position><x>-40</x><y>20</y><z>0</z></position>
    <scale><x>1</x><y>1</y><z>1</z></scale>
    <rotation><x>0</x><y>0</y><z>0</z></rotation>
    <name>west</name>
    <prefabName>basicDrone</prefabName>
    <cmdList><string>setSpeed 15</string><string>move x40 y20 z0</string></cmdList>
  </objectState>
  <objectState xsi:type="uavObjectState">
    <position><x>40</x><y>20</y><z>0</z></position>
    <scale><x>1</x><y>1</y><z>1</z></scale>
    <rotation><x>0</x><y>0</y><z>0</z></rotation>
    <name>east</name>
    <prefabName>basicDrone</prefabName>
    <cmdList><string>setSpeed 15</string><string>move x-40 y20 z0</string></cmdList>
  </objectState>
</ArrayOfObjectState>
"""


def test_a_head_on_collision_between_two_frames_is_recorded_at_its_physics_step(tmp_path: Path) -> None:
    """Closing at 30 m/s, two UAVs cover 3 m between two frames: the world finds the touch in the step it came."""
    scenario = tmp_path / "head-on.xml"
    scenario.write_text(HEAD_ON)
    result = utsim(["run", str(scenario), "--out", str(tmp_path / "run"), "--until", "10", "--run-id", rid("head-on")])
    assert result.returncode == 0, result.stderr
    hits = [(t, e) for t, batch in decoded(tmp_path / "run" / "run.mcap", "EventBatch") for e in batch.events
            if e.kind == EventKind.EVENT_COLLIDED]
    assert sorted((e.uav_name, e.other) for _, e in hits) == [("east", "west"), ("west", "east")]
    (frame_ns, first), (_, second) = hits
    assert first.sim_time_ns == second.sim_time_ns  # one moment, one physics step
    assert frame_ns - 100_000_000 < first.sim_time_ns < frame_ns  # inside the period the frame ends, not at it
    assert first.sim_time_ns % 20_000_000 == 0  # at the end of a physics step
    gap = abs(first.position.x - second.position.x)
    assert gap < 0.6 + 15 * 0.02 * 2  # where they stopped: in touch, give or take a step of closing
