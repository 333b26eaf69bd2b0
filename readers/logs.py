"""The paper's logs, derived from a recording only: `utsim logs RUN.mcap --out DIR`.

Every table is written twice, as ``NAME.csv`` and ``NAME.jsonl`` (one JSON object a
row, same columns). Times are sim seconds; UAVs are named as in the scenario attached
to the recording (``uav<ID>`` when it has none).

=====================  ===========================================================  ==============================
file                   columns                                                      from
=====================  ===========================================================  ==============================
messages               time_s, msg_id, type, sender, priority, delivered, faded,    AgentStep transmissions (one
                       congested, beyond_reach                                      row per message), counts of
                                                                                    receivers from MediumStep
communication          time_s, msg_id, type, sender, receiver, outcome              DeliveryBatch (delivered);
                                                                                    the rest derived, see below
uav/<name>             time_s, event, other, detail                                 that UAV's events, messages
                                                                                    sent and received
active_uavs            time_s, active, airborne, on_ground, powered, collided,      every StateFrame
                       lost (utsim.messages.UAV_COUNTS)
collisions             time_s, uav, other, speed_mps                                EVENT_COLLIDED at its physics
                                                                                    step, speed from the frame before
satellite              time_s, satellite, event, other, detail                      what each satellite received,
                                                                                    sent, relayed
ground_stations        time_s, station, event, other, detail                        what each ground station
                                                                                    received, sent, requested
los                    start_s, end_s, duration_s, uav, other, min_distance_m,      EVENT_LOS_START/END (one row
                       severity, nmac, open_at_end                                  per pair's loss of separation)
conflicts              start_s, end_s, duration_s, uav, other, predicted_cpa_m,     EVENT_CONFLICT_START/END
                       time_to_los_s, lost_separation, open_at_end
trajectories           time_s, uav, x_m, y_m, z_m, vx_mps, vy_mps, vz_mps, state,   the StateFrames, every
                       battery                                                      `trajectory_period_s` (1 s)
zones                  entered_s, left_s, duration_s, uav, zone, kind, why_left     EVENT_ZONE_ENTERED/LEFT (one
                                                                                    row per stay in a zone)
=====================  ===========================================================  ==============================

The safety tables (readers/safety.py, docs/safety.md): ``los`` and ``conflicts`` hold one
row per interval of a pair (``uav`` the lower id), in the order they started;
``min_distance_m`` is the least horizontal distance during the loss of separation,
``severity`` 1 - that / the horizontal minimum, ``nmac`` whether a near mid-air collision
of the pair began during it; a conflict's ``lost_separation`` says whether the pair lost
separation while it was in conflict. ``open_at_end`` marks what was still going on when
the run (or the recording) ended. Trajectory ``state`` is ``collided``, ``lost``,
``airborne`` or ``on_ground``; positions and velocities are in the world frame (metres,
z up).

A message's receivers: ``delivered`` reached it; ``faded`` (in reach, lost to fading) and
``congested`` (in reach, no capacity left in the slot) did not; ``beyond_reach`` counts every
other active UAV, beyond the sender's range or the receiver's processing radius (or flown by
a host that did not answer): it grows with the fleet and is no loss.

Communication outcomes: ``delivered`` rows come from the DeliveryBatches; ``faded``
and ``congested`` from the receivers the MediumStep names as missed in range. Every
other receiver within the sender type's tx range that was active (powered, not collided
or lost) in the frame the medium used and did not get a broadcast is ``lost`` (beyond
the receiver's processing radius, its host did not answer, or its delivery was still
pending); UAVs beyond the range of a broadcast get no row, so the log grows with the
deliveries, not with messages times fleet. A unicast missed by its addressee is
``out_of_range`` when the addressee was beyond the range, otherwise ``lost``.

UAV events: ``detected``, ``out_of_range``, ``collided``, ``landed``, ``took_off``,
``powered_on``, ``powered_off``, ``plan_done`` (world events), ``command`` (a command
or request reached its autopilot), ``avoidance`` (a sense-and-avoid advisory),
``emergency`` (raised: battery or malfunction), ``sent`` and ``received`` (detail starts with the message type).

Site events (ground stations and satellites): ``received`` and ``emergency`` (an
emergency received; listed first among rows of the same time, as a site handles it
first), ``sent``, ``request`` (a request's life: sent, sent again, accepted, refused,
given up) and ``relay`` (a satellite passing an emergency on to the ground stations).
Messages sent by sites have no ``communication`` rows for receivers they missed.
"""

from __future__ import annotations

import csv
import json
import logging
import os
from collections import defaultdict, deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from scipy.spatial import KDTree

from readers.progress import reading
from readers.safety import (
    CONFLICT_COLUMNS,
    LOS_COLUMNS,
    PAIR_EVENTS,
    ZONE_COLUMNS,
    Interval,
    SafetyTally,
    Stay,
    pair_events,
)
from utsim.clock import s_to_ns
from utsim.errors import UtsimError
from utsim.messages import (
    COLLIDED,
    KIND_NAMES,
    LOST,
    POWERED,
    UAV_COUNTS,
    AgentStep,
    DeliveryBatch,
    EventBatch,
    EventKind,
    LinkOutcome,
    MediumStep,
    MessageKind,
    StateFrame,
    frame_rows,
    uav_counts,
)
from utsim.recording import Record, read_attachments, records
from utsim.scenario import Scenario, loads
from utsim.spatial import FAST_TREE, row_norm

log = logging.getLogger(__name__)

NS = 1_000_000_000

COLUMNS: dict[str, tuple[str, ...]] = {
    "messages": ("time_s", "msg_id", "type", "sender", "priority", "delivered", "faded", "congested", "beyond_reach"),
    "communication": ("time_s", "msg_id", "type", "sender", "receiver", "outcome"),
    "uav": ("time_s", "event", "other", "detail"),
    "active_uavs": ("time_s", *UAV_COUNTS),
    "collisions": ("time_s", "uav", "other", "speed_mps"),
    "satellite": ("time_s", "satellite", "event", "other", "detail"),
    "ground_stations": ("time_s", "station", "event", "other", "detail"),
    "los": LOS_COLUMNS,
    "conflicts": CONFLICT_COLUMNS,
    "zones": ZONE_COLUMNS,
    "trajectories": ("time_s", "uav", "x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps", "state", "battery"),
}
TRAJECTORY_PERIOD_S = 1.0
"""Sim seconds between two trajectory rows of a UAV (the default of `utsim logs --trajectory-period`)."""

UAV_EVENTS = {
    EventKind.EVENT_DETECTED: "detected",
    EventKind.EVENT_OUT_OF_RANGE: "out_of_range",
    EventKind.EVENT_COLLIDED: "collided",
    EventKind.EVENT_LANDED: "landed",
    EventKind.EVENT_TOOK_OFF: "took_off",
    EventKind.EVENT_POWERED_ON: "powered_on",
    EventKind.EVENT_POWERED_OFF: "powered_off",
    EventKind.EVENT_PLAN_DONE: "plan_done",
    EventKind.EVENT_COMMAND: "command",
    EventKind.EVENT_EMERGENCY: "emergency",
    EventKind.EVENT_REQUEST: "request",
    EventKind.EVENT_AVOIDANCE: "avoidance",
    EventKind.EVENT_ZONE_ENTERED: "zone_entered",
    EventKind.EVENT_ZONE_LEFT: "zone_left",
    EventKind.EVENT_AUTHORISED: "authorised",
    EventKind.EVENT_REJECTED: "not_authorised",
    EventKind.EVENT_NONCONFORMING: "nonconforming",
    EventKind.EVENT_CONFORMING: "conforming",
}
SITE_EVENTS = {EventKind.EVENT_REQUEST: "request", EventKind.EVENT_EMERGENCY: "relay"}
_FIRST = {"emergency": 0}
"""Sort rank of site log events within one time (emergencies first), others after."""

Row = tuple[Any, ...]


def seconds(ns: int) -> float:
    return round(int(ns) / NS, 6)


def scenario_of(path: str | os.PathLike[str]) -> Scenario | None:
    """The scenario attached to a recording, None when absent or unreadable."""
    for attachment in read_attachments(path):
        if attachment.media_type == "application/xml":
            try:
                return loads(bytes(attachment.data), attachment.name)
            except UtsimError as exc:
                log.warning("the attached scenario does not load (%s); UAVs are named by id", exc)
    return None


@dataclass
class Logs:
    """Every table, by name (``uav/<name>`` for the per-UAV logs); rows in time order."""

    tables: dict[str, list[Row]] = field(default_factory=dict)
    uav_names: dict[int, str] = field(default_factory=dict)

    def columns(self, table: str) -> tuple[str, ...]:
        return columns_of(table)

    def rows(self, table: str, rows: list[Row]) -> None:
        """More rows of `table`, after those it has (the sink :func:`derive` fills)."""
        self.tables.setdefault(table, []).extend(rows)

    def write(self, out_dir: str | os.PathLike[str]) -> list[Path]:
        """Write every table as CSV and JSON Lines under `out_dir`; returns the CSV paths."""
        files = LogFiles(out_dir)
        for table, rows in self.tables.items():
            files.rows(table, rows)
        return list(files.paths())


def columns_of(table: str) -> tuple[str, ...]:
    return COLUMNS["uav" if table.startswith("uav/") else table]


class LogFiles:
    """Tables written under `out_dir` as they come, each as ``NAME.csv`` and ``NAME.jsonl`` (the sink of
    :func:`write_logs`): a file is opened to append each batch of rows, so ten thousand UAVs' logs need no
    ten thousand open files, and nothing is held once written."""

    def __init__(self, out_dir: str | os.PathLike[str]) -> None:
        self.out = Path(out_dir)
        self.counts: dict[str, int] = {}
        """Rows written, by table."""

    def rows(self, table: str, rows: list[Row]) -> None:
        first = table not in self.counts
        if not rows and not first:
            return  # nothing to add: the files stay closed
        columns = columns_of(table)
        csv_path, jsonl_path = self.out / f"{table}.csv", self.out / f"{table}.jsonl"
        if first:
            csv_path.parent.mkdir(parents=True, exist_ok=True)
        with open(csv_path, "w" if first else "a", newline="") as stream:
            writer = csv.writer(stream)
            if first:
                writer.writerow(columns)
            writer.writerows(rows)
        with open(jsonl_path, "w" if first else "a") as stream:
            stream.writelines(json.dumps(dict(zip(columns, row))) + "\n" for row in rows)
        self.counts[table] = self.counts.get(table, 0) + len(rows)

    def paths(self) -> Iterable[Path]:
        return (self.out / f"{table}.csv" for table in self.counts)


class Sink(Protocol):
    """Where :func:`derive` puts each table's rows, in order, a batch at a time."""

    def rows(self, table: str, rows: list[Row]) -> None: ...


@dataclass
class _Sent:
    time_s: float
    msg_id: int
    kind: str
    sender: int
    priority: int
    delivered: int = 0
    faded: int = 0
    congested: int = 0
    beyond_reach: int = 0
    receiver: int = 0
    """The addressee of a unicast (request, ack, relay); 0 for a broadcast."""


def derive(path: str | os.PathLike[str], sink: Sink | None = None,
           trajectory_period_s: float = TRAJECTORY_PERIOD_S) -> Logs:
    """Every log of the recording at `path` (one pass over it), into `sink` as the reading goes, or into the
    Logs returned (their `tables` stay empty when a sink is given; `uav_names` is filled either way).

    A row is handed over once no earlier row of its table can still come: a sim second and a half after its
    time (a medium tick's misses are worked out CLASSIFY_AFTER_NS after it, other rows come within
    ROW_LATENESS_NS), in the order the whole table sorted at once would have, so what is held is a few
    seconds of rows, never the run's. Trajectory rows are one per UAV every `trajectory_period_s` of sim time
    (0: none); the safety tables, far shorter, are written at the end, in the order their intervals started.
    """
    derivation = _Derivation(path, sink, trajectory_period_s)
    handlers = derivation.handlers()
    for record in reading(records(path, list(handlers)), path):
        handlers[record.type_name](record, seconds(record.log_time_ns))
    return derivation.finish()


RecordHandler = Callable[[Record, float], None]
"""Takes one recorded message and its log time, seconds."""


class _Derivation:
    """The logs of one recording as its records come: what is held until it can be handed over in order."""

    def __init__(self, path: str | os.PathLike[str], sink: Sink | None, trajectory_period_s: float) -> None:
        scenario = scenario_of(path)
        self.names = {u.id: u.name for u in scenario.uavs} if scenario else {}
        self.tx_range = {u.id: u.type.tx_range_m for u in scenario.uavs} if scenario else {}
        self.sites = {s.id: s for s in scenario.radio_sites} if scenario else {}
        self.logs = Logs()
        self.out: Sink = sink if sink is not None else self.logs
        self.site_rows: dict[int, list[Row]] = defaultdict(list)   # rows not handed over yet, by site
        self.uav_rows: dict[int, list[Row]] = defaultdict(list)    # and by UAV
        self.sent: dict[int, _Sent] = {}   # messages whose row is not handed over yet, by msg_id
        self.active: list[Row] = []
        self.collisions: list[Row] = []
        self.trajectories: list[Row] = []
        self.safety = SafetyTally()
        self.trajectory_ns = s_to_ns(trajectory_period_s) if trajectory_period_s > 0 else 0
        self.next_trajectory_ns = 0
        self.delivered: list[Row] = []
        self.missed: list[Row] = []
        self.got: dict[int, set[int]] = defaultdict(set)  # receivers of each message whose misses are not worked out
        self.medium_ticks: deque[tuple[int, int, MediumStep]] = deque()  # (log time, tick, step) not classified yet
        self.frames: dict[int, StateFrame] = {}  # the last FRAMES_KEPT_NS of sim time's
        self.origin = {i: np.array(s.radio_position) for i, s in self.sites.items()}
        self.tx_range.update({i: s.range_m for i, s in self.sites.items()})
        self.uav_ids = sorted(set(self.names) - set(self.sites))
        self.site_tables = (("satellite", "satellite"), ("ground_stations", "groundStation"))
        for table in ("messages", "communication", *(f"uav/{self.name(i)}" for i in self.uav_ids), "active_uavs",
                      "collisions", *(t for t, _ in self.site_tables), "los", "conflicts", "zones",
                      *(("trajectories",) if self.trajectory_ns else ())):
            self.out.rows(table, [])  # every table, also one without rows
        # a delivery may be held past its tick by the channel's latency: its rows come that much later
        radio = scenario.radio if scenario else None
        farthest_km = max([*self.tx_range.values(), 0.0]) / 1000.0
        held_ns = s_to_ns(radio.latency_s + radio.latency_per_km_s * farthest_km) if radio else 0
        self.lag_ns = CLASSIFY_AFTER_NS + ROW_LATENESS_NS + held_ns
        self.handed_ns = 0
        self.logs.uav_names = {i: self.name(i) for i in self.uav_ids}

    def handlers(self) -> dict[str, RecordHandler]:
        """The recorded types read, each to its handler."""
        return {"StateFrame": self.on_frame, "EventBatch": self.on_events, "AgentStep": self.on_agent_step,
                "MediumStep": self.on_medium_step, "DeliveryBatch": self.on_deliveries}

    def name(self, uav_id: int) -> str:
        site = self.sites.get(int(uav_id))
        return site.name if site else self.names.get(int(uav_id), f"uav{int(uav_id)}")

    def rows_of(self, party: int) -> list[Row]:
        return self.site_rows[party] if party in self.sites else self.uav_rows[party]

    # --- the records ------------------------------------------------------------------------

    def on_frame(self, record: Record, t: float) -> None:
        frame = record.decode_as(StateFrame)
        self.active.append((t, *uav_counts(frame.status).values()))
        if self.trajectory_ns and frame.sim_time_ns >= self.next_trajectory_ns:
            self.next_trajectory_ns = (frame.sim_time_ns // self.trajectory_ns + 1) * self.trajectory_ns
            self.trajectories += _trajectory_rows(t, frame, self.name)
        self.frames[frame.tick] = frame
        self.classify(frame.sim_time_ns - CLASSIFY_AFTER_NS)
        if frame.sim_time_ns - self.handed_ns >= HAND_OVER_EVERY_NS:
            self.handed_ns = frame.sim_time_ns
            self.hand_over(seconds(frame.sim_time_ns - self.lag_ns))

    def on_events(self, record: Record, t: float) -> None:
        batch = record.decode_as(EventBatch)
        self.safety.take(batch, record.log_time_ns)
        for row in pair_events(batch):
            _pair_rows(row, self.rows_of, self.name)
        for event in batch.events:
            if event.kind == EventKind.EVENT_MIN_SEPARATION:
                when = seconds(event.sim_time_ns) if event.sim_time_ns else t
                self.rows_of(event.uav).append((when, "min_separation", event.other, f"{event.distance_m:.2f} m"))
                continue
            kind = (SITE_EVENTS if event.uav in self.sites else UAV_EVENTS).get(event.kind)
            if kind is None or not event.uav:
                continue
            when = seconds(event.sim_time_ns) if event.sim_time_ns else t  # a collision: its physics step
            self.rows_of(event.uav).append((when, kind, event.other, event.detail))
            if event.kind == EventKind.EVENT_COLLIDED:
                self.collisions.append((when, self.name(event.uav), event.other, self._speed_before(batch, event.uav)))

    def _speed_before(self, batch: EventBatch, uav: int) -> float:
        """The UAV's speed in the frame of the tick before (in the collision's own frame it has stopped)."""
        before = self.frames.get(int(batch.tick) - 1)
        if before is None:
            return 0.0
        rows = np.flatnonzero(before.ids == uav)
        return round(float(np.linalg.norm(before.velocity[rows[0]])), 3) if rows.size else 0.0

    def on_agent_step(self, record: Record, t: float) -> None:
        for tx in record.decode_as(AgentStep).transmissions:
            kind = KIND_NAMES.get(tx.kind, "unknown")
            when = seconds(tx.sim_time_ns) if tx.sim_time_ns else t
            self.sent[tx.msg_id] = _Sent(when, tx.msg_id, kind, tx.sender, tx.priority, receiver=tx.receiver)
            to = self.name(tx.receiver) if tx.receiver else "broadcast"
            self.rows_of(tx.sender).append((when, "sent", to, _detail(kind, tx)))

    def on_medium_step(self, record: Record, t: float) -> None:
        step = record.decode_as(MediumStep)
        for i, msg_id in enumerate(step.msg_ids.tolist()):
            entry = self.sent.get(msg_id)
            if entry is not None:
                faded = int(step.faded[i]) if step.faded.size else 0
                congested = int(step.congested[i]) if step.congested.size else 0
                entry.delivered += int(step.delivered[i])
                entry.faded += faded
                entry.congested += congested
                entry.beyond_reach += int(step.dropped[i]) - faded - congested
        self.medium_ticks.append((record.log_time_ns, step.tick, step))

    def on_deliveries(self, record: Record, t: float) -> None:
        batch = record.decode_as(DeliveryBatch)
        carried = list(batch.messages)
        for receiver, index in zip(batch.receivers.tolist(), batch.message_index.tolist()):
            m = carried[index]
            kind = KIND_NAMES.get(m.kind, "unknown")
            self.delivered.append((t, m.msg_id, kind, self.name(m.sender), self.name(receiver), "delivered"))
            self.got[m.msg_id].add(int(receiver))
            what = "emergency" if receiver in self.sites and kind == "emergency" else "received"
            self.rows_of(receiver).append((t, what, self.name(m.sender), _detail(kind, m)))

    # --- handing rows over ------------------------------------------------------------------

    def classify(self, through_ns: float) -> None:
        """The misses of every medium tick up to `through_ns`, whose deliveries have all been read; the frames
        no tick still to classify (nor a collision's speed) needs are let go."""
        due: list[tuple[int, int, Any]] = []
        while self.medium_ticks and self.medium_ticks[0][0] <= through_ns:
            due.append(self.medium_ticks.popleft())
        if due:
            self.missed.extend(_missed(due, self.frames, self.sent, self.got, self.tx_range, self.name, self.origin))
            for _, _, step in due:
                for msg_id in step.msg_ids.tolist():
                    self.got.pop(msg_id, None)
        oldest = self.medium_ticks[0][0] if self.medium_ticks else through_ns
        for tick in [k for k, f in self.frames.items() if f.sim_time_ns < min(oldest, through_ns) - FRAMES_KEPT_NS]:
            del self.frames[tick]

    def hand_over(self, before_s: float) -> None:
        """Every row whose time is before `before_s`, in each table's order."""
        out, name = self.out, self.name
        done = [e for e in self.sent.values() if e.time_s < before_s]
        for e in done:
            del self.sent[e.msg_id]
            self.got.pop(e.msg_id, None)  # (a delivery held past its tick's classification)
        out.rows("messages", sorted(((e.time_s, e.msg_id, e.kind, name(e.sender), e.priority, e.delivered, e.faded,
                                      e.congested, e.beyond_reach) for e in done), key=lambda r: (r[0], r[1])))
        (d_due, self.delivered), (m_due, self.missed) = _split(self.delivered, before_s), _split(self.missed, before_s)
        out.rows("communication", sorted(d_due + m_due, key=lambda r: (r[0], r[1], r[4])))
        for uav_id in sorted(self.uav_rows):
            due, self.uav_rows[uav_id] = _split(self.uav_rows[uav_id], before_s)
            if due:
                out.rows(f"uav/{name(uav_id)}", sorted(due))  # samples of one time arrive in any order
            if not self.uav_rows[uav_id]:
                del self.uav_rows[uav_id]
        due, self.active = _split(self.active, before_s)
        out.rows("active_uavs", due)
        due, self.collisions = _split(self.collisions, before_s)
        out.rows("collisions", sorted(due))
        due, self.trajectories = _split(self.trajectories, before_s)
        out.rows("trajectories", due)
        for table, site_kind in self.site_tables:
            due = []
            for i in [i for i in self.site_rows if self.sites[i].kind == site_kind]:
                rows, self.site_rows[i] = _split(self.site_rows[i], before_s)
                due += [(r[0], self.sites[i].name, *r[1:]) for r in rows]
            # emergencies first among rows of one time, as a site handles them first
            out.rows(table, sorted(due, key=lambda r: (r[0], _FIRST.get(r[2], 1), r[1:])))

    def finish(self) -> Logs:
        """The rest, once the recording has been read: the last misses, the safety tables, every row held."""
        self.classify(float("inf"))
        last = max(self.frames.values(), key=lambda f: f.sim_time_ns, default=None)
        self.safety.close(last.sim_time_ns if last is not None else 0)
        intervals = sorted(self.safety.done, key=lambda i: (i.start_ns, i.a, i.b))
        name = self.name
        self.out.rows("los", [_los_row(i, name) for i in intervals if i.what == "los"])
        self.out.rows("conflicts", [_conflict_row(i, name) for i in intervals if i.what == "conflict"])
        self.out.rows("zones", [_zone_row(s, name) for s in sorted(self.safety.stays,
                                                                   key=lambda s: (s.start_ns, s.uav, s.zone))])
        for uav_id in self.uav_rows:
            self.logs.uav_names.setdefault(uav_id, name(uav_id))
        self.hand_over(float("inf"))
        return self.logs


_STATES = ((COLLIDED, "collided"), (LOST, "lost"))


def _trajectory_rows(t: float, frame: StateFrame, name: Callable[[int], str]) -> list[Row]:
    """One row per UAV of `frame`, in id order."""
    p, v = np.round(frame.position.astype(float), 3), np.round(frame.velocity.astype(float), 3)
    state = np.where(p[:, 2] > 0.0, "airborne", "on_ground").astype(object)
    for bit, word in reversed(_STATES):
        state[(frame.status & bit) != 0] = word
    battery = np.round(frame.battery.astype(float), 4)
    return [(t, name(i), *pi, *vi, s, b) for i, pi, vi, s, b in zip(frame.ids.tolist(), p.tolist(), v.tolist(),
                                                                     state.tolist(), battery.tolist())]


def _pair_rows(row: tuple[int, int, int, int, float, float, float, bool], rows_of: Callable[[int], list[Row]],
               name: Callable[[int], str]) -> None:
    """A pair event into both UAVs' logs."""
    kind, uav, other, at_ns, distance_m, severity, time_to_los_s, _ = row
    what = PAIR_EVENTS[kind]
    detail = ""
    if what in ("los_end", "nmac_end"):
        detail = f"{distance_m:.2f} m" + (f", severity {severity:.3f}" if what == "los_end" else "")
    elif what == "conflict_start":
        detail = f"in {time_to_los_s:.1f} s, closest {distance_m:.2f} m"
    when = seconds(at_ns)
    rows_of(uav).append((when, what, name(other), detail))
    rows_of(other).append((when, what, name(uav), detail))


def _los_row(i: Interval, name: Callable[[int], str]) -> Row:
    end_ns = i.end_ns if i.end_ns is not None else i.start_ns
    return (seconds(i.start_ns), seconds(end_ns), seconds(i.duration_ns), name(i.a), name(i.b),
            round(i.distance_m, 3), round(i.severity, 4), int(i.nmac), int(i.open_at_end))


def _zone_row(stay: Stay, name: Callable[[int], str]) -> Row:
    end_ns = stay.end_ns if stay.end_ns is not None else stay.start_ns
    return (seconds(stay.start_ns), seconds(end_ns), seconds(stay.duration_ns), name(stay.uav), stay.zone, stay.kind,
            stay.why)


def _conflict_row(i: Interval, name: Callable[[int], str]) -> Row:
    end_ns = i.end_ns if i.end_ns is not None else i.start_ns
    return (seconds(i.start_ns), seconds(end_ns), seconds(i.duration_ns), name(i.a), name(i.b),
            round(i.distance_m, 3), round(i.time_to_los_s, 2), int(i.nmac), int(i.open_at_end))


def _split(rows: list[Row], before_s: float) -> tuple[list[Row], list[Row]]:
    """(the rows whose time is before `before_s`, the others), each in the order it had."""
    due = [r for r in rows if r[0] < before_s]
    if not due:
        return due, rows
    return due, [r for r in rows if r[0] >= before_s]


def _detail(kind: str, m: Any) -> str:
    """A message's type, id and, when it has one, its text (request, reason, advisory)."""
    text = f"{kind} msg_id={m.msg_id}"
    if m.kind in (MessageKind.MESSAGE_REQUEST, MessageKind.MESSAGE_ACK):
        text += f" request_id={m.request_id}"
    if m.kind == MessageKind.MESSAGE_ACK:
        text += " accepted" if m.accepted else " refused"
    return f"{text}: {m.text}" if m.text else text


CLASSIFY_AFTER_NS = 1_000_000_000
"""A medium tick's misses are worked out once the recording is a sim second past it: its deliveries (at its
own log time) have all been read by then."""
FRAMES_KEPT_NS = 1_000_000_000
"""How far back of the oldest tick still to classify frames are kept (a collision's speed is the frame before)."""
ROW_LATENESS_NS = 500_000_000
"""A row is handed over CLASSIFY_AFTER_NS, this long and the channel's longest latency (sim time) after its own
time: no earlier row of its table can come later (misses come CLASSIFY_AFTER_NS after their tick, a sample's rows
within a tick of its time, a held delivery its latency after its tick)."""
HAND_OVER_EVERY_NS = 1_000_000_000
"""How often (sim time) the rows old enough are handed over."""


def _missed(medium_ticks: Iterable[tuple[int, int, Any]], frames: dict[int, StateFrame], sent: dict[int, _Sent],
            got: dict[int, set[int]], tx_range: dict[int, float], name: Any,
            site_position: dict[int, np.ndarray] | None = None) -> list[Row]:
    """UAVs a message did not reach, classified from the frame the medium used.

    The candidates of a tick come at once: each broadcast's UAVs within its sender's range
    (one k-d tree query per distinct range), each unicast's addressee, and every miss the
    MediumStep names. `site_position`: where the medium measures a radio site's messages
    from, by site id.
    """
    site_position = site_position or {}
    out: list[Row] = []
    for log_ns, tick, step in medium_ticks:
        frame = frames.get(tick)
        if frame is None or not step.msg_ids.size:
            continue
        known = [(k, sent[m]) for k, m in enumerate(step.msg_ids.tolist()) if m in sent]
        if not known:
            continue
        ids = frame.ids.astype(np.int64)
        position = np.asarray(frame.position, np.float64)
        k = np.array([i for i, _ in known], np.int64)
        sender_row = frame_rows(ids, np.array([e.sender for _, e in known], np.int64))
        origin = np.full((k.size, 3), np.nan)
        origin[sender_row >= 0] = position[sender_row[sender_row >= 0]]
        for i, (_, e) in enumerate(known):
            if sender_row[i] < 0 and e.sender in site_position:
                origin[i] = site_position[e.sender]
        placed = ~np.isnan(origin[:, 0])
        reach = np.array([tx_range.get(e.sender, np.inf) for _, e in known])
        receiver = np.array([e.receiver for _, e in known], np.int64)
        # candidate (message, frame row) pairs
        parts = [_within_reach(position, origin, reach, placed & (receiver == 0))]
        addressed = placed & (receiver != 0)
        parts.append((np.flatnonzero(addressed), frame_rows(ids, receiver[addressed])))
        slot = np.full(step.msg_ids.size, -1, np.int64)
        slot[k] = np.arange(k.size)
        named_msg = slot[step.missed_message.astype(np.int64)]
        parts.append((named_msg, frame_rows(ids, step.missed_receiver.astype(np.int64))))
        msg = np.concatenate([p[0] for p in parts])
        row = np.concatenate([p[1] for p in parts])
        keep = (msg >= 0) & (row >= 0)
        pair = np.unique(msg[keep] * ids.size + row[keep])
        msg, row = pair // ids.size, pair % ids.size
        reached = [np.zeros(0, np.int64)]
        for i, (_, e) in enumerate(known):
            r = frame_rows(ids, np.fromiter(got.get(e.msg_id, ()), np.int64))
            reached.append(i * ids.size + r[r >= 0])  # receivers outside the frame (sites) are not candidates
        live = ((frame.status & POWERED) != 0) & ((frame.status & (COLLIDED | LOST)) == 0)
        missed = live[row] & placed[msg] & (row != sender_row[msg]) & ~np.isin(pair, np.concatenate(reached))
        msg, row = msg[missed], row[missed]
        distance = row_norm(position[row] - origin[msg])
        named = {(int(step.msg_ids[j]), int(r)): _LINK_OUTCOMES.get(int(o), "lost")
                 for j, r, o in zip(step.missed_message, step.missed_receiver, step.missed_outcome)}
        when = seconds(log_ns)
        for i, r, d in zip(msg.tolist(), row.tolist(), distance.tolist()):
            entry, rx = known[i][1], int(ids[r])
            outcome = named.get((entry.msg_id, rx), "out_of_range" if d > reach[i] else "lost")
            out.append((when, entry.msg_id, entry.kind, name(entry.sender), name(rx), outcome))
    return out


def _within_reach(position: np.ndarray, origin: np.ndarray, reach: np.ndarray,
                  chosen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(message, frame row) of every row within `reach` of the chosen messages' origins, one query per range."""
    msgs: list[np.ndarray] = [np.zeros(0, np.int64)]
    rows: list[np.ndarray] = [np.zeros(0, np.int64)]
    if not position.size:
        return msgs[0], rows[0]
    tree = KDTree(position, **FAST_TREE)
    for r in np.unique(reach[chosen]):
        which = np.flatnonzero(chosen & (reach == r))
        if not np.isfinite(r):  # no range known: every UAV is a candidate
            msgs.append(np.repeat(which, len(position)))
            rows.append(np.tile(np.arange(len(position)), which.size))
            continue
        close = KDTree(origin[which], **FAST_TREE).sparse_distance_matrix(tree, r, output_type="ndarray")
        msgs.append(which[close["i"]])
        rows.append(close["j"].astype(np.int64))
    return np.concatenate(msgs), np.concatenate(rows)


_LINK_OUTCOMES: dict[int, str] = {LinkOutcome.LINK_FADED: "faded", LinkOutcome.LINK_CONGESTED: "congested"}


def write_logs(mcap_path: str | os.PathLike[str], out_dir: str | os.PathLike[str],
               trajectory_period_s: float = TRAJECTORY_PERIOD_S) -> LogFiles:
    """Derive every log of a recording and write it under `out_dir` as it is derived (a few sim seconds of rows
    held at a time); what was written is in the returned LogFiles' `counts`."""
    files = LogFiles(out_dir)
    derive(mcap_path, files, trajectory_period_s)
    return files
