"""What each UAV has heard: message counts and the last message from every sender.

A compact, sorted struct-of-arrays table keyed by ``receiver_row << 32 | sender``,
one entry per (receiver, sender) pair heard in the last ``KEEP_S`` seconds (older
entries are dropped once a second of sim time, so the table does not grow with the
run); a receiver's entries are contiguous, so a sense-and-avoid plug-in reads its
neighbours as array slices. Batches wait in arrival order and merge in with numpy
(searchsorted) when the table is read, or once a second: a merge copies the whole
table, so a run that never reads it does not pay that every tick.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from agents.comms.rows import lookup
from utsim import messages
from utsim.errors import UtsimError

log = logging.getLogger(__name__)

KEEP_S = 30.0
"""How long a sender's last message is kept after it was sent, seconds of sim time."""
PRUNE_EVERY_NS = 1_000_000_000

_SHIFT = np.uint64(32)


@dataclass
class Heard(messages.Columns):
    """Columns of last-heard messages, K entries (one per pair or per message)."""

    sender: np.ndarray       # (K,) uint32 sender UAV id
    msg_id: np.ndarray       # (K,) uint64
    kind: np.ndarray         # (K,) uint32 MessageKind
    tick: np.ndarray         # (K,) uint64 tick the message was sent in
    sim_time_ns: np.ndarray  # (K,) uint64 sim time it was sent at
    position: np.ndarray     # (K, 3) float32 metres, sender's position when sent
    direction: np.ndarray    # (K, 3) float32 unit vector (zero when hovering)
    speed_mps: np.ndarray    # (K,) float32
    priority: np.ndarray     # (K,) uint32
    battery: np.ndarray      # (K,) float32 charge 0..1

    @classmethod
    def empty(cls) -> Heard:
        return cls.of(messages.Transmissions.empty())

    @classmethod
    def of(cls, sent: messages.Transmissions) -> Heard:
        """The columns of `sent` a receiver keeps, in their order."""
        return cls(sender=sent.sender, msg_id=sent.msg_id, kind=sent.kind, tick=sent.tick,
                   sim_time_ns=sent.sim_time_ns, position=sent.position, direction=sent.direction,
                   speed_mps=sent.speed_mps, priority=sent.priority, battery=sent.battery)


class ReceivedTable:
    """Per-UAV receive counters and last message per (receiver, sender), for N receivers."""

    def __init__(self, ids: np.ndarray, uav_count: int | None = None, keeps_traffic: bool = True) -> None:
        self.ids = ids
        """(N,) uint32 receiver ids, ascending (the host's UAVs)."""
        self.counts = np.zeros(ids.size, dtype=np.uint64)
        """(N,) messages received by each UAV."""
        self._keys = np.zeros(0, dtype=np.uint64)
        self._last = Heard.empty()
        self._waiting: list[tuple[np.ndarray, Heard]] = []
        """Batches not merged yet: (keys, heard) in arrival order."""
        self.uav_count = uav_count
        """Senders above this id are radio sites: counted, but not kept as traffic (None: keep all)."""
        self.keeps_traffic = keeps_traffic
        """Whether the last message per pair is kept (False: only counted, for hosts that never read it)."""
        self.keep_ns = int(KEEP_S * 1e9)
        self._newest_ns = 0
        self._pruned_ns = 0

    def add(self, batch: messages.DeliveryBatch) -> int:
        """Merge a DeliveryBatch in; returns the number of deliveries kept."""
        if batch.receivers.size == 0:
            return 0
        rows, found = lookup(self.ids, batch.receivers.astype(np.uint32))
        if not found.all():
            log.debug("delivery batch of tick %d names %d receivers this host does not fly",
                      batch.tick, int((~found).sum()))
        rows, index = rows[found], batch.message_index[found].astype(np.int64)
        if rows.size == 0:
            return 0
        self.counts += np.bincount(rows, minlength=self.counts.size).astype(np.uint64)
        kept = int(rows.size)
        if not self.keeps_traffic:
            return kept
        heard = Heard.of(batch.messages).take(index)
        if self.uav_count is not None:
            traffic = heard.sender <= self.uav_count
            rows, heard = rows[traffic], heard.take(traffic)
            if rows.size == 0:
                return kept
        keys = (rows.astype(np.uint64) << _SHIFT) | heard.sender.astype(np.uint64)
        self._waiting.append((keys, heard))
        self._newest_ns = max(self._newest_ns, int(heard.sim_time_ns.max()))
        if self._newest_ns - self._pruned_ns >= PRUNE_EVERY_NS:
            self._prune()
        return kept

    @property
    def keys(self) -> np.ndarray:
        """(K,) ascending receiver_row << 32 | sender."""
        self._settle()
        return self._keys

    @property
    def last(self) -> Heard:
        """(K,) the last message of each key's sender heard by its receiver."""
        self._settle()
        return self._last

    def _settle(self) -> None:
        """Merge the waiting batches in, as if each had been merged when it came."""
        if not self.keeps_traffic:
            raise UtsimError("this received table only counts messages; it keeps no traffic to read")
        if not self._waiting:
            return
        waiting, self._waiting = self._waiting, []
        keys = np.concatenate([k for k, _ in waiting])
        heard = waiting[0][1] if len(waiting) == 1 else Heard.concatenate([h for _, h in waiting])
        # Keep one delivery per key: the newest (latest send time, then the later to arrive).
        order = np.lexsort((np.arange(keys.size), heard.sim_time_ns, keys))
        keys, heard = keys[order], heard.take(order)
        last = np.r_[keys[1:] != keys[:-1], True]
        self._merge(keys[last], heard.take(last))

    def _prune(self) -> None:
        """Drop the pairs whose last message is older than `keep_ns` (the table stays sorted)."""
        self._settle()
        self._pruned_ns = self._newest_ns
        fresh = self._last.sim_time_ns.astype(np.int64) >= self._newest_ns - self.keep_ns
        if not fresh.all():
            self._keys, self._last = self._keys[fresh], self._last.take(fresh)

    def _merge(self, keys: np.ndarray, heard: Heard) -> None:
        at = np.searchsorted(self._keys, keys)
        known = at < self._keys.size
        known[known] = self._keys[at[known]] == keys[known]
        # A known pair is overwritten unless the stored message is newer (media can deliver out of order).
        update = known.copy()
        update[known] = self._last.sim_time_ns[at[known]] <= heard.sim_time_ns[known]
        self._last.put(at[update], heard.take(update))
        fresh = ~known
        if fresh.any():
            self._keys = np.insert(self._keys, at[fresh], keys[fresh])
            self._last = self._last.insert(at[fresh], heard.take(fresh))

    def heard_by(self, receiver_id: int) -> Heard:
        """The last message from every sender the UAV `receiver_id` has heard, by sender id."""
        rows, found = lookup(self.ids, np.array([receiver_id], dtype=np.uint32))
        if not found[0]:
            return Heard.empty()
        keys = self.keys
        lo = np.searchsorted(keys, np.uint64(rows[0]) << _SHIFT)
        hi = np.searchsorted(keys, np.uint64(rows[0] + 1) << _SHIFT)
        return self.last.take(np.arange(lo, hi))

    def count(self, receiver_id: int) -> int:
        rows, found = lookup(self.ids, np.array([receiver_id], dtype=np.uint32))
        return int(self.counts[rows[0]]) if found[0] else 0
