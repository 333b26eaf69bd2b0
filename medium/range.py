"""Who hears a transmission: the range model of the Space Communication Medium.

A message reaches a receiver when the receiver is active (powered, not collided, not
lost), is not the sender, and lies within the sender's transmit range of the sender's
position. A broadcast has every other active UAV as candidate receiver; a unicast has
only its addressee. The decision is one pure, vectorized function over the whole tick:
a k-d tree of the active UAVs answers the broadcast neighbour queries (never N x N),
unicasts are a row-wise distance test.

A receiver also only processes messages from within its processing radius (per UAV
type, growing with its speed, as the paper asks); `reach_m` lets fading models look
beyond the transmit range. Fading, congestion and latency (medium/fading.py,
congestion.py, latency.py) then thin and delay the links this returns.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from scipy.spatial import cKDTree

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

    parts_msg: list[np.ndarray] = []
    parts_rx: list[np.ndarray] = []

    bcast = np.flatnonzero(is_bcast & known)
    active_rows = np.flatnonzero(active)
    if bcast.size and active_rows.size:
        # One pairwise query between the senders' and the receivers' trees per distinct reach (one per
        # UAV type, so a few long-range senders do not make every sender search as far), then the exact
        # test on the distances every link is judged by below.
        reach_m = tx_range_m[bcast] * reach_factor
        receivers = cKDTree(pos[active_rows], **FAST_TREE)
        for r in np.unique(reach_m):
            group = bcast[reach_m == r]
            pairs = cKDTree(pos[sender[group]], **FAST_TREE).sparse_distance_matrix(
                receivers, float(r) * (1 + 1e-9) + 1e-9, output_type="ndarray")
            msgs, rows = group[pairs["i"]], active_rows[pairs["j"]]
            gap = pos[rows] - pos[sender[msgs]]
            keep = (np.einsum("ij,ij->i", gap, gap) <= r * r) & (rows != sender[msgs])
            parts_msg.append(msgs[keep])
            parts_rx.append(rows[keep])

    uni = np.flatnonzero(unicast & known & uni_ok)
    if uni.size:
        gap = pos[receiver[uni]] - pos[sender[uni]]
        inside = np.einsum("ij,ij->i", gap, gap) <= (tx_range_m[uni] * reach_factor) ** 2
        parts_msg.append(uni[inside])
        parts_rx.append(receiver[uni[inside]])

    if parts_msg:
        msg = np.concatenate(parts_msg)
        rx = np.concatenate(parts_rx)
        order = np.argsort(msg * max(len(pos), 1) + rx)  # equal keys are equal links: any sort will do
        msg, rx = msg[order], rx[order]
    else:
        msg = rx = np.zeros(0, np.int64)
    if msg.size:
        gap = pos[rx] - pos[sender[msg]]
        distance = np.sqrt(np.einsum("ij,ij->i", gap, gap))
    else:
        distance = np.zeros(0)
    if receiver_radius_m is not None and msg.size:
        heard = distance <= np.asarray(receiver_radius_m, float)[rx]
        msg, rx, distance = msg[heard], rx[heard], distance[heard]
    delivered = np.bincount(msg, minlength=n_messages).astype(np.uint32)
    dropped = (candidates - delivered).astype(np.uint32)
    return Reach(msg, rx, delivered, dropped, distance)
