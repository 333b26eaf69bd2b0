"""The message protocol's parts: requests and retries, answers, status changes, malfunctions, sites in the medium."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from helpers import DT_S, PointMassWorld

from agents.autopilot import Autopilots
from agents.comms.requests import Outbox
from agents.comms.status import StatusChanges
from agents.core.airframes import Airframes
from agents.safety.malfunction import Malfunctions
from medium.channel import Channel
from medium.delivery import HostMap, Sites, deliver
from utsim import messages
from utsim.errors import ScenarioError
from utsim.messages import POWERED, AgentStep, MessageKind, StateFrame, Transmissions, UavMessage
from utsim.scenario import load, loads
from utsim.scenario.model import Malfunction, MessageRules, Uav, UavType
from utsim.scenario.values import Source
from utsim.scenario.writer import dumps

ROOT = Path(__file__).resolve().parents[1]
STATIONS = ROOT / "scenarios" / "messages" / "stations.xml"
S = 1_000_000_000


def test_an_unanswered_request_is_sent_again_each_timeout_then_given_up() -> None:
    box = Outbox(MessageRules(request_timeout_s=1.0, request_retries=2))
    box.open(request_id=77, sender=9, target=3, text="setAltitude 40", now_ns=0)
    assert box.due(999_999_999) == ([], [])
    again, gone = box.due(S)
    assert [r.attempt for r in again] == [2] and gone == []
    again, gone = box.due(2 * S)
    assert [r.attempt for r in again] == [3] and gone == []
    again, gone = box.due(3 * S)
    assert again == [] and [r.request_id for r in gone] == [77] and not box.pending


def test_only_the_targets_ack_to_the_sender_answers_a_request() -> None:
    box = Outbox(MessageRules())
    box.open(77, sender=9, target=3, text="setSpeed 2", now_ns=0)
    assert box.answered(UavMessage(kind=MessageKind.MESSAGE_ACK, sender=4, receiver=9, request_id=77)) is None
    assert box.answered(UavMessage(kind=MessageKind.MESSAGE_ACK, sender=3, receiver=8, request_id=77)) is None
    assert box.answered(UavMessage(kind=MessageKind.MESSAGE_ACK, sender=3, receiver=9, request_id=77)).target == 3
    assert box.answered(UavMessage(kind=MessageKind.MESSAGE_ACK, sender=3, receiver=9, request_id=77)) is None


def _request(attempt: int, text: str) -> messages.DeliveryBatch:
    msg = UavMessage(msg_id=(6 << 32) | attempt, kind=MessageKind.MESSAGE_REQUEST, sender=6, receiver=3, text=text,
                     request_id=(6 << 32) | 1, attempt=attempt)
    return messages.DeliveryBatch(0, "agents", np.array([3], np.uint32), np.array([0], np.uint32), [msg])


def _fly_drone_3(ticks: int, requests: dict[int, tuple[int, str]]) -> tuple[Autopilots, PointMassWorld, list]:
    """drone 3 of stations.xml flown in a point-mass world; `requests` {tick: (attempt, text)} reach it then.

    Returns its autopilots, the world and the acknowledgements it sent.
    """
    scenario = load(STATIONS)
    pilots = Autopilots.for_scenario(scenario, [3])
    world = PointMassWorld([scenario.uav(3)])
    acks = []
    for tick in range(ticks):
        obs = world.observe()
        obs.status |= POWERED
        if tick in requests:
            pilots.receive(_request(*requests[tick]))
        command = pilots.step(obs)
        acks += [m for m in command.transmissions if m.kind == MessageKind.MESSAGE_ACK]
        world.apply(command)
    return pilots, world, acks


def test_a_retried_request_gets_the_same_answer_and_is_done_once() -> None:
    pilots, _, acks = _fly_drone_3(int(6.0 / DT_S), {200: (1, "setAltitude 40"), 260: (2, "setAltitude 40")})
    assert [(a.accepted, a.request_id, a.receiver) for a in acks] == [(True, (6 << 32) | 1, 6)] * 2
    done = [e for e in pilots.command_events() if "request from control" in e.detail]
    assert len(done) == 1
    assert pilots.nav.target[0, 2] == pytest.approx(40.0)


def test_a_heading_request_hands_the_uav_to_its_operator_on_that_heading() -> None:
    _, world, acks = _fly_drone_3(400, {200: (1, "setHeading 90")})
    assert [a.accepted for a in acks] == [True]
    east, north = world.velocity[0, 0], world.velocity[0, 1]
    assert east > 4.0 and abs(north) < 0.5  # compass 90: due east at cruise speed


@pytest.mark.parametrize("text, reason", [
    ("setAltitude 500", "outside 0..120 m"),
    ("setSpeed 40", "above its maximum speed"),
    ("gotoStation nowhere", "no station 'nowhere'"),
    ("land", "not understood"),
])
def test_requests_a_uav_cannot_obey_are_refused_with_the_reason(text: str, reason: str) -> None:
    _, _, acks = _fly_drone_3(150, {120: (1, text)})
    assert len(acks) == 1 and not acks[0].accepted and reason in acks[0].text


def _fleet(n: int) -> Airframes:
    return Airframes.of([Uav(i, f"u{i}", UavType(), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (), Source("t", 1))
                     for i in range(1, n + 1)])


def _obs(t_s: float, position: np.ndarray, velocity: np.ndarray):
    from agents.comms.rows import Observation

    n = len(position)
    status = np.full(n, POWERED | messages.AIRBORNE, np.uint32)
    frame = StateFrame(int(t_s / 0.02), int(t_s * S), 20_000_000, True, (), np.arange(1, n + 1, dtype=np.uint32),
                       position.astype(np.float32), velocity.astype(np.float32), status, np.ones(n, np.float32))
    return Observation(frame.tick, frame.sim_time_ns, frame.step_ns, position, velocity, status, frame)


def test_status_changes_ignore_a_wobble_and_report_a_climb_a_turn_and_a_newcomer() -> None:
    rules = MessageRules(status_check_s=0.2, altitude_change_m=2.0, direction_change_deg=15.0, speed_change_mps=1.0,
                         status_min_interval_s=1.0)
    changes = StatusChanges(_fleet(2), rules, np.array([20.0, 20.0]))
    far = np.array([[0.0, 0.0, 30.0], [500.0, 0.0, 30.0]])
    east = np.array([[5.0, 0.0, 0.0], [5.0, 0.0, 0.0]])
    rows, _ = changes.check(_obs(0.0, far, east))
    assert rows.size == 0  # the first look sets what is reported
    rng = np.random.default_rng(3)
    for k in range(1, 30):  # a controller's wobble: +-0.5 m, +-5 degrees, +-0.3 m/s
        turn = np.radians(rng.uniform(-5, 5))
        v = (5.0 + rng.uniform(-0.3, 0.3)) * np.array([np.cos(turn), np.sin(turn), 0.0])
        rows, _ = changes.check(_obs(0.2 * k, far + [0, 0, rng.uniform(-0.5, 0.5)], np.array([v, v])))
        assert rows.size == 0
    rows, texts = changes.check(_obs(6.2, far + [0.0, 0.0, 3.0], np.array([[0.0, 5.0, 0.0], [5.0, 0.0, 0.0]])))
    assert rows.tolist() == [0, 1] and texts[0] == "altitude,direction" and texts[1] == "altitude"
    rows, _ = changes.check(_obs(6.4, far + [0.0, 0.0, 9.0], east))
    assert rows.size == 0  # at most one message a second
    near = np.array([[0.0, 0.0, 33.0], [10.0, 0.0, 33.0]])
    rows, texts = changes.check(_obs(7.4, near, np.array([[0.0, 5.0, 0.0], [5.0, 0.0, 0.0]])))
    assert texts == ["detected:2", "detected:1"]


def test_random_malfunctions_follow_the_seed_not_the_split() -> None:
    rate = (Malfunction("gps", "land", Source("t", 1), rate_per_h=2.0),)
    whole = {s.row + 1: s.time_ns for s in Malfunctions(np.arange(1, 101), rate, seed=4).strikes}
    part = {int(np.arange(40, 61)[s.row]): s.time_ns for s in Malfunctions(np.arange(40, 61), rate, seed=4).strikes}
    assert part == {i: whole[i] for i in range(40, 61)}
    other = {s.row + 1: s.time_ns for s in Malfunctions(np.arange(1, 101), rate, seed=5).strikes}
    assert other != whole
    mean_h = np.mean(list(whole.values())) / S / 3600
    assert 0.35 < mean_h < 0.7  # exponential, 2 per hour: mean half an hour
    timed = Malfunctions(np.array([3, 4]), (Malfunction("motor", "land", Source("t", 1), uav=4, time_s=12.0),), 0)
    assert timed.due(11 * S) == [] and [s.row for s in timed.due(12 * S)] == [1] and timed.due(99 * S) == []


def _frame(positions: list[tuple[float, float, float]]) -> StateFrame:
    n = len(positions)
    return StateFrame(1, 20_000_000, 20_000_000, True, (), np.arange(1, n + 1, dtype=np.uint32),
                      np.array(positions, np.float32), np.zeros((n, 3), np.float32), np.full(n, POWERED, np.uint32),
                      np.ones(n, np.float32))


def test_a_ground_station_hears_within_its_own_range_and_reaches_past_processing_radii() -> None:
    positions = [(200.0, 0.0, 20.0), (400.0, 0.0, 20.0), (210.0, 0.0, 20.0)]
    sites = Sites(np.array([4], np.uint32), np.array([[0.0, 0.0, 2.0]]), np.array([300.0]))
    hosts = HostMap()
    hosts.update(AgentStep(0, "h", np.arange(1, 4, dtype=np.uint32), np.zeros((3, 3), np.float32),
                           np.zeros(3, np.uint32), np.ones(3, np.float32), sites=np.array([4], np.uint32)))
    tx = np.array([0.0, 50.0, 50.0, 50.0, 300.0])
    channel = Channel(processing_radius_m=np.array([0.0, 30.0, 30.0, 30.0, 0.0]), processing_per_mps=np.zeros(5))
    msgs = [UavMessage(msg_id=(i << 32) | 1, kind=MessageKind.MESSAGE_PERIODIC, sender=i) for i in (1, 2)]
    msgs.append(UavMessage(msg_id=(4 << 32) | 1, kind=MessageKind.MESSAGE_ADVISORY, sender=4))
    out = deliver(_frame(positions), "m", Transmissions.of(msgs), ["h"], tx, hosts, channel, sites=sites)
    batch = out.batches["h"]
    got = sorted((int(batch.messages[int(k)].sender), int(r)) for r, k in zip(batch.receivers, batch.message_index))
    # uav 1 reaches the station (200 m: its range, not the UAV's 50 m) and uav 3; uav 2 is 400 m out;
    # the station's advisory reaches uavs 1 and 3 although they process UAV traffic within 30 m only
    assert got == [(1, 3), (1, 4), (4, 1), (4, 3)]
    assert out.step.dropped.tolist() == [1, 3, 1]


def test_a_satellite_reaches_every_uav_in_its_footprint() -> None:
    scenario = load(STATIONS)
    assert Sites.of(scenario).position[1].tolist() == [0.0, 0.0, 0.0]  # measured from the ground below it
    positions = [(3000.0, 0.0, 50.0), (0.0, -4900.0, 20.0), (0.0, 5100.0, 20.0)]
    sites = Sites(np.array([4, 5], np.uint32), np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 0.0]]), np.array([300.0, 5000.0]))
    hosts = HostMap()
    hosts.update(AgentStep(0, "h", np.arange(1, 4, dtype=np.uint32), np.zeros((3, 3), np.float32),
                           np.zeros(3, np.uint32), np.ones(3, np.float32), sites=sites.ids))
    msg = UavMessage(msg_id=(5 << 32) | 1, kind=MessageKind.MESSAGE_ADVISORY, sender=5)
    out = deliver(_frame(positions), "m", Transmissions.of([msg]), ["h"], np.array([0.0, 50, 50, 50, 300, 5000]), hosts,
                  Channel(), sites=sites)
    assert sorted(out.batches["h"].receivers.tolist()) == [1, 2, 4]  # the UAVs inside and the ground station
    assert out.step.dropped.tolist() == [1]


def test_the_message_settings_round_trip_and_bad_ones_name_their_line(tmp_path: Path) -> None:
    scenario = load(STATIONS)
    assert scenario.messages.request_retries == 2 and scenario.malfunctions[0].uav == 4
    assert [(i.kind, i.target, i.time_s) for i in scenario.radio_sites[0].script] == [
        ("request", 3, 8.0), ("request", 2, 9.0), ("request", 5, 10.0)]
    assert [s.id for s in scenario.radio_sites] == [6, 7]
    assert loads(dumps(scenario), "again.xml") == scenario
    text = STATIONS.read_text()
    for bad, what in [
        (text.replace('time="12" response', 'time="12" ratePerHour="1" response'), "exactly one of"),
        (text.replace('to="drone 3"', 'to="drone 9"'), "'drone 9'"),
        (text.replace(">setAltitude 40<", ">land<"), "can be asked only to"),
        (text.replace('uav="drone 4"', 'uav="nobody"'), "'nobody'"),
        (text.replace('time="12" response', 'time="INF" response'), "finite"),
        (text.replace('time="8" to=', 'time="NaN" to='), "finite"),
    ]:
        with pytest.raises(ScenarioError) as err:
            loads(bad.encode(), "bad.xml")
        assert what in str(err.value) and "bad.xml:" in str(err.value)
