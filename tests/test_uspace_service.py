"""The U-space service (uspace/service.py): flight authorisation in the lockstep, the vehicle waiting for it,
conformance monitoring, dynamic constraints and network Remote ID.

First the service's core without zenoh (`Airspace.tick` on frames and agent steps made here),
then the vehicle's side (agents.planning.authorisation on the point-mass world of tests/helpers), then
whole runs of tests/data/uspace.xml: two deliveries whose tracks cross at the origin at the same
time, the second delayed until the first's volumes there are past.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from helpers import TICKS_PER_S, PointMassWorld, fly, uav
from helpers.commands import utsim
from mcap.reader import make_reader

from agents.autopilot import Autopilots
from agents.planning.authorisation import AWAITING_TEXT, planned_track
from uspace.deconfliction import Authority, intent_of_track
from uspace.service import Airspace as Service
from utsim import messages
from utsim.errors import UtsimError
from utsim.messages import AIRBORNE, POWERED, AgentStep, EventKind, StateFrame, Transmissions
from utsim.proto.utsim_pb2 import (
    MESSAGE_REMOTE_ID,
    Authorisation,
    Constraint,
    EventBatch,
    OperationalIntent,
    UspaceStep,
)
from utsim.scenario import load
from utsim.scenario.model import Airspace, Area, Uspace, Zone

DATA = Path(__file__).parent / "data"
CROSSING = DATA / "uspace.xml"
RULES = Uspace(buffer_m=15.0, vertical_buffer_m=5.0, time_buffer_s=3.0, max_delay_s=120.0, piece_s=5.0)
"""tests/data/uspace.xml's <uspace>."""


def straight(uav: int, start: tuple[float, float], end: tuple[float, float], start_s: float = 0.0,
             speed_mps: float = 10.0, height_m: float = 20.0) -> OperationalIntent:
    (x0, y0), (x1, y1) = start, end
    duration = math.hypot(x1 - x0, y1 - y0) / speed_mps
    return OperationalIntent(uav=uav, points=[x0, y0, height_m, x1, y1, height_m], times_s=[0.0, duration],
                             start_s=start_s, latest_start_s=0.0)


def frame(tick: int, positions: list[tuple[float, float, float]], airborne: bool = True) -> StateFrame:
    n = len(positions)
    status = np.full(n, POWERED | (AIRBORNE if airborne else 0), np.uint32)
    return StateFrame(tick, tick * 100_000_000, 100_000_000, True, (), np.arange(1, n + 1, dtype=np.uint32),
                      np.array(positions, np.float32), np.zeros((n, 3), np.float32), status, np.ones(n, np.float32))


def step(tick: int, n: int, intents: list[OperationalIntent] = (), tx: Transmissions | None = None) -> AgentStep:
    return AgentStep(tick, "agents", np.arange(1, n + 1, dtype=np.uint32), np.zeros((n, 3), np.float32),
                     np.zeros(n, np.uint32), np.ones(n, np.float32), tx or Transmissions.empty(),
                     intents=list(intents))


def service(zones: tuple[Zone, ...] = (), rules: Uspace = RULES) -> Service:
    scenario = load(CROSSING)
    return Service(replace(scenario, airspace=replace(scenario.airspace, zones=zones, uspace=rules)))


def kinds(events: list[messages.Event]) -> list[str]:
    return [EventKind.Name(e.kind) for e in events]


# --- the service's core ----------------------------------------------------------------------------------


def test_the_second_of_two_crossing_intents_is_delayed_by_the_least_delay_that_clears_the_first() -> None:
    a, b = straight(1, (-60, 0), (60, 0)), straight(2, (0, -60), (0, 60))
    answer, events = service().tick(frame(1, [(-60, 0, 0), (0, -60, 0)], airborne=False), [step(0, 2, [b, a])])
    first, second = answer.decisions  # in UAV order, whatever the order submitted
    assert (first.uav, first.approved, first.delay_s) == (1, True, 0.0)
    assert second.uav == 2 and second.approved and second.delay_s > 0 and "after a" in second.why
    # an authority of its own, given the same volumes, agrees to the nanosecond
    own = Authority()
    for wire in (a, b):
        own.decide(intent_of_track("x", np.reshape(wire.points, (-1, 3)), np.array(wire.times_s), wire.start_s,
                                   15.0, 5.0, 3.0, 5.0, latest_start_s=wire.start_s + 120.0))
    assert second.delay_s == own.decisions[1].delay_s and second.start_s == pytest.approx(second.delay_s)
    # the delay is the least: the pieces near the crossing just clear each other's windows
    assert kinds(events) == ["EVENT_AUTHORISED", "EVENT_AUTHORISED"]
    assert events[1].seconds == second.delay_s and events[1].detail.startswith(f"delayed {second.delay_s:.1f} s")


def test_a_flight_that_cannot_start_before_its_latest_start_is_rejected_and_an_ended_one_frees_its_volumes() -> None:
    airspace = service(rules=replace(RULES, max_delay_s=1.0))
    a, b = straight(1, (-60, 0), (60, 0)), straight(2, (0, -60), (0, 60))
    answer, events = airspace.tick(frame(1, [(-60, 0, 0), (0, -60, 0)], airborne=False), [step(0, 2, [a, b])])
    assert [(d.uav, d.approved) for d in answer.decisions] == [(1, True), (2, False)]
    assert "no start before 1 s clears the approved flight a" in answer.decisions[1].why
    assert kinds(events) == ["EVENT_AUTHORISED", "EVENT_REJECTED"]
    ended = OperationalIntent(uav=1, ended=True)
    again = straight(2, (0, -60), (0, 60), start_s=0.2)
    answer, _ = airspace.tick(frame(3, [(60, 0, 0), (0, -60, 0)], airborne=False), [step(2, 2, [ended, again])])
    assert [(d.uav, d.approved, d.delay_s) for d in answer.decisions] == [(2, True, 0.0)]


def test_a_flight_that_leaves_its_intent_is_non_conforming_until_it_is_back() -> None:
    airspace = service()
    airspace.tick(frame(1, [(-60, 0, 20)]), [step(0, 1, [straight(1, (-60, 0), (60, 0))])])
    _, inside = airspace.tick(frame(30, [(-30, 0, 20)]), [])
    _, out = airspace.tick(frame(31, [(-30, 40, 20)]), [])  # 40 m north of its track: 25 m beyond the buffer
    _, still = airspace.tick(frame(32, [(-30, 41, 20)]), [])
    _, back = airspace.tick(frame(50, [(-10, 0, 20)]), [])
    assert inside == [] and still == [] and kinds(out) == ["EVENT_NONCONFORMING"]
    assert out[0].distance_m == pytest.approx(25.0, abs=1e-3) and "25.0 m outside" in out[0].detail
    assert kinds(back) == ["EVENT_CONFORMING"] and back[0].seconds == pytest.approx(1.9)
    _, late = airspace.tick(frame(300, [(60, 0, 20)]), [])  # 30 s on, past its last window (12 s + 3 s)
    assert kinds(late) == ["EVENT_NONCONFORMING"] and late[0].detail == "outside its intent's time"


def test_a_dynamic_constraint_is_published_while_its_window_holds() -> None:
    zone = Zone("crane", "no-fly", 0.0, 50.0, centre=(10.0, 0.0), radius_m=5.0, active_from_s=2.0,
                active_until_s=4.0, dynamic=True)
    airspace = service((zone,))
    before, none = airspace.tick(frame(10, [(0, 0, 0)], airborne=False), [])
    during, on = airspace.tick(frame(20, [(0, 0, 0)], airborne=False), [])
    same, _ = airspace.tick(frame(21, [(0, 0, 0)], airborne=False), [])
    after, off = airspace.tick(frame(40, [(0, 0, 0)], airborne=False), [])
    assert list(before.constraints) == [] and none == [] and list(after.constraints) == []
    assert [c.name for c in during.constraints] == ["crane"] == [c.name for c in same.constraints]
    assert during.constraints[0].radius_m == 5.0 and during.constraints[0].centre_x == 10.0
    assert kinds(on) == ["EVENT_CONSTRAINT_ON"] and kinds(off) == ["EVENT_CONSTRAINT_OFF"] and on[0].other == "crane"


def test_network_remote_id_holds_each_flights_latest_message_and_answers_for_an_area() -> None:
    airspace = service()
    tx = Transmissions.columns(2, kind=[MESSAGE_REMOTE_ID] * 2, sender=[1, 2], sim_time_ns=[10**9, 10**9],
                               position=[[5, 5, 20], [500, 0, 20]], direction=[[1, 0, 0], [0, 1, 0]],
                               speed_mps=[10, 4], operator=[[0, 0, 0], [480, 0, 0]], text=["UTSIM1", "UTSIM2"])
    airspace.tick(frame(11, [(5, 5, 20), (500, 0, 20)]), [step(10, 2, tx=tx)])
    near = json.loads(airspace.remote_id.answer("area=-10,-10,10,10"))
    assert [(r["uav"], r["uas_id"], r["velocity"], r["time_s"]) for r in near] == [(1, "UTSIM1", [10, 0, 0], 1.0)]
    assert [r["operator"] for r in json.loads(airspace.remote_id.answer(""))] == [[0, 0, 0], [480, 0, 0]]
    for bad in ("area=1,2,3", "where=1,2,3,4"):
        with pytest.raises(UtsimError):
            airspace.remote_id.answer(bad)


def test_what_is_no_intent_is_refused_and_the_service_goes_on() -> None:
    airspace = service()
    bad = [OperationalIntent(uav=1, points=[math.nan, 0, 20, 100, 0, 20], times_s=[0, 10]),
           OperationalIntent(uav=2, points=[0, 0, 20, 100, 0, 20], times_s=[5, 10]),
           OperationalIntent(uav=3, points=[0, 0, 20, 1e5, 0, 20], times_s=[0, 10]),
           OperationalIntent(uav=4, points=[0, 0, 20, 9e6, 0, 20], times_s=[0, 1e5])]
    walled = service()
    walled.area = Area((-100.0, -100.0, 0.0), (100.0, 100.0, 50.0))
    answer, _ = walled.tick(frame(1, [(0, 0, 0)], airborne=False),
                            [step(0, 1, [OperationalIntent(uav=1, points=[0, 0, 20, 150, 0, 20], times_s=[0, 15])])])
    assert "point 2 of its track is outside the area" in answer.decisions[0].why
    answer, events = airspace.tick(frame(1, [(0, 0, 0)] * 4, airborne=False), [step(0, 4, bad)])
    assert [(d.uav, d.approved) for d in answer.decisions] == [(1, False), (2, False), (3, False), (4, False)]
    whys = [d.why for d in answer.decisions]
    assert "not a finite number" in whys[0] and "do not rise from 0" in whys[1]
    assert "faster than 100 m/s" in whys[2] and "more than 86400 s" in whys[3]
    assert kinds(events) == ["EVENT_REJECTED"] * 4


def test_an_end_comes_before_a_new_intent_and_a_host_speaks_only_for_its_own_uavs() -> None:
    airspace = service()
    a = straight(1, (-60, 0), (60, 0))
    airspace.tick(frame(1, [(-60, 0, 0), (0, -60, 0)], airborne=False), [step(0, 2, [a])])
    again = straight(1, (-60, 0), (60, 0), start_s=0.1)
    answer, _ = airspace.tick(frame(2, [(-60, 0, 0), (0, -60, 0)], airborne=False),
                              [step(1, 2, [again, OperationalIntent(uav=1, ended=True)])])
    assert [(d.uav, d.approved, d.delay_s) for d in answer.decisions] == [(1, True, 0.0)]  # its old volumes freed
    other = replace(step(2, 2, [straight(1, (0, 0), (10, 0), start_s=0.2)]), host="intruder")
    answer, _ = airspace.tick(frame(3, [(-60, 0, 0), (0, -60, 0)], airborne=False), [other])
    assert list(answer.decisions) == []
    asked = straight(1, (-60, 0), (60, 0), start_s=0.3)  # asked again while authorised: decided afresh
    answer, _ = airspace.tick(frame(4, [(-60, 0, 0), (0, -60, 0)], airborne=False), [step(3, 2, [asked])])
    assert [(d.uav, d.approved, d.delay_s) for d in answer.decisions] == [(1, True, 0.0)]
    assert airspace.flights == {1: "a#3"}


def test_the_conformance_monitor_holds_only_the_flights_in_progress() -> None:
    from uspace.conformance import ConformanceMonitor

    monitor = ConformanceMonitor()
    intent = intent_of_track("x", np.array([[0, 0, 20], [100, 0, 20]]), np.array([0.0, 10.0]), 0.0, 15, 4, 5, 1)
    for k in range(3000):
        monitor.add(k % 7 + 1, intent)
        monitor.release(k % 7 + 1)
    assert len(monitor._cols) <= 2048


# --- the vehicle's side ------------------------------------------------------------------------------------

PLAN = ("setSpeed 8", "takeoff 20", "move x80 y20 z0", "land")


def awaiting_pilots() -> tuple[Autopilots, PointMassWorld]:
    craft = uav(1, (0.0, 0.0, 0.0), PLAN)
    return Autopilots.for_uavs([craft], 5_000_000_000, airspace=Airspace(uspace=Uspace())), PointMassWorld([craft])


def test_a_uav_waits_on_the_ground_for_its_authorisation_and_takes_off_at_its_start() -> None:
    pilots, world = awaiting_pilots()
    log = fly(pilots, world, 2.0)
    intents = [i for _, command in log for i in command.intents]
    assert len(intents) == 1 and intents[0].uav == 1 and intents[0].start_s == 0.0 and not intents[0].ended
    assert all(command.flags[0] & messages.AWAITING for _, command in log)
    assert world.position[0, 2] == 0.0 and not pilots.nav.armed[0]
    assert [text for _, _, text in pilots.notices] == [AWAITING_TEXT]
    points = np.reshape(intents[0].points, (-1, 3))
    assert points.tolist() == [[0, 0, 0], [0, 0, 20], [80, 0, 20], [80, 0, 0]]
    pilots.take_uspace(UspaceStep(tick=1, decisions=[Authorisation(uav=1, approved=True, start_s=5.0, delay_s=5.0,
                                                                   why="after b")]))
    log = fly(pilots, world, 3.0)  # to t = 5 s: still waiting, approved
    assert world.position[0, 2] == 0.0 and all(cmd.flags[0] & messages.AWAITING for _, cmd in log)
    log = fly(pilots, world, 40.0)
    took_off = next(obs.sim_time_ns for obs, cmd in log if cmd.flags[0] & messages.MOTORS) / 1e9
    landed = next(obs.sim_time_ns for obs, cmd in log if cmd.flags[0] & messages.PLAN_DONE) / 1e9
    assert 5.0 <= took_off <= 5.0 + 1.5 / TICKS_PER_S
    assert landed - 5.0 == pytest.approx(intents[0].times_s[-1], abs=2.0)  # the track's timing, as flown
    assert [i.ended for _, command in log for i in command.intents] == [True]  # its volumes released


def test_a_rejected_flight_is_given_up_on_the_ground() -> None:
    pilots, world = awaiting_pilots()
    fly(pilots, world, 0.5)
    pilots.take_uspace(UspaceStep(tick=1, decisions=[Authorisation(uav=1, approved=False, why="no start before")]))
    log = fly(pilots, world, 2.0)
    assert log[-1][1].flags[0] & messages.PLAN_DONE and not log[-1][1].flags[0] & messages.AWAITING
    assert world.position[0, 2] == 0.0 and not pilots.nav.armed[0]
    assert pilots.notices[-1][2] == "Flight not authorised: no start before"


def test_a_uav_a_ground_station_takes_while_it_waits_ends_its_intent() -> None:
    from pymavlink.dialects.v20 import common as mav

    from agents.core.cmd import Cmd
    from agents.core.nav import Driver

    pilots, world = awaiting_pilots()
    fly(pilots, world, 0.5)
    assert pilots.handler.handle(0, Cmd(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0), Driver.OPERATOR) == 0
    assert pilots.handler.handle(0, Cmd(mav.MAV_CMD_NAV_TAKEOFF, z=pilots.handler.frames.amsl(10.0)),
                                 Driver.OPERATOR) == 0
    log = fly(pilots, world, 0.5)
    assert [i.ended for _, command in log for i in command.intents] == [True]
    assert not log[-1][1].flags[0] & messages.AWAITING
    pilots.take_uspace(UspaceStep(tick=9, decisions=[Authorisation(uav=1, approved=True, start_s=1.0)]))
    assert [i.ended for i in pilots.authorisation.drain()] == [True]  # an approval no longer wanted is handed back


def test_an_approval_without_a_start_is_not_taken_and_an_unanswered_flight_asks_again() -> None:
    pilots, world = awaiting_pilots()
    fly(pilots, world, 0.5)
    pilots.take_uspace(UspaceStep(tick=1, decisions=[Authorisation(uav=1, approved=True, start_s=math.nan)]))
    log = fly(pilots, world, 10.0)
    assert all(cmd.flags[0] & messages.AWAITING for _, cmd in log) and world.position[0, 2] == 0.0
    asked = [(obs.sim_time_ns / 1e9, i.ended) for obs, cmd in log for i in cmd.intents]
    assert asked == [(10.0, False)]  # asked again 10 s after the first


def test_a_published_constraint_joins_the_fence_and_a_malformed_one_is_refused() -> None:
    pilots, _ = awaiting_pilots()
    crane = Constraint(name="crane", kind="no-fly", floor_m=0, ceiling_m=50, centre_x=40, centre_y=0, radius_m=5)
    pilots.take_uspace(UspaceStep(tick=1, constraints=[crane]))
    assert [a.name for a in pilots.geofence.shared.areas] == ["crane"]
    assert pilots.geofence.shared.breached(np.array([[40.0, 0.0, 20.0], [0.0, 0.0, 20.0]]), 1.0).tolist() == \
        [True, False]
    pilots.take_uspace(UspaceStep(tick=2))
    assert pilots.geofence.shared.areas == ()
    with pytest.raises(UtsimError, match="floor 50 m not below ceiling 0 m"):
        pilots.take_uspace(UspaceStep(tick=3, constraints=[Constraint(name="x", kind="no-fly", floor_m=50,
                                                                      radius_m=1)]))


def test_the_track_of_a_plan_is_timed_as_guidance_flies_it() -> None:
    pilots, world = awaiting_pilots()
    pilots.step(world.observe())
    points, times = planned_track(pilots.plan, 0)
    assert points.shape == (4, 3) and (np.diff(times) > 0).all()
    assert times[2] - times[1] > 80 / 8  # 80 m at 8 m/s, and the approach's last metres


# --- whole runs ----------------------------------------------------------------------------------------------


def uspace_events(mcap: Path) -> list[tuple[float, str, int, str, float]]:
    out = []
    with open(mcap, "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages():
            if channel.topic.endswith("/events"):
                batch = EventBatch.FromString(message.data)
                out += [(batch.sim_time_ns / 1e9, EventKind.Name(e.kind), e.uav, e.detail, e.seconds)
                        for e in batch.events if e.kind in (EventKind.EVENT_AUTHORISED, EventKind.EVENT_REJECTED,
                                                            EventKind.EVENT_NONCONFORMING, EventKind.EVENT_TOOK_OFF)]
    return sorted(out)


def test_a_run_authorises_both_deliveries_and_the_second_takes_off_when_its_delay_is_over(tmp_path: Path) -> None:
    runs = []
    for k in range(2):
        done = utsim(["run", str(CROSSING), "--out", str(tmp_path / f"r{k}"), "--until", "30"], timeout_s=240)
        assert done.returncode == 0, done.stderr
        runs.append(uspace_events(tmp_path / f"r{k}" / "run.mcap"))
    assert runs[0] == runs[1]  # the same decisions, at the same sim times, from run to run
    decided = [e for e in runs[0] if e[1] == "EVENT_AUTHORISED"]
    assert [(e[0], e[2]) for e in decided] == [(0.1, 1), (0.1, 2)] and decided[0][4] == 0.0 and decided[1][4] > 5.0
    took_off = {e[2]: e[0] for e in runs[0] if e[1] == "EVENT_TOOK_OFF"}
    assert took_off[1] <= 0.5 and decided[1][4] <= took_off[2] <= decided[1][4] + 0.5
    assert not [e for e in runs[0] if e[1] == "EVENT_NONCONFORMING"]  # both flew inside their intents
    safety = json.loads((tmp_path / "r0" / "summary.json").read_text())["safety"]
    assert (safety["flights_authorised"], safety["flights_delayed"], safety["flights_rejected"]) == (2, 1, 0)
    assert safety["delay_max_s"] == pytest.approx(decided[1][4], abs=1e-3) and safety["los"] == 0


def test_a_run_whose_uspace_service_is_lost_ends_loudly(tmp_path: Path) -> None:
    out = tmp_path / "lost"
    proc = subprocess.Popen([*utsim_command(), "run", str(CROSSING), "--out", str(out), "--timeout", "3"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        pid = None
        deadline = time.monotonic() + 60
        while pid is None and time.monotonic() < deadline:  # once the run ticks (its flights authorised)
            pid = service_pid(out) if (out / "logs" / "progress.json").exists() else None
            time.sleep(0.1)
        assert pid is not None, "the run's U-space service never started"
        os.kill(pid, signal.SIGKILL)
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 1, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["end_reason"] == "U-space service lost" and summary["participants_lost"] == ["uspace/uspace"]


def utsim_command() -> list[str]:
    return [sys.executable, "-m", "utsim"]


def service_pid(out: Path) -> int | None:
    """The pid of the `utsim uspace` a run into `out` started (its stats file is in `out`), None before it starts."""
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            words = cmdline.read_bytes().split(b"\0")
        except OSError:
            continue
        if b"uspace" in words and any(str(out).encode() in w for w in words):
            return int(cmdline.parent.name)
    return None


def test_a_constraint_pushed_at_run_time_is_in_force_until_withdrawn_and_remote_id_answers(tmp_path: Path) -> None:
    out = tmp_path / "pushed"
    proc = subprocess.Popen([*utsim_command(), "run", str(CROSSING), "--out", str(out), "--pace", "3", "--until", "75"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        assert proc.stderr is not None
        said = ""
        while "world on " not in said:
            line = proc.stderr.readline()
            assert line, "utsim run ended before it said where its world listens"
            said += line
        run_id, endpoint = re.search(r"run (\S+), world on (\S+) ", said).groups()  # type: ignore[union-attr]
        where = ["--run-id", run_id, "--connect", endpoint]
        deadline = time.monotonic() + 60
        while not (out / "logs" / "progress.json").exists():
            assert time.monotonic() < deadline, "the run never ticked"
            time.sleep(0.1)
        # the first asks until its session has linked to the service (it learns where from the world): a while on
        # a loaded machine
        pushed = utsim(["constraint", *where, "--name", "crane", "--circle", "200,200,10", "--ceiling", "60",
                        "--timeout", "40"], timeout_s=60)
        assert pushed.returncode == 0 and "constraint 'crane' in force from the next tick" in pushed.stdout, \
            pushed.stderr
        again = utsim(["constraint", *where, "--name", "crane", "--circle", "200,200,10"])
        assert again.returncode != 0 and "already the name" in again.stderr
        bad = utsim(["constraint", *where, "--name", "x", "--polygon", "0,0;1,1"])
        assert bad.returncode != 0 and "a polygon of 2 points" in bad.stderr
        time.sleep(2.0)  # seconds of sim time, at --pace 3: Remote ID every second
        seen = utsim(["remote-id", *where, "--json"])
        assert seen.returncode == 0, seen.stderr
        flights = json.loads(seen.stdout)
        assert [f["uas_id"] for f in flights] == ["UTSIM0000000001", "UTSIM0000000002"]
        withdrawn = utsim(["constraint", *where, "--withdraw", "crane"])
        assert withdrawn.returncode == 0, withdrawn.stderr
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 0, stderr
    changes = []
    with open(out / "run.mcap", "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages():
            if channel.topic.endswith("/uspace/uspace/events"):
                batch = EventBatch.FromString(message.data)
                changes += [(EventKind.Name(e.kind), e.other, batch.sim_time_ns) for e in batch.events
                            if e.kind in (EventKind.EVENT_CONSTRAINT_ON, EventKind.EVENT_CONSTRAINT_OFF)]
    assert [(kind, name) for kind, name, _ in changes] == [("EVENT_CONSTRAINT_ON", "crane"),
                                                           ("EVENT_CONSTRAINT_OFF", "crane")]
    assert changes[1][2] - changes[0][2] >= 2e9  # in force for the seconds between the two commands
