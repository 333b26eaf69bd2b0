"""What an agent host takes in: its rows of a StateFrame, delivery batches, what its UAVs heard."""

from __future__ import annotations

import ast
import threading
from pathlib import Path

import numpy as np
import pytest

from agents.comms.deliveries import Deliveries, media_of
from agents.comms.received import ReceivedTable
from agents.comms.rows import FrameRows
from utsim import messages
from utsim.errors import UtsimError

AGENTS_DIR = Path(__file__).resolve().parents[1] / "agents"


def frame(ids: list[int], tick: int = 1) -> messages.StateFrame:
    n = len(ids)
    position = np.array([[i, 10 * i, 100 * i] for i in ids], dtype=np.float32).reshape(n, 3)
    return messages.StateFrame(tick, tick * 20_000_000, 20_000_000, True, (), np.array(ids, dtype=np.uint32),
                               position, -position, np.full(n, messages.AIRBORNE, dtype=np.uint32),
                               np.ones(n, dtype=np.float32))


def message(sender: int, seq: int, sim_time_s: float, x: float = 0.0) -> messages.UavMessage:
    return messages.UavMessage(msg_id=sender << 32 | seq, kind=messages.MessageKind.Value("MESSAGE_PERIODIC"),
                               sender=sender, sim_time_ns=int(sim_time_s * 1e9),
                               position=messages.Vec3(x=x, y=1.0, z=2.0), speed_mps=3.0, priority=2, battery=0.5)


def batch(tick: int, deliveries: list[tuple[int, int]], msgs: list[messages.UavMessage]) -> messages.DeliveryBatch:
    """deliveries: (receiver id, index into msgs)."""
    receivers = np.array([r for r, _ in deliveries], dtype=np.uint32)
    index = np.array([i for _, i in deliveries], dtype=np.uint32)
    return messages.DeliveryBatch(tick, "agents", receivers, index, msgs)


def test_the_host_takes_its_rows_from_a_frame_by_id_in_any_order() -> None:
    rows = FrameRows(np.array([2, 5], dtype=np.uint32))
    obs = rows.observe(frame([5, 1, 2, 9]), 20_000_000)
    assert obs.position.tolist() == [[2, 20, 200], [5, 50, 500]]
    assert obs.velocity.tolist() == [[-2, -20, -200], [-5, -50, -500]]
    obs = rows.observe(frame([1, 2, 3, 4, 5]), 20_000_000)
    assert obs.position[:, 0].tolist() == [2, 5]


def test_a_uav_missing_from_the_frame_reads_as_removed() -> None:
    rows = FrameRows(np.array([1, 7], dtype=np.uint32))
    obs = rows.observe(frame([1, 2]), 20_000_000)
    assert obs.status.tolist() == [messages.AIRBORNE, messages.COLLIDED | messages.LOST]


def test_received_counts_and_last_message_per_sender() -> None:
    table = ReceivedTable(np.array([1, 2, 3], dtype=np.uint32))
    first = [message(7, 1, 5.0, x=1.0), message(8, 1, 5.0, x=2.0)]
    table.add(batch(251, [(1, 0), (2, 0), (2, 1), (99, 0)], first))
    second = [message(7, 2, 10.0, x=3.0)]
    table.add(batch(501, [(2, 0)], second))

    assert [table.count(i) for i in (1, 2, 3, 99)] == [1, 3, 0, 0]
    heard = table.heard_by(2)
    assert heard.sender.tolist() == [7, 8]
    assert heard.msg_id.tolist() == [7 << 32 | 2, 8 << 32 | 1]
    assert heard.position[:, 0].tolist() == [3.0, 2.0]
    assert heard.battery.tolist() == [0.5, 0.5]
    assert table.heard_by(1).msg_id.tolist() == [7 << 32 | 1]
    assert table.heard_by(3).sender.size == 0


def test_an_older_message_does_not_replace_a_newer_one() -> None:
    table = ReceivedTable(np.array([1], dtype=np.uint32))
    table.add(batch(10, [(1, 0)], [message(4, 2, 10.0)]))
    table.add(batch(11, [(1, 0), (1, 1)], [message(4, 1, 5.0), message(4, 3, 5.0)]))
    assert table.count(1) == 3
    assert table.heard_by(1).msg_id.tolist() == [4 << 32 | 2]


def test_lockstep_waits_for_the_listed_media_only() -> None:
    deliveries = Deliveries()
    assert media_of(["agents/a", "medium/m2", "recorder/r", "medium/m1"]) == ["medium/m1", "medium/m2"]
    arrived = threading.Event()

    def medium() -> None:
        arrived.wait()
        deliveries.put("medium/m1", batch(4, [], []))

    worker = threading.Thread(target=medium)
    worker.start()
    arrived.set()
    got = deliveries.lockstep(4, ["medium/m1"], timeout_s=10.0)
    worker.join()
    assert [b.tick for b in got] == [4]
    assert deliveries.lockstep(5, ["medium/m1"], timeout_s=0.05) == []


def test_real_time_takes_what_has_arrived_once() -> None:
    deliveries = Deliveries()
    deliveries.put("medium/m", batch(3, [], []))
    deliveries.put("medium/m", batch(4, [], []))
    assert [b.tick for b in deliveries.available(4)] == [3, 4]
    assert deliveries.available(5) == []


def test_the_agents_package_imports_only_the_contract() -> None:
    for path in AGENTS_DIR.glob("*.py"):
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            for name in names:
                assert name.split(".")[0] not in {"world", "medium", "recorder"}, f"{path.name} imports {name}"


def test_senders_not_heard_for_longer_than_the_keep_time_are_dropped() -> None:
    table = ReceivedTable(np.array([1], dtype=np.uint32))
    table.add(batch(50, [(1, 0)], [message(7, 1, 1.0)]))
    table.add(batch(1500, [(1, 0)], [message(8, 1, 30.0)]))  # 29 s later: both kept
    assert table.heard_by(1).sender.tolist() == [7, 8]
    table.add(batch(2000, [(1, 0)], [message(8, 2, 40.0)]))  # sender 7 last heard 39 s ago
    assert table.heard_by(1).sender.tolist() == [8]
    assert table.count(1) == 3  # what was received is still counted


def test_a_table_read_only_at_the_end_holds_what_one_read_after_every_batch_holds() -> None:
    """Batches wait unmerged until a read; merging them late must equal merging each as it came."""
    rng = np.random.default_rng(3)
    ids = np.arange(1, 21, dtype=np.uint32)
    eager, lazy = ReceivedTable(ids), ReceivedTable(ids)
    for tick in range(1, 200):
        msgs = [message(int(s), tick * 10 + k, float(rng.integers(max(tick - 5, 0), tick + 1)) * 0.1, x=float(k))
                for k, s in enumerate(rng.integers(1, 30, 6))]  # send times out of order, across batches
        b = batch(tick, [(int(r), int(i)) for r, i in zip(rng.integers(1, 22, 15), rng.integers(0, 6, 15))], msgs)
        eager.add(b)
        lazy.add(b)
        _ = eager.keys  # a read merges the waiting batches at once
    assert eager.keys.tolist() == lazy.keys.tolist()
    for name in eager.last.__dataclass_fields__:
        assert getattr(eager.last, name).tolist() == getattr(lazy.last, name).tolist(), name
    assert eager.counts.tolist() == lazy.counts.tolist()


def test_a_counting_table_counts_and_refuses_to_be_read_as_traffic() -> None:
    table = ReceivedTable(np.array([1, 2], dtype=np.uint32), keeps_traffic=False)
    table.add(batch(5, [(1, 0), (2, 0), (2, 0)], [message(7, 1, 0.1)]))
    assert table.counts.tolist() == [1, 2]
    with pytest.raises(UtsimError, match="keeps no traffic"):
        table.heard_by(2)


def test_a_new_host_takes_no_deliveries_from_before_its_first_frame() -> None:
    """A medium's cache hands a host that starts (again) the newest batch it published: a predecessor's."""
    deliveries = Deliveries()
    deliveries.put("medium/m1", batch(40, [], []))  # the last one for the host of that name before
    deliveries.start(100)
    deliveries.put("medium/m1", batch(41, [], []))
    deliveries.put("medium/m1", batch(99, [], []))
    assert [b.tick for b in deliveries.available(99)] == [99]
