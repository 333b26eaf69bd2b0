"""Dynamic constraints: zones the U-space service publishes while they are in force.

A zone of the scenario with `publishedBy="uspace"` is unknown to the autopilots until the
service publishes it: from its `from` time (or the start) until its `until` (or the end).
Every tick's UspaceStep lists the constraints in force (the whole list: a host that joins late
or misses a tick has it at the next one); the autopilots' geofence and planner take them in
(agents.planning.authorisation). The world knows every zone of the scenario and sees entries into a
constraint's volume by its window, as for any zone.

A constraint may also be pushed at run time (`utsim constraint`, a query on
``utsim/<run>/uspace/<name>/constrain`` with the JSON of `request`): it is in force from the
next tick the service handles until its `until` or until withdrawn. The vehicles' fences and
planners take it in as any constraint; the world does not know it (its entries are not counted
as infringements).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from utsim.constraints import from_wire, to_wire
from utsim.errors import UtsimError
from utsim.messages import EventKind
from utsim.proto.utsim_pb2 import Constraint, Event
from utsim.scenario.airspace import active, self_intersection
from utsim.scenario.model import Zone


class Constraints:
    """The scenario's dynamic constraints and those pushed at run time, and which are in force."""

    def __init__(self, zones: Sequence[Zone], names_taken: Sequence[str] = ()) -> None:
        self.zones: list[Zone] = [z for z in zones if z.dynamic]
        self._wire = [to_wire(z) for z in self.zones]
        self.on = np.zeros(len(self.zones), bool)
        self._taken = set(names_taken) | {z.name for z in self.zones}
        self._pushed: set[str] = set()

    def taken(self, name: str) -> bool:
        return name in self._taken

    def push(self, zone: Zone, until_s: float | None, now_s: float) -> str | None:
        """A constraint pushed at run time, in force from `now_s` until `until_s` (None: until withdrawn); why
        not (None: taken)."""
        if zone.name in self._taken:
            return f"{zone.name!r} is already the name of a zone or constraint of this run"
        if until_s is not None and until_s <= now_s:
            return f"until {until_s:g} s is not after now ({now_s:g} s)"
        zone = replace(zone, active_from_s=now_s, active_until_s=until_s, dynamic=True)
        self.zones.append(zone)
        self._wire.append(to_wire(zone))
        self.on = np.append(self.on, False)
        self._taken.add(zone.name)
        self._pushed.add(zone.name)
        return None

    def withdraw(self, name: str, now_s: float) -> str | None:
        """A constraint pushed at run time withdrawn from `now_s` on; why not (None: withdrawn)."""
        if name not in self._pushed:
            return f"no constraint {name!r} was pushed in this run"
        k = next(i for i, z in enumerate(self.zones) if z.name == name)
        self.zones[k] = replace(self.zones[k], active_until_s=now_s)
        self._pushed.discard(name)
        return None

    def at(self, t_s: float) -> tuple[list[Constraint], list[Event]]:
        """The constraints in force at `t_s`, and the events of those put in force or withdrawn since the last
        call."""
        now = np.array([active(z, np.array([t_s]))[0] for z in self.zones], bool)
        events = [Event(kind=EventKind.EVENT_CONSTRAINT_ON if now[k] else EventKind.EVENT_CONSTRAINT_OFF,
                        other=self.zones[k].name, detail=self.zones[k].kind)
                  for k in np.flatnonzero(now != self.on).tolist()]
        self.on = now
        return [self._wire[k] for k in np.flatnonzero(now).tolist()], events


def request(payload: bytes) -> tuple[str, Zone | str, float | None]:
    """A request to push or withdraw a constraint, as JSON: {"name", "kind", "floor", "ceiling", "circle": [x, y,
    r] or "polygon": [[x, y], ...], optional "until" (sim s)} or {"withdraw": name}. ("push", zone, until) or
    ("withdraw", name, None); UtsimError naming what is wrong."""
    try:
        asked = json.loads(payload.decode())
    except (UnicodeDecodeError, ValueError) as exc:
        raise UtsimError(f"a constraint request is JSON: {exc}") from None
    if not isinstance(asked, dict):
        raise UtsimError("a constraint request is a JSON object")
    if "withdraw" in asked:
        if not isinstance(asked["withdraw"], str) or set(asked) != {"withdraw"}:
            raise UtsimError('withdraw a constraint with {"withdraw": "NAME"} alone')
        return "withdraw", asked["withdraw"], None
    known = {"name", "kind", "floor", "ceiling", "circle", "polygon", "until"}
    if set(asked) - known:
        raise UtsimError(f"unknown field {sorted(set(asked) - known)[0]!r} (known: {', '.join(sorted(known))})")
    name = asked.get("name")
    if not isinstance(name, str) or not name.strip():
        raise UtsimError("a constraint needs a name")
    try:
        wire = Constraint(name=name, kind=str(asked.get("kind", "no-fly")), floor_m=float(asked.get("floor", 0.0)),
                          ceiling_m=float(asked["ceiling"]))
        if ("circle" in asked) == ("polygon" in asked):
            raise UtsimError(f"constraint {name!r}: give a circle [x, y, radius] or a polygon [[x, y], ...]")
        if "circle" in asked:
            wire.centre_x, wire.centre_y, wire.radius_m = (float(v) for v in asked["circle"])
        else:
            wire.polygon.extend(float(v) for corner in asked["polygon"] for v in corner)
        until = float(asked["until"]) if asked.get("until") is not None else None
    except (KeyError, TypeError, ValueError) as exc:
        raise UtsimError(f"constraint {name!r}: {exc!r} (ceiling is needed; numbers are numbers)") from None
    zone = from_wire(wire)  # WireError (an UtsimError) for what is no zone
    if zone.centre is None and self_intersection(zone.polygon) is not None:
        raise UtsimError(f"constraint {name!r}: its polygon crosses itself")
    if until is not None and not math.isfinite(until):
        raise UtsimError(f"constraint {name!r}: until {until!r} is not a time")
    return "push", zone, until
