"""summary.json of a run, derived from its recording (never counted separately by the services)."""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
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
from utsim.recording import records


def summarize(mcap_path: str | Path, wall_time_s: float) -> dict[str, Any]:
    """The run in numbers (README, "Running a scenario", says what each means).

    ``at_end`` counts the fleet in the last frame (utsim.messages.UAV_COUNTS). Of the
    messages, ``delivered``, ``faded``, ``congested`` and ``beyond_reach`` count receivers:
    reached; in reach but lost to fading; in reach but over the slot's capacity; and every
    other active UAV, beyond the sender's range or its own processing radius (or flown by
    a host that did not answer), which grows with messages times fleet and is no loss.
    """
    last_frame = None
    collided: set[int] = set()
    lost_participants: list[str] = []
    sent: Counter[str] = Counter()
    transmitted: dict[int, int] = {}
    """msg_id -> the tick it was sent in."""
    handled: set[int] = set()
    delivered = dropped = faded = congested = 0
    end_reason = ""
    end_tick: int | None = None
    first_frame = None
    refused = 0
    gaps: list[list[float]] = []
    """[first, last] sim time of each run of frames not recorded (a recorder gone meanwhile)."""
    step_ns = 0
    safety = SafetyTally()
    for record in records(mcap_path, ["StateFrame", "EventBatch", "AgentStep", "MediumStep", "RunEnd",
                                      "RefusedSample"]):
        if record.type_name == "RefusedSample":
            refused += 1
        elif record.type_name == "StateFrame":
            if first_frame is None:
                first_frame, step_ns = record, record.decode_as(StateFrame).step_ns
                missed_ns = (0, record.log_time_ns - step_ns)
            else:
                missed_ns = (last_frame.log_time_ns + step_ns, record.log_time_ns - step_ns)  # type: ignore[union-attr]
            if missed_ns[1] >= missed_ns[0]:
                gaps.append([missed_ns[0] / 1e9, missed_ns[1] / 1e9])
            last_frame = record
        elif record.type_name == "EventBatch":
            batch = record.decode_as(EventBatch)
            safety.take(batch, record.log_time_ns)
            for event in batch.events:
                if event.kind == EventKind.EVENT_COLLIDED:
                    collided.add(event.uav)
                elif event.kind == EventKind.EVENT_PARTICIPANT_LOST:
                    lost_participants.append(event.other)
        elif record.type_name == "AgentStep":
            tx = record.decode_as(AgentStep).transmissions
            for kind, count in zip(*np.unique(tx.kind, return_counts=True)):
                sent[KIND_NAMES.get(int(kind), "unknown")] += int(count)
            transmitted.update(zip(tx.msg_id.tolist(), tx.tick.tolist()))
        elif record.type_name == "MediumStep":
            step = record.decode_as(MediumStep)
            delivered += int(step.delivered.sum())
            dropped += int(step.dropped.sum())
            faded += int(step.faded.sum())
            congested += int(step.congested.sum())
            handled.update(step.msg_ids.tolist())
        elif record.type_name == "RunEnd":
            run_end = record.decode_as(RunEnd)
            end_reason, end_tick = run_end.reason, run_end.tick
    frame = last_frame.decode_as(StateFrame) if last_frame else None
    uavs = int(frame.ids.size) if frame else 0
    at_end = uav_counts(frame.status) if frame else dict.fromkeys(UAV_COUNTS, 0)
    sim_time_s = frame.sim_time_ns / 1e9 if frame else 0.0
    ticking_wall_s = ticked_s = 0.0
    if first_frame and last_frame:  # from the first frame to the last, as the recorder received them
        ticking_wall_s = (last_frame.publish_time_ns - first_frame.publish_time_ns) / 1e9
        ticked_s = (last_frame.log_time_ns - first_frame.log_time_ns) / 1e9
    last_tick = end_tick if end_tick is not None else (frame.tick if frame else 0)
    unhandled = [tick for msg_id, tick in transmitted.items() if msg_id not in handled]
    sent_at_end = sum(tick >= last_tick for tick in unhandled)  # sent in the last tick: no medium tick came after
    safety.close(frame.sim_time_ns if frame else 0)
    return {
        "uavs": uavs,
        "collided": len(collided),
        "at_end": at_end,
        "sim_time_s": sim_time_s,
        "control_period_s": frame.step_ns / 1e9 if frame else None,
        "physics_step_s": (frame.physics_step_ns or frame.step_ns) / 1e9 if frame else None,
        "wall_time_s": round(wall_time_s, 3),
        "ticking_wall_s": round(ticking_wall_s, 3),
        "realtime_factor": round(ticked_s / ticking_wall_s, 3) if ticking_wall_s > 0 else None,
        "end_reason": end_reason,
        "participants_lost": lost_participants,
        "messages": {
            "sent": int(sum(sent.values())),
            "delivered": delivered,
            "faded": faded,
            "congested": congested,
            "beyond_reach": dropped - faded - congested,
            "lost": len(unhandled) - sent_at_end,
            "sent_at_end": sent_at_end,
            **{name: int(sent.get(name, 0)) for name in KIND_NAMES.values()},
        },
        "safety": safety.totals(),
        "refused_samples": refused,
        "unrecorded_s": gaps,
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
