"""summary.json of a run, derived from its recording (never counted separately by the services)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from readers.safety import SafetyTally
from utsim.messages import (
    KIND_NAMES,
    UAV_COUNTS,
    AgentStep,
    EventBatch,
    EventKind,
    MediumStep,
    RunEnd,
    StateFrame,
    uav_counts,
)
from utsim.recording import Record, records


def summarize(mcap_path: str | Path, wall_time_s: float) -> dict[str, Any]:
    """The run in numbers (README, "Running a scenario", says what each means).

    ``at_end`` counts the fleet in the last frame (utsim.messages.UAV_COUNTS). Of the
    messages, ``delivered``, ``faded``, ``congested`` and ``beyond_reach`` count receivers:
    reached; in reach but lost to fading; in reach but over the slot's capacity; and every
    other active UAV, beyond the sender's range or its own processing radius (or flown by
    a host that did not answer), which grows with messages times fleet and is no loss.
    """
    tally = _Tally()
    handlers = tally.handlers()
    for record in records(mcap_path, list(handlers)):
        handlers[record.type_name](record)
    return tally.summary(wall_time_s)


class _Tally:
    """The counts of one recording as its records come, each type through its handler."""

    def __init__(self) -> None:
        self.first_frame: Record | None = None
        self.last_frame: Record | None = None
        self.step_ns = 0
        self.gaps: list[list[float]] = []
        """[first, last] sim time of each run of frames not recorded (a recorder gone meanwhile)."""
        self.collided: set[int] = set()
        self.lost_participants: list[str] = []
        self.sent: Counter[str] = Counter()
        self.transmitted: dict[int, int] = {}
        """msg_id -> the tick it was sent in."""
        self.handled: set[int] = set()
        self.delivered = self.dropped = self.faded = self.congested = 0
        self.end_reason = ""
        self.end_tick: int | None = None
        self.refused = 0
        self.safety = SafetyTally()

    def handlers(self) -> dict[str, Callable[[Record], None]]:
        return {"StateFrame": self.on_frame, "EventBatch": self.on_events, "AgentStep": self.on_agent_step,
                "MediumStep": self.on_medium_step, "RunEnd": self.on_end, "RefusedSample": self.on_refused}

    def on_refused(self, record: Record) -> None:
        self.refused += 1

    def on_frame(self, record: Record) -> None:
        if self.last_frame is None:
            self.first_frame, self.step_ns = record, record.decode_as(StateFrame).step_ns
            missed_ns = (0, record.log_time_ns - self.step_ns)
        else:
            missed_ns = (self.last_frame.log_time_ns + self.step_ns, record.log_time_ns - self.step_ns)
        if missed_ns[1] >= missed_ns[0]:
            self.gaps.append([missed_ns[0] / 1e9, missed_ns[1] / 1e9])
        self.last_frame = record

    def on_events(self, record: Record) -> None:
        batch = record.decode_as(EventBatch)
        self.safety.take(batch, record.log_time_ns)
        for event in batch.events:
            if event.kind == EventKind.EVENT_COLLIDED:
                self.collided.add(event.uav)
            elif event.kind == EventKind.EVENT_PARTICIPANT_LOST:
                self.lost_participants.append(event.other)

    def on_agent_step(self, record: Record) -> None:
        tx = record.decode_as(AgentStep).transmissions
        for kind, count in zip(*np.unique(tx.kind, return_counts=True)):
            self.sent[KIND_NAMES.get(int(kind), "unknown")] += int(count)
        self.transmitted.update(zip(tx.msg_id.tolist(), tx.tick.tolist()))

    def on_medium_step(self, record: Record) -> None:
        step = record.decode_as(MediumStep)
        self.delivered += int(step.delivered.sum())
        self.dropped += int(step.dropped.sum())
        self.faded += int(step.faded.sum())
        self.congested += int(step.congested.sum())
        self.handled.update(step.msg_ids.tolist())

    def on_end(self, record: Record) -> None:
        run_end = record.decode_as(RunEnd)
        self.end_reason, self.end_tick = run_end.reason, run_end.tick

    def summary(self, wall_time_s: float) -> dict[str, Any]:
        frame = self.last_frame.decode_as(StateFrame) if self.last_frame else None
        uavs = int(frame.ids.size) if frame else 0
        ticking_wall_s = ticked_s = 0.0
        if self.first_frame and self.last_frame:  # from the first frame to the last, as the recorder received them
            ticking_wall_s = (self.last_frame.publish_time_ns - self.first_frame.publish_time_ns) / 1e9
            ticked_s = (self.last_frame.log_time_ns - self.first_frame.log_time_ns) / 1e9
        last_tick = self.end_tick if self.end_tick is not None else (frame.tick if frame else 0)
        unhandled = [tick for msg_id, tick in self.transmitted.items() if msg_id not in self.handled]
        sent_at_end = sum(tick >= last_tick for tick in unhandled)  # sent in the last tick: no medium tick came after
        self.safety.close(frame.sim_time_ns if frame else 0)
        return {
            "uavs": uavs,
            "collided": len(self.collided),
            "at_end": uav_counts(frame.status) if frame else dict.fromkeys(UAV_COUNTS, 0),
            "sim_time_s": frame.sim_time_ns / 1e9 if frame else 0.0,
            "control_period_s": frame.step_ns / 1e9 if frame else None,
            "physics_step_s": (frame.physics_step_ns or frame.step_ns) / 1e9 if frame else None,
            "wall_time_s": round(wall_time_s, 3),
            "ticking_wall_s": round(ticking_wall_s, 3),
            "realtime_factor": round(ticked_s / ticking_wall_s, 3) if ticking_wall_s > 0 else None,
            "end_reason": self.end_reason,
            "participants_lost": self.lost_participants,
            "messages": {
                "sent": int(sum(self.sent.values())),
                "delivered": self.delivered,
                "faded": self.faded,
                "congested": self.congested,
                "beyond_reach": self.dropped - self.faded - self.congested,
                "lost": len(unhandled) - sent_at_end,
                "sent_at_end": sent_at_end,
                **{name: int(self.sent.get(name, 0)) for name in KIND_NAMES.values()},
            },
            "safety": self.safety.totals(),
            "refused_samples": self.refused,
            "unrecorded_s": self.gaps,
            "final_positions": {int(i): [round(float(v), 3) for v in p]
                                for i, p in zip(frame.ids, frame.position)} if frame and uavs <= 100 else {},
        }


def sweep_row(summary: Mapping[str, Any]) -> dict[str, float]:
    """One sweep CSV row from a run's summary.json."""
    uavs = int(summary["uavs"])
    collided = int(summary["collided"])
    messages = summary.get("messages", {})
    sent, received = int(messages.get("sent", 0)), int(messages.get("delivered", 0))
    return {"uavs": uavs, "collided": collided,
            "percent_collided": round(100.0 * collided / uavs, 3) if uavs else 0.0,
            "periodic_messages": int(messages.get("periodic", 0)), "sent_messages": sent,
            "received_messages": received, "total_messages": sent + received}
