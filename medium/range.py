"""Who hears a transmission: the range model of the Space Communication Medium.

A message reaches a receiver when the receiver is active (powered, not collided, not
lost), is not the sender, and lies within the sender's transmit range of the sender's
position. A broadcast has every other active UAV as candidate receiver; a unicast has
only its addressee. The decision is one pure, vectorized function over the whole tick:
k-d trees answer the broadcast neighbour queries (never N x N; when most UAVs broadcast,
one tree of senders and receivers joined with itself), unicasts are a row-wise distance
test, and every candidate link then passes the same exact distance test.

A receiver also only processes messages from within its processing radius (per UAV
type, growing with its speed, as the paper asks); `reach_m` lets fading models look
beyond the transmit range. Fading, congestion and latency (medium/fading.py,
congestion.py, latency.py) then thin and delay the links this returns.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from scipy.spatial import KDTree

from utsim.spatial import FAST_TREE

BROADCAST = -1
"""Receiver row of a broadcast message."""
NOWHERE = -2
"""Sender or receiver row of a UAV that is not in the frame: it has no position."""


@dataclass(frozen=True)
class Reach:
    """The links of one tick, ordered by message, then by receiver row.

    ``message`` and ``receiver`` have one entry per (message, receiver) delivery;
    ``delivered`` and ``dropped`` one entry per message.
    """

    message: np.ndarray    # (L,) int64 index into the tick's messages
    receiver: np.ndarray   # (L,) int64 row of the receiving UAV in the frame
    delivered: np.ndarray  # (M,) uint32 receivers reached
    dropped: np.ndarray    # (M,) uint32 active candidate receivers not reached
    distance_m: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (L,) sender-receiver distance

    @classmethod
    def nothing(cls, n_messages: int) -> Reach:
        empty = np.zeros(0, np.int64)
        zeros = np.zeros(n_messages, np.uint32)
        return cls(empty, empty, zeros, zeros.copy(), np.zeros(0))


class ReachModel(Protocol):
    """Decides which candidate receivers each message of a tick reaches."""

    def __call__(self, positions_m: np.ndarray, active: np.ndarray, sender: np.ndarray,
                 receiver: np.ndarray, tx_range_m: np.ndarray, receiver_radius_m: np.ndarray | None = None,
                 reach_factor: float = 1.0) -> Reach: ...


def reach(positions_m: np.ndarray, active: np.ndarray, sender: np.ndarray, receiver: np.ndarray,
          tx_range_m: np.ndarray, receiver_radius_m: np.ndarray | None = None, reach_factor: float = 1.0) -> Reach:
    """Range-only reach of M messages among N UAVs.

    Args:
        positions_m: (N, 3) UAV positions, metres, world frame.
        active: (N,) bool, the UAVs that can receive (powered, not collided, not lost).
        sender: (M,) int row of each message's sender, or NOWHERE.
        receiver: (M,) int row of each message's addressee, BROADCAST, or NOWHERE.
        tx_range_m: (M,) the sender's transmit range, metres; a receiver at exactly
            this distance is reached.
        receiver_radius_m: (N,) processing radius of each receiver, metres (None: unlimited).
        reach_factor: look for receivers out to this multiple of the transmit range.

    Returns:
        The links, ordered by message then receiver row, and per-message counts.
    """
    sender = np.asarray(sender, np.int64)
    receiver = np.asarray(receiver, np.int64)
    tx_range_m = np.asarray(tx_range_m, np.float64)
    active = np.asarray(active, bool)
    n_messages = sender.size
    if n_messages == 0:
        return Reach.nothing(0)
    pos = np.asarray(positions_m, np.float64).reshape(-1, 3)
    known = sender >= 0
    sender_active = np.zeros(n_messages, bool)
    sender_active[known] = active[sender[known]]

    # Candidates: every other active UAV for a broadcast, the active addressee for a unicast.
    is_bcast = receiver == BROADCAST
    unicast = ~is_bcast & (receiver >= 0)
    candidates = np.zeros(n_messages, np.int64)
    candidates[is_bcast] = int(active.sum()) - sender_active[is_bcast]
    uni_ok = np.zeros(n_messages, bool)
    uni_ok[unicast] = active[receiver[unicast]] & (receiver[unicast] != sender[unicast])
    candidates[unicast] = uni_ok[unicast]

    # Candidate links as one key each, message * N + receiver row: sorted keys order the links by message,
    # then receiver; the exact test below then runs once, on the sorted links.
    n_rows = max(len(pos), 1)
    keys: list[np.ndarray] = []
    bcast = np.flatnonzero(is_bcast & known)
    if bcast.size and active.any():
        keys.extend(_broadcast_keys(pos, active, sender, bcast, tx_range_m[bcast] * reach_factor, n_rows))
    uni = np.flatnonzero(unicast & known & uni_ok)
    if uni.size:
        keys.append(uni * n_rows + receiver[uni])
    key = np.concatenate(keys) if keys else np.zeros(0, np.int64)
    if key.size > 1 and not (key[1:] > key[:-1]).all():  # a self-joined group alone comes sorted already
        key = np.sort(key)  # 0.18 ms for 20,000 links at 1,500 UAVs; an argsort and its gathers, 0.6 ms
    msg, rx = np.divmod(key, n_rows)
    src = sender[msg]
    # np.take gathers (L, 3) rows in less than half the time of pos[rx]. The einsum is the distance every
    # link is judged by: it does not add x*x + y*y + z*z in that order (3% of random gaps differ in the last bit).
    gap = np.take(pos, rx, axis=0) - np.take(pos, src, axis=0)
    squared = np.einsum("ij,ij->i", gap, gap)
    limit_m = tx_range_m[msg] * reach_factor
    keep = (squared <= limit_m * limit_m) & (rx != src)
    msg, rx = msg[keep], rx[keep]
    distance = np.sqrt(squared[keep])
    if receiver_radius_m is not None and msg.size:
        heard = distance <= np.asarray(receiver_radius_m, float)[rx]
        msg, rx, distance = msg[heard], rx[heard], distance[heard]
    delivered = np.bincount(msg, minlength=n_messages).astype(np.uint32)
    dropped = (candidates - delivered).astype(np.uint32)
    return Reach(msg, rx, delivered, dropped, distance)


def _broadcast_keys(pos: np.ndarray, active: np.ndarray, sender: np.ndarray, bcast: np.ndarray, reach_m: np.ndarray,
                    n_rows: int) -> list[np.ndarray]:
    """Candidate link keys of the broadcasts `bcast` (ascending message indexes), one array per distinct reach.

    One query per distinct reach (one per UAV type, so a few long-range senders do not make every sender
    search as far), a little beyond it: the exact test on the links' distances follows. When a group's
    senders are at least half the receivers (the 1 Hz broadcast tick: every UAV), one tree of senders and
    receivers joined with itself (query_pairs finds each pair once) costs half as much as a query between a
    senders' and a receivers' tree: 2.4 against 4.8 ms for 2,763 broadcasts at 1,500 UAVs, 16 against 30 ms
    for 18,315 at 10,000. For a few senders (65 of 1,500 on the ticks between) the self-join would weigh
    every pair of receivers: 0.9 against 0.3 ms.
    """
    active_rows = np.flatnonzero(active)
    receivers: KDTree | None = None
    keys: list[np.ndarray] = []
    for r in np.unique(reach_m) if reach_m.min() < reach_m.max() else reach_m[:1]:
        group = bcast[reach_m == r]
        radius_m = float(r) * (1 + 1e-9) + 1e-9
        is_sender = np.zeros(len(pos), bool)
        is_sender[sender[group]] = True
        if 2 * np.count_nonzero(is_sender) >= active_rows.size:
            keys.append(_self_joined(pos, active, is_sender, sender[group], group, radius_m, n_rows))
            continue
        if receivers is None:
            receivers = KDTree(pos[active_rows], **FAST_TREE)
        pairs = KDTree(pos[sender[group]], **FAST_TREE).sparse_distance_matrix(
            receivers, radius_m, output_type="ndarray")
        keys.append(group[pairs["i"]] * n_rows + active_rows[pairs["j"]])
    return keys


def _self_joined(pos: np.ndarray, active: np.ndarray, is_sender: np.ndarray, src_rows: np.ndarray,
                 group: np.ndarray, radius_m: float, n_rows: int) -> np.ndarray:
    """Sorted candidate link keys of broadcasts `group` (ascending, sent from `src_rows`) within `radius_m`.

    The pairs of one tree of senders and receivers give each sender's receivers (CSR: sorted by sender,
    then receiver), and each message takes its sender's run of them.
    """
    rows = np.flatnonzero(active | is_sender)
    pairs = rows[KDTree(pos[rows], **FAST_TREE).query_pairs(radius_m, output_type="ndarray")]
    src = np.concatenate([pairs[:, 0], pairs[:, 1]])
    dst = np.concatenate([pairs[:, 1], pairs[:, 0]])
    hears = is_sender[src] & active[dst]
    src, dst = np.divmod(np.sort(src[hears] * n_rows + dst[hears]), n_rows)
    count = np.bincount(src, minlength=len(pos))
    start = np.cumsum(count) - count
    per_message = count[src_rows]
    first = np.cumsum(per_message) - per_message
    at = np.arange(int(per_message.sum())) - np.repeat(first - start[src_rows], per_message)
    return np.repeat(group, per_message) * n_rows + dst[at]
