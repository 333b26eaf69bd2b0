"""The medium's channel: range, processing radius, fading, congestion and latency in turn.

Each stage is a vectorized function over the tick's links (message, receiver pairs),
configured from the scenario's ``<environment><medium>``, weather and UAV types. What
each stage removes is counted per message: out of range, faded, congested.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from medium.congestion import admit
from medium.fading import Fading
from medium.latency import Latency
from medium.range import BROADCAST, NOWHERE, ReachModel, reach
from utsim.messages import LinkOutcome, MessageKind
from utsim.scenario import Scenario
from utsim.spatial import row_norm

_RNG_TAG = 0x4D454449  # "MEDI": the medium's own random stream


@dataclass(frozen=True)
class Links:
    """Links that got through one tick, and what happened to the rest, per message."""

    message: np.ndarray      # (L,) index into the tick's messages
    receiver: np.ndarray     # (L,) frame row of the receiver
    extra_ticks: np.ndarray  # (L,) ticks of latency beyond the pipeline's own
    delivered: np.ndarray    # (M,) receivers that will get it
    out_of_range: np.ndarray  # (M,)
    faded: np.ndarray        # (M,)
    congested: np.ndarray    # (M,)
    missed_message: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """(K,) message index of each receiver in range the message missed."""
    missed_receiver: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """(K,) frame row of that receiver."""
    missed_outcome: np.ndarray = field(default_factory=lambda: np.zeros(0, np.uint32))
    """(K,) LinkOutcome."""


@dataclass(frozen=True)
class Channel:
    fading: Fading = field(default_factory=Fading)
    slot_capacity: int = 0
    latency: Latency = field(default_factory=Latency)
    processing_radius_m: np.ndarray = field(default_factory=lambda: np.zeros(1))
    """(max id + 1,) base processing radius per UAV id (0: no limit)."""
    processing_per_mps: np.ndarray = field(default_factory=lambda: np.zeros(1))
    seed: int = 0
    step_s: float = 0.1
    """The control period: the medium's tick, seconds."""
    reach_model: ReachModel = reach

    @classmethod
    def for_scenario(cls, scenario: Scenario, seed: int | None = None) -> Channel:
        radio = scenario.radio
        n = len(scenario.uavs) + len(scenario.radio_sites) + 1  # sites have no processing limit
        base, per = np.zeros(n), np.zeros(n)
        for uav in scenario.uavs:
            base[uav.id] = uav.type.processing_radius_m
            per[uav.id] = uav.type.processing_radius_per_mps
        return cls(Fading(radio.fading, radio.path_loss_exponent, radio.shadowing_db,
                          radio.rain_db_per_km_per_mm_h, scenario.weather.rain_mm_per_h),
                   radio.slot_capacity(scenario.control_period_s), Latency(radio.latency_s, radio.latency_per_km_s),
                   base, per, scenario.seed if seed is None else seed, scenario.control_period_s)

    def receiver_radius(self, ids: np.ndarray, speed_mps: np.ndarray) -> np.ndarray | None:
        """(N,) processing radius of each frame row, inf where unlimited; None when nobody has a limit."""
        if not self.processing_radius_m.any():
            return None
        ids = np.clip(np.asarray(ids, np.int64), 0, self.processing_radius_m.size - 1)
        base = self.processing_radius_m[ids]
        return np.where(base > 0, base + self.processing_per_mps[ids] * speed_mps, np.inf)

    def links(self, tick: int, position: np.ndarray, velocity: np.ndarray, ids: np.ndarray, active: np.ndarray,
              sender: np.ndarray, receiver: np.ndarray, tx_range_m: np.ndarray, kinds: np.ndarray,
              priority: np.ndarray, site_range_m: np.ndarray | None = None) -> Links:
        """The links of M messages among the rows of a frame: N UAVs, then S radio sites.

        position, velocity, ids, active: one row per UAV, then one per site (`site_range_m` (S,) their ranges;
        None: no sites). A site hears a sender within its own range (or the sender's, if longer), and its own
        messages reach every UAV within its range, whatever the UAV's processing radius.
        """
        m = sender.size
        site_range_m = np.zeros(0) if site_range_m is None else np.asarray(site_range_m, float)
        n = len(ids) - site_range_m.size
        speed = row_norm(velocity) if velocity.size else np.zeros(len(ids))
        uav_active = active.copy()
        uav_active[n:] = False
        from_site = sender >= n
        to_uav = np.where(receiver >= n, NOWHERE, receiver)
        radius = self.receiver_radius(ids, speed)
        found = self.reach_model(position, uav_active, np.where(from_site, NOWHERE, sender), to_uav, tx_range_m,
                                 radius, self.fading.reach_factor)
        msg, rx, dist, link_range = found.message, found.receiver, found.distance_m, tx_range_m[found.message]
        dropped = found.dropped.astype(np.int64)
        if from_site.any():
            by_site = self.reach_model(position, uav_active, np.where(from_site, sender, NOWHERE), to_uav,
                                       tx_range_m, None, self.fading.reach_factor)
            dropped = np.where(from_site, by_site.dropped, dropped)
            msg, rx, dist = (np.concatenate([msg, by_site.message]), np.concatenate([rx, by_site.receiver]),
                             np.concatenate([dist, by_site.distance_m]))
            link_range = np.concatenate([link_range, tx_range_m[by_site.message]])
        if site_range_m.size:
            s_msg, s_rx, s_dist, s_range, s_missed = site_links(position, active, sender, receiver, tx_range_m,
                                                                site_range_m, self.fading.reach_factor)
            dropped = dropped + s_missed
            msg, rx, dist = np.concatenate([msg, s_msg]), np.concatenate([rx, s_rx]), np.concatenate([dist, s_dist])
            link_range = np.concatenate([link_range, s_range])
        if from_site.any() or site_range_m.size:  # reach gives links by message then receiver; merged, sort again
            order = np.lexsort((rx, msg))
            msg, rx, dist, link_range = msg[order], rx[order], dist[order], link_range[order]
        # receivers inside the link's range that fading loses count as faded; beyond it, out of range
        rng = np.random.default_rng([self.seed, tick, _RNG_TAG])
        through = self.fading.survive(dist, link_range, rng)
        inside = dist <= link_range
        lost = ~through & inside
        faded = np.bincount(msg[lost], minlength=m)
        faded_msg, faded_rx = msg[lost], rx[lost]
        out_of_range = dropped + np.bincount(msg[~through & ~inside], minlength=m)
        msg, rx, dist = rows_where(through, msg, rx, dist)
        if self.slot_capacity > 0:
            keep = admit(rx, kinds[msg] == MessageKind.MESSAGE_EMERGENCY, priority[msg], dist, msg,
                         self.slot_capacity)
        else:  # unlimited: skips gathering each link's priorities (0.06 ms a broadcast tick at 1,500 UAVs)
            keep = np.ones(msg.size, bool)
        congested = np.bincount(msg[~keep], minlength=m)
        missed_msg = np.concatenate([faded_msg, msg[~keep]])
        missed_rx = np.concatenate([faded_rx, rx[~keep]])
        outcome = np.concatenate([np.full(faded_msg.size, LinkOutcome.LINK_FADED, np.uint32),
                                  np.full(int((~keep).sum()), LinkOutcome.LINK_CONGESTED, np.uint32)])
        order = np.lexsort((missed_rx, missed_msg))
        msg, rx, dist = rows_where(keep, msg, rx, dist)
        delivered = np.bincount(msg, minlength=m)
        return Links(msg, rx, self.latency.extra_ticks(dist, self.step_s), delivered.astype(np.uint32),
                     out_of_range.astype(np.uint32), faded.astype(np.uint32), congested.astype(np.uint32),
                     missed_msg[order], missed_rx[order], outcome[order])


def rows_where(mask: np.ndarray, *columns: np.ndarray) -> tuple[np.ndarray, ...]:
    """The entries of each (L,) column where `mask` holds; the columns themselves when it holds for all.

    Most ticks nothing fades, congests or goes unrouted: not copying the links (20,000 at 1,500 UAVs) saves
    about 25 us per column each time.
    """
    if mask.all():
        return columns
    return tuple(column[mask] for column in columns)


def site_links(position: np.ndarray, active: np.ndarray, sender: np.ndarray, receiver: np.ndarray,
               tx_range_m: np.ndarray, site_range_m: np.ndarray, reach_factor: float = 1.0
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Links from M messages to the S radio sites, the last S rows (few: a dense M x S test).

    A link's range is the longer of the sender's transmit range and the site's range. Returns
    (message, receiver row, distance, link range) per candidate link within reach, and (M,) the
    active candidate sites out of reach.
    """
    s = site_range_m.size
    n = len(position) - s
    known = sender >= 0
    rows = np.arange(n, n + s)
    gap = position[rows][None, :, :] - position[np.where(known, sender, 0)][:, None, :]
    dist = np.sqrt(np.einsum("msk,msk->ms", gap, gap))
    link_range = np.maximum(tx_range_m[:, None], site_range_m[None, :])
    candidate = (known[:, None] & active[rows][None, :] & (rows[None, :] != sender[:, None])
                 & ((receiver[:, None] == BROADCAST) | (receiver[:, None] == rows[None, :])))
    within = candidate & (dist <= link_range * reach_factor)
    mi, si = np.nonzero(within)
    missed = (candidate & ~within).sum(axis=1)
    return mi.astype(np.int64), rows[si].astype(np.int64), dist[mi, si], link_range[mi, si], missed.astype(np.int64)
