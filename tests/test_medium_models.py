"""The medium's models: processing radius, fading (disk, log-distance, rain), congestion, latency."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import ndtr

from medium.channel import Channel
from medium.congestion import admit
from medium.delivery import HostMap, deliver
from medium.fading import Fading
from medium.latency import Held, Latency
from medium.range import BROADCAST, reach
from utsim.messages import POWERED, AgentStep, MessageKind, StateFrame, Transmissions, UavMessage


@pytest.mark.parametrize("model, distance, expected", [
    ("disk", 99.9, 1.0), ("disk", 100.0, 1.0), ("disk", 100.1, 0.0),
    ("logDistance", 100.0, 0.5),  # the transmit range is the median range
    ("logDistance", 50.0, float(ndtr(27 * np.log10(2) / 4))),
    ("logDistance", 200.0, float(ndtr(-27 * np.log10(2) / 4))),
])
def test_fading_probability_follows_the_formula(model: str, distance: float, expected: float) -> None:
    fading = Fading(model, path_loss_exponent=2.7, shadowing_db=4.0)
    assert fading.probability(np.array([distance]), np.array([100.0]))[0] == pytest.approx(expected)


@pytest.mark.parametrize("distance", [60.0, 100.0, 150.0])
def test_log_distance_drops_match_the_formula_statistically(distance: float) -> None:
    fading = Fading("logDistance", 2.7, 4.0)
    n = 20_000
    got = fading.survive(np.full(n, distance), np.full(n, 100.0), np.random.default_rng(5)).mean()
    p = float(fading.probability(np.array([distance]), np.array([100.0]))[0])
    assert abs(got - p) < 4 * np.sqrt(p * (1 - p) / n) + 1e-9


def test_rain_shortens_the_range() -> None:
    dry = Fading("disk", 2.7, 0.0, rain_db_per_km_per_mm_h=0.5, rain_mm_per_h=0.0)
    wet = Fading("disk", 2.7, 0.0, rain_db_per_km_per_mm_h=0.5, rain_mm_per_h=20.0)
    d = np.array([900.0])
    assert dry.probability(d, np.array([1000.0]))[0] == 1.0 and wet.probability(d, np.array([1000.0]))[0] == 0.0
    shadowed = Fading("logDistance", 2.7, 4.0, 0.5, 20.0)
    assert shadowed.probability(d, np.array([1000.0]))[0] < Fading("logDistance", 2.7, 4.0).probability(
        d, np.array([1000.0]))[0]


def test_congestion_keeps_emergencies_then_priority_then_nearest() -> None:
    receiver = np.array([7, 7, 7, 7, 7, 3])
    emergency = np.array([False, False, True, False, False, False])
    priority = np.array([1, 5, 1, 5, 1, 1])
    distance = np.array([10.0, 30.0, 50.0, 20.0, 5.0, 10.0])
    keep = admit(receiver, emergency, priority, distance, np.arange(6), capacity=2)
    assert keep.tolist() == [False, False, True, True, False, True]
    assert admit(receiver, emergency, priority, distance, np.arange(6), capacity=0).all()


@pytest.mark.parametrize("fixed, per_km, distance, ticks", [
    (0.0, 0.0, 500.0, 0), (0.02, 0.0, 0.0, 0), (0.05, 0.0, 0.0, 2), (0.0, 0.1, 1000.0, 4), (0.01, 0.01, 1000.0, 0),
])
def test_latency_in_whole_ticks(fixed: float, per_km: float, distance: float, ticks: int) -> None:
    assert Latency(fixed, per_km).extra_ticks(np.array([distance]), 0.02).tolist() == [ticks]


def test_processing_radius_grows_with_speed() -> None:
    pos = np.array([[0.0, 0, 10], [20.0, 0, 10], [20.0, 0, 10]])
    active = np.ones(3, bool)
    channel = Channel(processing_radius_m=np.array([0.0, 0.0, 10.0, 10.0]),
                      processing_per_mps=np.array([0.0, 0.0, 0.0, 2.0]))
    radius = channel.receiver_radius(np.array([1, 2, 3]), np.array([0.0, 0.0, 6.0]))
    assert radius.tolist() == [np.inf, 10.0, 22.0]
    links = reach(pos, active, np.array([0]), np.array([BROADCAST]), np.array([50.0]), radius)
    assert links.receiver.tolist() == [2] and links.dropped.tolist() == [1]


def frame(tick: int, positions: list[tuple[float, float, float]]) -> StateFrame:
    n = len(positions)
    return StateFrame(tick, tick * 20_000_000, 20_000_000, True, (), np.arange(1, n + 1, dtype=np.uint32),
                      np.array(positions, np.float32), np.zeros((n, 3), np.float32),
                      np.full(n, POWERED, np.uint32), np.ones(n, np.float32))


def hosts_for(n: int) -> HostMap:
    hosts = HostMap()
    hosts.update(AgentStep(0, "h", np.arange(1, n + 1, dtype=np.uint32), np.zeros((n, 3), np.float32),
                           np.zeros(n, np.uint32), np.ones(n, np.float32)))
    return hosts


def test_same_seed_same_drops_and_outcomes_add_up() -> None:
    rng = np.random.default_rng(1)
    positions = [tuple(p) for p in rng.uniform(-300, 300, size=(200, 3))]
    msgs = [UavMessage(msg_id=(i << 32) | 1, kind=MessageKind.MESSAGE_PERIODIC, sender=i, priority=1)
            for i in range(1, 201)]
    tx = np.full(201, 150.0)
    outputs = []
    for seed in (3, 3, 4):
        channel = Channel(Fading("logDistance", 2.7, 6.0), slot_capacity=5, seed=seed)
        outputs.append(deliver(frame(10, positions), "m", Transmissions.of(msgs), ["h"], tx, hosts_for(200), channel))
    a, b, c = outputs
    assert a.batches["h"].encode() == b.batches["h"].encode() and a.step.encode() == b.step.encode()
    assert a.batches["h"].encode() != c.batches["h"].encode()
    assert (a.step.delivered + a.step.dropped == 199).all()
    assert a.faded.sum() > 0 and a.congested.sum() > 0
    counts = np.bincount(a.batches["h"].receivers, minlength=201)
    assert counts.max() <= 5  # slot capacity per receiver


def test_emergency_gets_through_congestion_before_periodic_traffic() -> None:
    positions = [(0.0, 0.0, 10.0)] + [(float(i), 5.0, 10.0) for i in range(1, 11)]
    msgs = [UavMessage(msg_id=(i << 32) | 1, kind=MessageKind.MESSAGE_PERIODIC, sender=i, priority=9)
            for i in range(2, 11)]
    msgs.append(UavMessage(msg_id=(11 << 32) | 1, kind=MessageKind.MESSAGE_EMERGENCY, sender=11, priority=0))
    out = deliver(frame(3, positions), "m", Transmissions.of(msgs), ["h"], np.full(12, 100.0), hosts_for(11),
                  Channel(slot_capacity=1))
    batch = out.batches["h"]
    to_first = [batch.messages[int(k)] for r, k in zip(batch.receivers, batch.message_index) if r == 1]
    assert [m.kind for m in to_first] == [MessageKind.MESSAGE_EMERGENCY]


def test_latency_delivers_in_the_right_tick() -> None:
    positions = [(0.0, 0.0, 10.0), (100.0, 0.0, 10.0), (1000.0, 0.0, 10.0)]
    held = Held()
    channel = Channel(latency=Latency(0.0, 0.1), step_s=0.02)  # 0.1 s per km: 100 m -> 0.01 s, 1 km -> 0.1 s
    msg = UavMessage(msg_id=(1 << 32) | 1, kind=MessageKind.MESSAGE_PERIODIC, sender=1)
    tx = np.full(4, 2000.0)
    now = deliver(frame(5, positions), "m", Transmissions.of([msg]), ["h"], tx, hosts_for(3), channel, held)
    assert now.batches["h"].receivers.tolist() == [2] and now.step.delivered.tolist() == [2]
    for tick in (6, 7, 8):
        idle = deliver(frame(tick, positions), "m", Transmissions.empty(), ["h"], tx, hosts_for(3), channel, held)
        assert idle.batches["h"].receivers.size == 0
    later = deliver(frame(9, positions), "m", Transmissions.empty(), ["h"], tx, hosts_for(3), channel, held)
    assert later.batches["h"].receivers.tolist() == [3] and later.batches["h"].messages == [msg]
    assert len(held) == 0


def test_missed_receivers_in_range_are_named_with_their_outcome() -> None:
    rng = np.random.default_rng(2)
    positions = [tuple(p) for p in rng.uniform(-100, 100, size=(60, 3))]
    msgs = [UavMessage(msg_id=(i << 32) | 1, kind=MessageKind.MESSAGE_PERIODIC, sender=i) for i in range(1, 61)]
    channel = Channel(Fading("logDistance", 2.7, 6.0), slot_capacity=3, seed=1)
    out = deliver(frame(2, positions), "m", Transmissions.of(msgs), ["h"], np.full(61, 120.0), hosts_for(60), channel)
    step = out.step
    faded = np.bincount(step.missed_message[step.missed_outcome == 1], minlength=60)
    congested = np.bincount(step.missed_message[step.missed_outcome == 2], minlength=60)
    assert faded.tolist() == step.faded.tolist() and congested.tolist() == step.congested.tolist()
    assert step.faded.sum() > 0 and step.congested.sum() > 0
    delivered_pairs = set(zip(out.batches["h"].receivers.tolist(),
                              (out.batches["h"].messages[int(k)].sender for k in out.batches["h"].message_index)))
    missed_pairs = {(int(r), int(step.senders[k])) for k, r in zip(step.missed_message, step.missed_receiver)}
    assert not delivered_pairs & missed_pairs
    again = type(step).decode(step.encode())
    assert again.missed_receiver.tolist() == step.missed_receiver.tolist()


def test_delivery_order_does_not_depend_on_how_the_fleet_is_split() -> None:
    from medium.delivery import gather
    msgs = [UavMessage(msg_id=(i << 32) | 1, sender=i) for i in (3, 1, 2)]
    a = AgentStep(0, "a", np.array([1, 3], np.uint32), np.zeros((2, 3), np.float32), np.zeros(2, np.uint32),
                  np.ones(2, np.float32), [msgs[0], msgs[1]])
    b = AgentStep(0, "b", np.array([2], np.uint32), np.zeros((1, 3), np.float32), np.zeros(1, np.uint32),
                  np.ones(1, np.float32), [msgs[2]])
    assert [m.sender for m in gather([a, b])] == [m.sender for m in gather([b, a])] == [1, 2, 3]


def test_a_host_cannot_take_over_another_hosts_uavs() -> None:
    hosts = HostMap()
    mine = AgentStep(0, "a", np.array([1, 2], np.uint32), np.zeros((2, 3), np.float32), np.zeros(2, np.uint32),
                     np.ones(2, np.float32))
    rogue = AgentStep(0, "rogue", np.array([2, 3], np.uint32), np.zeros((2, 3), np.float32),
                      np.zeros(2, np.uint32), np.ones(2, np.float32))
    assert hosts.update(mine) == 0
    assert hosts.update(rogue) == 1  # UAV 2 stays with host a; UAV 3 was nobody's
    assert hosts.codes_of(np.array([1, 2, 3])).tolist() == [hosts.code("a"), hosts.code("a"), hosts.code("rogue")]
    assert hosts.update(mine) == 0  # the same host again (a restart under its name) keeps its UAVs
