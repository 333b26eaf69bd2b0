"""The Space Communication Medium: who hears what, and the service's tick protocol."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Iterator

import numpy as np
import pytest
from helpers.commands import rid, utsim
from helpers.fake_world import TIMEOUT_S, FakeWorld, Service

from medium.delivery import HostMap, active_mask, deliver, rows_of
from medium.range import BROADCAST, NOWHERE, reach
from medium.service import MediumConfig, main
from utsim.arrivals import StepArrivals
from utsim.messages import (
    AIRBORNE,
    COLLIDED,
    LOST,
    POWERED,
    AgentStep,
    DeliveryBatch,
    MediumStep,
    RunEnd,
    StateFrame,
    Transmissions,
    UavMessage,
)
from utsim.zconfig import ZenohOptions, free_port, loopback_endpoint, open_session, read_sim_time

ON = POWERED | AIRBORNE

# ---------------------------------------------------------------------------------------------
# The range filter, as a table. Three UAVs on the x axis at 0, 30 and 100 m unless a case says
# otherwise; transmit range 50 m.

LINE = [(0.0, 0.0, 10.0), (30.0, 0.0, 10.0), (100.0, 0.0, 10.0)]


@pytest.mark.parametrize(
    ("case", "positions", "status", "sender", "receiver", "tx_range_m", "reached", "dropped"),
    [
        ("broadcast in range", LINE, [ON, ON, ON], 0, BROADCAST, 50.0, [1], 1),
        ("broadcast out of range", LINE, [ON, ON, ON], 0, BROADCAST, 20.0, [], 2),
        ("broadcast reaches all in range", LINE, [ON, ON, ON], 1, BROADCAST, 75.0, [0, 2], 0),
        ("range boundary is inclusive", LINE, [ON, ON, ON], 0, BROADCAST, 30.0, [1], 1),
        ("sender never hears itself", [(5.0, 5.0, 5.0)] * 3, [ON, ON, ON], 1, BROADCAST, 50.0, [0, 2], 0),
        ("collided receiver excluded", LINE, [ON, ON | COLLIDED, ON], 0, BROADCAST, 200.0, [2], 0),
        ("unpowered receiver excluded", LINE, [ON, AIRBORNE, ON], 0, BROADCAST, 200.0, [2], 0),
        ("lost receiver excluded", LINE, [ON, ON | LOST, ON], 0, BROADCAST, 200.0, [2], 0),
        ("unicast in range", LINE, [ON, ON, ON], 0, 1, 50.0, [1], 0),
        ("unicast out of range", LINE, [ON, ON, ON], 0, 2, 50.0, [], 1),
        ("unicast to a collided UAV", LINE, [ON, ON | COLLIDED, ON], 0, 1, 50.0, [], 0),
        ("unicast to itself", LINE, [ON, ON, ON], 0, 0, 50.0, [], 0),
        ("unicast to a UAV not in the frame", LINE, [ON, ON, ON], 0, NOWHERE, 50.0, [], 0),
        ("sender not in the frame", LINE, [ON, ON, ON], NOWHERE, BROADCAST, 50.0, [], 3),
    ],
    ids=lambda v: v if isinstance(v, str) else None,
)
def test_range_filter(case: str, positions: list[tuple[float, float, float]], status: list[int], sender: int,
                      receiver: int, tx_range_m: float, reached: list[int], dropped: int) -> None:
    links = reach(np.array(positions, np.float32), active_mask(np.array(status, np.uint32)), np.array([sender]),
                  np.array([receiver]), np.array([tx_range_m]))
    assert links.receiver.tolist() == reached
    assert links.message.tolist() == [0] * len(reached)
    assert links.delivered.tolist() == [len(reached)]
    assert links.dropped.tolist() == [dropped]


@pytest.mark.parametrize("m, ranges", [
    (60, None),     # a few senders, many ranges: one query between the senders' and the receivers' trees each
    (1200, 2),      # most UAVs broadcast (the periodic tick), two ranges: one tree joined with itself each
])
def test_range_filter_matches_all_pairs_on_a_crowd(m: int, ranges: int | None) -> None:
    rng = np.random.default_rng(7)
    n = 400
    pos = rng.uniform(0, 300, (n, 3)).astype(np.float32)
    active = rng.random(n) > 0.2
    sender = rng.integers(0, n, m)
    receiver = np.where(rng.random(m) < (0.5 if ranges is None else 0.9), BROADCAST, rng.integers(0, n, m))
    tx = rng.uniform(10, 80, m) if ranges is None else rng.choice(rng.uniform(10, 80, ranges), m)
    links = reach(pos, active, sender, receiver, tx)

    dist = np.linalg.norm(pos[None, :, :].astype(np.float64) - pos[sender][:, None, :], axis=2)  # (m, n)
    wanted = active[None, :] & (np.arange(n)[None, :] != sender[:, None])
    wanted &= (receiver[:, None] == BROADCAST) | (np.arange(n)[None, :] == receiver[:, None])
    hit = wanted & (dist <= tx[:, None])
    expect_msg, expect_rx = np.nonzero(hit)
    assert links.message.tolist() == expect_msg.tolist()
    assert links.receiver.tolist() == expect_rx.tolist()
    assert links.delivered.tolist() == hit.sum(1).tolist()
    assert links.dropped.tolist() == (wanted.sum(1) - hit.sum(1)).tolist()


def test_lockstep_takes_exactly_the_listed_hosts_of_one_tick() -> None:
    arrivals = StepArrivals()
    for host, tick in [("h2", 3), ("h1", 3), ("h3", 3), ("h1", 4)]:
        arrivals.put(agent_step(tick, host, [], []))
    assert [(s.host, s.tick) for s in arrivals.lockstep(3, ["h2", "h1"], TIMEOUT_S)] == [("h1", 3), ("h2", 3)]
    assert [(s.host, s.tick) for s in arrivals.lockstep(4, ["h1", "h9"], 0.05)] == [("h1", 4)]


def test_real_time_takes_every_step_that_arrived_once() -> None:
    arrivals = StepArrivals()
    for host, tick in [("h2", 0), ("h1", 1), ("h1", 0), ("h1", 5)]:
        arrivals.put(agent_step(tick, host, [], []))
    assert [(s.host, s.tick) for s in arrivals.realtime(2)] == [("h1", 0), ("h1", 1), ("h2", 0)]
    assert arrivals.realtime(2) == []
    assert [(s.host, s.tick) for s in arrivals.realtime(6)] == [("h1", 5)]


def test_rows_of_maps_ids_to_frame_rows() -> None:
    assert rows_of(np.array([3, 1, 2]), np.array([1, 2, 3, 9])).tolist() == [1, 2, 0, NOWHERE]
    assert rows_of(np.zeros(0), np.array([1])).tolist() == [NOWHERE]


# ---------------------------------------------------------------------------------------------
# One tick, without zenoh.

def frame(tick: int, answered: tuple[str, ...] = (), status: list[int] | None = None,
          positions: list[tuple[float, float, float]] = LINE, lockstep: bool = True) -> StateFrame:
    n = len(positions)
    return StateFrame(tick=tick, sim_time_ns=tick * 20_000_000, step_ns=20_000_000, lockstep=lockstep,
                      answered=answered, ids=np.arange(1, n + 1, dtype=np.uint32),
                      position=np.array(positions, np.float32), velocity=np.zeros((n, 3), np.float32),
                      status=np.array(status or [ON] * n, np.uint32), battery=np.ones(n, np.float32))


def message(seq: int, sender: int, receiver: int = 0, tick: int = 0) -> UavMessage:
    return UavMessage(msg_id=(sender << 32) | seq, kind=1, sender=sender, receiver=receiver, tick=tick,
                      priority=sender, text=f"m{seq}")


def agent_step(tick: int, host: str, ids: list[int], tx: list[UavMessage]) -> AgentStep:
    n = len(ids)
    return AgentStep(tick=tick, host=host, ids=np.array(ids, np.uint32), velocity=np.zeros((n, 3), np.float32),
                     flags=np.full(n, POWERED, np.uint32), battery=np.ones(n, np.float32), transmissions=tx)


def test_deliver_batches_per_host_and_reports_outcomes() -> None:
    hosts = HostMap()
    steps = [agent_step(0, "h1", [1], [message(1, 1)]),
             agent_step(0, "h2", [2, 3], [message(2, 2), message(3, 3, receiver=1)])]
    for step in steps:
        hosts.update(step)
    tx = np.array([0.0, 50.0, 50.0, 50.0])
    msgs = [m for s in steps for m in s.transmissions]
    out = deliver(frame(1), "m", Transmissions.of(msgs), ["h2", "h1", "h3"], tx, hosts)

    assert sorted(out.batches) == ["h1", "h2", "h3"]
    h1, h2, h3 = out.batches["h1"], out.batches["h2"], out.batches["h3"]
    assert (h1.receivers.tolist(), [m.text for m in h1.messages], h1.message_index.tolist()) == ([1], ["m2"], [0])
    assert (h2.receivers.tolist(), [m.text for m in h2.messages], h2.message_index.tolist()) == ([2], ["m1"], [0])
    assert (h3.receivers.size, h3.messages, h3.tick) == (0, [], 1)
    outcome = out.step
    assert outcome.tick == 1 and outcome.name == "m"
    assert outcome.msg_ids.tolist() == [(1 << 32) | 1, (2 << 32) | 2, (3 << 32) | 3]
    assert outcome.senders.tolist() == [1, 2, 3]
    assert outcome.priorities.tolist() == [1, 2, 3]
    assert outcome.delivered.tolist() == [1, 1, 0]
    assert outcome.dropped.tolist() == [1, 1, 1]
    assert MediumStep.decode(outcome.encode()).delivered.tolist() == [1, 1, 0]


def test_deliver_counts_receivers_of_unanswered_hosts_as_dropped() -> None:
    hosts = HostMap()
    hosts.update(agent_step(0, "h1", [1], []))
    hosts.update(agent_step(0, "h2", [2, 3], []))
    out = deliver(frame(1), "m", Transmissions.of([message(1, 1)]), ["h1"], np.array([0.0, 500.0, 500.0, 500.0]), hosts)
    assert list(out.batches) == ["h1"] and out.batches["h1"].receivers.size == 0
    assert (out.step.delivered.tolist(), out.step.dropped.tolist(), out.unroutable) == ([0], [2], 2)


def test_deliver_without_messages_still_answers_every_host() -> None:
    out = deliver(frame(4), "m", Transmissions.empty(), ["a", "b"], np.zeros(4), HostMap())
    assert [(b.host, b.tick, b.receivers.size) for b in out.batches.values()] == [("a", 4, 0), ("b", 4, 0)]
    assert out.step.tick == 4 and out.step.msg_ids.size == 0


# ---------------------------------------------------------------------------------------------
# The service over zenoh, against a fake world in this test.

@pytest.fixture()
def world(request: pytest.FixtureRequest) -> Iterator[FakeWorld]:
    w = FakeWorld(f"medium-{request.node.name[-20:].replace('[', '-').replace(']', '')}")
    yield w
    w.close()


def test_medium_service_delivers_in_lockstep_and_exits_on_run_end(world: FakeWorld) -> None:
    keys = world.keys
    steps_out = world.listen(keys.step("medium", "medium"))
    deliveries = world.listen(keys.deliveries("medium", "*"))
    service = Service(main, MediumConfig(run_id=keys.run_id, wait_timeout_s=TIMEOUT_S),
                      ZenohOptions(connect=(world.endpoint,)))
    try:
        world.wait_alive("medium/medium")
        assert world.joined.get(timeout=TIMEOUT_S) == "medium/medium"

        def answers(tick: int, hosts: int) -> tuple[MediumStep, dict[str, DeliveryBatch]]:
            batches = {}
            for _ in range(hosts):
                sample = deliveries.get(timeout=TIMEOUT_S)
                batch = DeliveryBatch.decode(sample.payload.to_bytes())
                assert (batch.tick, read_sim_time(sample)) == (tick, tick * 20_000_000)
                batches[str(sample.key_expr).rsplit("/", 1)[1]] = batch
            sample = steps_out.get(timeout=TIMEOUT_S)
            step = MediumStep.decode(sample.payload.to_bytes())
            assert (step.tick, read_sim_time(sample)) == (tick, tick * 20_000_000)
            return step, batches

        # Garbage on every subscribed key is dropped; the medium carries on.
        world.put(keys.state, b"\xff\xff\xff", 0)
        world.put(keys.step("agents", "h1"), b"\x0a\x05ab", 0)
        world.put(keys.end, b"\xff", 0)

        world.put(keys.state, frame(0).encode(), 0)
        step0, batches0 = answers(0, hosts=0)
        assert step0.msg_ids.size == 0 and batches0 == {}

        world.put(keys.step("agents", "h1"), agent_step(0, "h1", [1], [message(1, 1)]).encode(), 0)
        world.put(keys.step("agents", "h2"),
                  agent_step(0, "h2", [2, 3], [message(2, 2), message(3, 3, receiver=1)]).encode(), 0)
        hosts = ("agents/h1", "agents/h2", "medium/medium")
        world.put(keys.state, frame(1, hosts).encode(), 20_000_000)
        step1, batches1 = answers(1, hosts=2)
        assert step1.delivered.tolist() == [1, 1, 0] and step1.dropped.tolist() == [1, 1, 1]
        assert [m.text for m in batches1["h1"].messages] == ["m2"] and batches1["h1"].receivers.tolist() == [1]
        assert [m.text for m in batches1["h2"].messages] == ["m1"] and batches1["h2"].receivers.tolist() == [2]

        # An empty sample on world/end parses as a RunEnd without a reason, and a stale RunEnd names a tick
        # already past: both are refused, and the medium still waits for the steps each frame lists.
        world.put(keys.end, b"", 0)
        world.put(keys.end, RunEnd(tick=0, sim_time_ns=0, reason="until").SerializeToString(), 0)
        time.sleep(0.3)  # the drops are not observable from outside; too short a wait could only hide the bug
        # Frame 2 comes before the AgentStep 1 it lists: the medium waits for it. UAV 2 has collided.
        world.put(keys.state, frame(2, ("agents/h1", "medium/medium"), status=[ON, ON | COLLIDED, ON]).encode(),
                  40_000_000)
        world.put(keys.step("agents", "h1"), agent_step(1, "h1", [1], [message(4, 1, tick=1)]).encode(), 20_000_000)
        step2, batches2 = answers(2, hosts=1)
        assert step2.msg_ids.tolist() == [(1 << 32) | 4] and step2.sent_ticks.tolist() == [1]
        assert (step2.delivered.tolist(), step2.dropped.tolist()) == ([0], [1])
        assert list(batches2) == ["h1"] and batches2["h1"].receivers.size == 0

        # A frame that does not follow (a skipped tick in lockstep) or claims real-time pacing is refused.
        world.put(keys.state, frame(4, ("agents/h1", "medium/medium")).encode(), 80_000_000)
        world.put(keys.state, frame(3, ("agents/h1", "medium/medium"), lockstep=False).encode(), 60_000_000)
        world.put(keys.step("agents", "h1"), agent_step(2, "h1", [1], []).encode(), 40_000_000)
        world.put(keys.state, frame(3, ("agents/h1", "medium/medium")).encode(), 60_000_000)
        assert answers(3, hosts=1)[0].tick == 3
        # One that skips ticks without the medium among those answered is the world gone on without it
        # (it was lost, cut off): it is taken, and the medium answers it.
        world.put(keys.step("agents", "h1"), agent_step(6, "h1", [1], []).encode(), 6 * 20_000_000)
        world.put(keys.state, frame(7, ("agents/h1",)).encode(), 7 * 20_000_000)
        assert answers(7, hosts=1)[0].tick == 7

        world.put(keys.end, RunEnd(tick=7, sim_time_ns=7 * 20_000_000, reason="until").SerializeToString(),
                  7 * 20_000_000)
        assert service.exit_code() == 0
    finally:
        service.close()


def test_medium_service_stops_on_request(world: FakeWorld) -> None:
    service = Service(main, MediumConfig(run_id=world.keys.run_id), ZenohOptions(connect=(world.endpoint,)))
    try:
        world.wait_alive("medium/medium")
        service.stop.set()
        assert service.exit_code() == 130
    finally:
        service.close()


MEDIUM_PROCESS = """
import sys
from medium.service import MediumConfig, main
from utsim.zconfig import ZenohOptions
sys.exit(main(MediumConfig(run_id=sys.argv[1]), ZenohOptions(connect=(sys.argv[2],))))
"""


def test_medium_process_exits_130_on_sigterm(world: FakeWorld) -> None:
    proc = subprocess.Popen([sys.executable, "-c", MEDIUM_PROCESS, world.keys.run_id, world.endpoint])
    try:
        world.wait_alive("medium/medium")
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(TIMEOUT_S) == 130
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_medium_service_in_real_time_delivers_what_arrived_once() -> None:
    world = FakeWorld("medium-real-time", lockstep=False)
    keys = world.keys
    steps_out = world.listen(keys.step("medium", "medium"))
    deliveries = world.listen(keys.deliveries("medium", "*"))
    service = Service(main, MediumConfig(run_id=keys.run_id), ZenohOptions(connect=(world.endpoint,)))
    try:
        world.wait_alive("medium/medium")
        positions = [(0, 0, 0), (0, 0, 0), (40, 0, 0)]
        world.put(keys.state, frame(0, ("agents/h1", "agents/h2"), lockstep=False, positions=positions).encode(), 0)
        steps_out.get(timeout=TIMEOUT_S)
        def first_outcome(start: int) -> tuple[int, MediumStep]:
            """Frames until the medium reports a message (nobody waits: a step goes out with the next frame)."""
            for tick in range(start, start + 100):
                world.put(keys.state, frame(tick, ("agents/h1", "agents/h2"), lockstep=False,
                                            positions=positions).encode(), tick * 20_000_000)
                step = MediumStep.decode(steps_out.get(timeout=TIMEOUT_S).payload.to_bytes())
                if step.msg_ids.size:
                    return tick, step
            raise AssertionError("the medium never handled the step")

        # h1's step carries a message of its own: once its outcome is out, the medium knows who flies UAV 1
        world.put(keys.step("agents", "h1"), agent_step(0, "h1", [1], [message(1, 1)]).encode(), 0)
        tick, _ = first_outcome(1)
        world.put(keys.step("agents", "h2"), agent_step(tick, "h2", [2, 3], [message(5, 3, receiver=1)]).encode(),
                  tick * 20_000_000)
        tick, outcome = first_outcome(tick + 1)
        assert outcome is not None and (outcome.delivered.tolist(), outcome.dropped.tolist()) == ([1], [0])
        received: dict[str, list[int]] = {}
        while len(received) < 2:  # the batches of that tick, on their own key, may trail the step
            batch = DeliveryBatch.decode(deliveries.get(timeout=TIMEOUT_S).payload.to_bytes())
            if batch.tick == outcome.tick:
                received[batch.host] = batch.receivers.tolist()
        assert received["h1"] == [1] and received["h2"] == []
        world.put(keys.end, RunEnd(tick=tick, sim_time_ns=tick * 20_000_000, reason="until").SerializeToString(),
                  tick * 20_000_000)
        assert service.exit_code() == 0
    finally:
        service.close()
        world.close()


def test_a_medium_that_no_world_admits_says_so_in_one_line_and_exits_2() -> None:
    run_id = rid("medium-no-world")
    result = utsim(["medium", "--run-id", run_id, "--join-timeout", "1", "--listen", loopback_endpoint(free_port())],
                   timeout_s=60)
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        f"utsim medium: no world answered on utsim/{run_id}/world/join/medium/medium within 1 s"]


def test_the_medium_stops_waiting_for_a_host_whose_token_goes(world: FakeWorld) -> None:
    """Frame 1 lists h1 as answered, but h1's AgentStep 0 never comes and its token goes: no 30 s wait."""
    keys = world.keys
    steps_out = world.listen(keys.step("medium", "medium"))
    host = open_session(ZenohOptions(connect=(world.endpoint,)))
    token = host.liveliness().declare_token(keys.alive("agents", "h1"))
    service = Service(main, MediumConfig(run_id=keys.run_id, wait_timeout_s=30.0), ZenohOptions(connect=(world.endpoint,)))
    try:
        world.wait_alive("medium/medium")
        world.put(keys.state, frame(0).encode(), 0)
        assert MediumStep.decode(steps_out.get(timeout=TIMEOUT_S).payload.to_bytes()).tick == 0
        world.put(keys.state, frame(1, ("agents/h1", "medium/medium")).encode(), 20_000_000)
        time.sleep(0.5)
        assert steps_out.empty()  # it waits for h1's step 0 while h1 is there
        gone_at = time.monotonic()
        token.undeclare()
        assert MediumStep.decode(steps_out.get(timeout=TIMEOUT_S).payload.to_bytes()).tick == 1
        assert time.monotonic() - gone_at < 5.0
    finally:
        service.close()
        host.close()
