"""The safety metrics of a run, counted from the world's events (the world finds them: world/separation.py).

Every loss of separation (LoS), near mid-air collision (NMAC) and conflict is a pair of
events, a start and an end, among the PairEvents columns of the world's EventBatches (the
world ends what is still open when the run ends); a recording cut short may hold a start
without its end, which then lasts to the last frame. Each UAV's least separation of the run
is one EVENT_MIN_SEPARATION Event at the end.

``summary.json["safety"]`` and every study row hold SAFETY_KEYS; ``utsim logs`` writes the
intervals as ``los`` and ``conflicts`` (LOS_COLUMNS, CONFLICT_COLUMNS).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

from utsim.messages import EventKind

SAFETY_KEYS = ("los", "los_time_s", "los_severity_mean", "los_severity_max", "los_uavs", "nmac", "nmac_time_s",
               "conflicts", "conflict_time_s", "min_separation_m", "min_separation_mean_m", "infringements",
               "no_fly_entries", "no_fly_time_s", "restricted_entries", "restricted_time_s", "keep_in_exits")
"""summary.json's "safety": counts of LoS (pairs' intervals), their summed duration, mean and largest
severity, the UAVs in at least one; NMAC count and duration; conflict count and duration; the least
separation of any UAV and the mean of each UAV's least (over the UAVs that came within reach); the airspace's
infringements (entries into no-fly zones and exits from keep-in zones), the entries into no-fly and restricted
zones and the time spent inside them, the exits from keep-in zones (an exit made by the zone closing or the run
ending is none)."""
USPACE_KEYS = ("flights_authorised", "flights_delayed", "delay_mean_s", "delay_max_s", "flights_rejected",
               "nonconforming", "nonconforming_time_s")
"""Added to "safety" when a U-space service decided on flights: flights approved, of them delayed, the mean and
largest delay over those approved; flights rejected; times a flight left its intent, and the time spent out."""
ZONE_COLUMNS = ("entered_s", "left_s", "duration_s", "uav", "zone", "kind", "why_left")
LOS_COLUMNS = ("start_s", "end_s", "duration_s", "uav", "other", "min_distance_m", "severity", "nmac",
               "open_at_end")
CONFLICT_COLUMNS = ("start_s", "end_s", "duration_s", "uav", "other", "predicted_cpa_m", "time_to_los_s",
                    "lost_separation", "open_at_end")

_STARTS: dict[int, str] = {EventKind.EVENT_LOS_START: "los", EventKind.EVENT_NMAC_START: "nmac",
                           EventKind.EVENT_CONFLICT_START: "conflict"}
_ENDS: dict[int, str] = {EventKind.EVENT_LOS_END: "los", EventKind.EVENT_NMAC_END: "nmac",
                         EventKind.EVENT_CONFLICT_END: "conflict"}
PAIR_EVENTS = {**{k: f"{v}_start" for k, v in _STARTS.items()}, **{k: f"{v}_end" for k, v in _ENDS.items()}}
"""Each pair event's name in the logs."""


def pair_events(batch: Any) -> Iterator[tuple[int, int, int, int, float, float, float, bool]]:
    """(kind, uav, other_uav, sim ns, distance m, severity, time to LoS s, open at end) of an EventBatch's
    PairEvents, row by row; a row of a kind that is no pair event's is left out, and columns of unequal
    length end with the shortest."""
    p = batch.pairs
    return (row for row in zip(p.kind, p.uav, p.other_uav, p.sim_time_ns, p.distance_m, p.severity,
                               p.time_to_los_s, p.open_at_end) if row[0] in PAIR_EVENTS)


@dataclass
class Interval:
    """One pair's LoS, NMAC or conflict: UAV ids a < b, sim ns."""

    what: str
    a: int
    b: int
    start_ns: int
    end_ns: int | None = None
    distance_m: float = 0.0
    """LoS, NMAC: the least horizontal distance; a conflict: the closest approach predicted at its start."""
    severity: float = 0.0
    time_to_los_s: float = 0.0
    """A conflict: in how long separation would be lost, as predicted at its start."""
    open_at_end: bool = False
    nmac: bool = False
    """A LoS: an NMAC of the pair began while it lasted. A conflict: a LoS of the pair began while it lasted."""

    @property
    def duration_ns(self) -> int:
        return 0 if self.end_ns is None else self.end_ns - self.start_ns


@dataclass
class Stay:
    """One UAV's time inside one zone of the airspace, sim ns."""

    uav: int
    zone: str
    kind: str
    start_ns: int
    end_ns: int | None = None
    why: str = ""
    """Why it ended, when not by the UAV leaving: 'the zone closed', 'the run ended', 'the recording ended'."""

    @property
    def duration_ns(self) -> int:
        return 0 if self.end_ns is None else self.end_ns - self.start_ns


_USPACE = (EventKind.EVENT_AUTHORISED, EventKind.EVENT_REJECTED, EventKind.EVENT_NONCONFORMING,
           EventKind.EVENT_CONFORMING)


@dataclass
class SafetyTally:
    """The pair events of a recording, read in order (`add`), and what they sum to (`totals`)."""

    done: list[Interval] = field(default_factory=list)
    open: dict[tuple[str, int, int], Interval] = field(default_factory=dict)
    least_m: dict[int, float] = field(default_factory=dict)
    """Each UAV's least separation (EVENT_MIN_SEPARATION)."""
    stays: list[Stay] = field(default_factory=list)
    inside: dict[tuple[int, str], Stay] = field(default_factory=dict)
    delays_s: list[float] = field(default_factory=list)
    """The delay of each flight a U-space service approved."""
    rejected: int = 0
    decided: bool = False
    nonconforming: int = 0
    out_since: dict[int, int] = field(default_factory=dict)
    out_ns: int = 0

    def zone(self, entered: bool, uav: int, zone: str, detail: str, at_ns: int) -> Stay | None:
        """EVENT_ZONE_ENTERED / _LEFT (detail: the zone's kind, then why it ended, if not by leaving); returns the
        stay it ends, if it ends one."""
        kind, _, why = detail.partition(", ")
        if entered:
            self.inside[(uav, zone)] = Stay(uav, zone, kind, at_ns)
            return None
        stay = self.inside.pop((uav, zone), None)
        if stay is not None:
            stay.end_ns, stay.why = at_ns, why
            self.stays.append(stay)
        return stay

    def take(self, batch: Any, batch_ns: int) -> None:
        """Every safety event of an EventBatch recorded at `batch_ns` (the pair columns, the least separations,
        the zones' entries and exits): the one way summary.json and the logs read them."""
        for row in pair_events(batch):
            self.add(*row)
        for event in batch.events:
            if event.kind == EventKind.EVENT_MIN_SEPARATION:
                self.least(event.uav, event.distance_m)
            elif event.kind in (EventKind.EVENT_ZONE_ENTERED, EventKind.EVENT_ZONE_LEFT):
                self.zone(event.kind == EventKind.EVENT_ZONE_ENTERED, event.uav, event.other, event.detail,
                          event.sim_time_ns or batch_ns)
            elif event.kind in _USPACE:
                self.uspace(event.kind, event.uav, event.seconds, batch_ns)

    def uspace(self, kind: int, uav: int, seconds: float, at_ns: int) -> None:
        """A U-space service's decision on a flight, or a flight leaving its intent or coming back."""
        if kind == EventKind.EVENT_AUTHORISED:
            self.decided = True
            self.delays_s.append(seconds)
        elif kind == EventKind.EVENT_REJECTED:
            self.decided = True
            self.rejected += 1
        elif kind == EventKind.EVENT_NONCONFORMING:
            self.nonconforming += 1
            self.out_since.setdefault(uav, at_ns)
        elif kind == EventKind.EVENT_CONFORMING and (since := self.out_since.pop(uav, None)) is not None:
            self.out_ns += at_ns - since

    def least(self, uav: int, distance_m: float) -> None:
        """EVENT_MIN_SEPARATION: `uav`'s least separation of the run."""
        self.least_m[uav] = distance_m

    def add(self, kind: int, uav: int, other_uav: int, at_ns: int, distance_m: float = 0.0, severity: float = 0.0,
            time_to_los_s: float = 0.0, open_at_end: bool = False) -> Interval | None:
        """One pair event (a row of `pair_events`); returns the interval it ends, if it ends one."""
        start, end = _STARTS.get(kind), _ENDS.get(kind)
        if start is not None:
            self.open[(start, uav, other_uav)] = Interval(start, uav, other_uav, at_ns, distance_m=distance_m,
                                                          time_to_los_s=time_to_los_s)
            if start == "nmac" and (los := self.open.get(("los", uav, other_uav))) is not None:
                los.nmac = True
            if start == "los" and (conflict := self.open.get(("conflict", uav, other_uav))) is not None:
                conflict.nmac = True
            return None
        if end is None:
            return None
        interval = self.open.pop((end, uav, other_uav), None)
        if interval is None:  # its start was not recorded (a recorder that joined late)
            return None
        interval.end_ns, interval.open_at_end = at_ns, bool(open_at_end)
        if end != "conflict":
            interval.distance_m, interval.severity = distance_m, severity
        self.done.append(interval)
        return interval

    def close(self, last_ns: int) -> list[Interval]:
        """What has no end in the recording ends at `last_ns` (the last frame), marked open at the end."""
        closed = sorted(self.open.values(), key=lambda i: (i.start_ns, i.a, i.b, i.what))
        for interval in closed:
            interval.end_ns, interval.open_at_end = max(last_ns, interval.start_ns), True
        self.done += closed
        self.open.clear()
        for stay in sorted(self.inside.values(), key=lambda s: (s.start_ns, s.uav, s.zone)):
            stay.end_ns, stay.why = max(last_ns, stay.start_ns), "the recording ended"
            self.stays.append(stay)
        self.inside.clear()
        for since in self.out_since.values():
            self.out_ns += max(last_ns - since, 0)
        self.out_since.clear()
        return closed

    def totals(self) -> dict[str, Any]:
        """SAFETY_KEYS, of the intervals ended so far."""
        def of(what: str) -> list[Interval]:
            return [i for i in self.done if i.what == what]

        def stays(kind: str) -> list[Stay]:
            return [s for s in self.stays if s.kind == kind]

        los, nmac, conflicts = of("los"), of("nmac"), of("conflict")
        no_fly, restricted = stays("no-fly"), stays("restricted")
        keep_in_exits = sum(1 for s in stays("keep-in") if not s.why)
        severities = [i.severity for i in los]
        least = list(self.least_m.values())
        return {
            "los": len(los),
            "los_time_s": round(sum(i.duration_ns for i in los) / 1e9, 3),
            "los_severity_mean": round(sum(severities) / len(severities), 4) if severities else None,
            "los_severity_max": round(max(severities), 4) if severities else None,
            "los_uavs": len({u for i in los for u in (i.a, i.b)}),
            "nmac": len(nmac),
            "nmac_time_s": round(sum(i.duration_ns for i in nmac) / 1e9, 3),
            "conflicts": len(conflicts),
            "conflict_time_s": round(sum(i.duration_ns for i in conflicts) / 1e9, 3),
            "min_separation_m": round(min(least), 3) if least else None,
            "min_separation_mean_m": round(sum(least) / len(least), 3) if least else None,
            "infringements": len(no_fly) + keep_in_exits,
            "no_fly_entries": len(no_fly),
            "no_fly_time_s": round(sum(s.duration_ns for s in no_fly) / 1e9, 3),
            "restricted_entries": len(restricted),
            "restricted_time_s": round(sum(s.duration_ns for s in restricted) / 1e9, 3),
            "keep_in_exits": keep_in_exits,
            **(self._uspace_totals() if self.decided else {}),
        }

    def _uspace_totals(self) -> dict[str, Any]:
        delays = self.delays_s
        return {
            "flights_authorised": len(delays),
            "flights_delayed": sum(1 for d in delays if d > 0),
            "delay_mean_s": round(sum(delays) / len(delays), 3) if delays else None,
            "delay_max_s": round(max(delays), 3) if delays else None,
            "flights_rejected": self.rejected,
            "nonconforming": self.nonconforming,
            "nonconforming_time_s": round(self.out_ns / 1e9, 3),
        }
