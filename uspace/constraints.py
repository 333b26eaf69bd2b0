"""Dynamic constraints: zones the U-space service publishes while they are in force.

A zone of the scenario with `publishedBy="uspace"` is unknown to the autopilots until the
service publishes it: from its `from` time (or the start) until its `until` (or the end).
Every tick's UspaceStep lists the constraints in force (the whole list: a host that joins late
or misses a tick has it at the next one); the autopilots' geofence and planner take them in
(agents.planning.authorisation). The world knows every zone from the scenario and sees entries into a
constraint's volume by its window, as for any zone.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from utsim.constraints import to_wire
from utsim.messages import EventKind
from utsim.proto.utsim_pb2 import Constraint, Event
from utsim.scenario.airspace import active
from utsim.scenario.model import Zone


class Constraints:
    """The scenario's dynamic constraints, and which are in force."""

    def __init__(self, zones: Sequence[Zone]) -> None:
        self.zones = tuple(z for z in zones if z.dynamic)
        self._wire = [to_wire(z) for z in self.zones]
        self.on = np.zeros(len(self.zones), bool)

    def at(self, t_s: float) -> tuple[list[Constraint], list[Event]]:
        """The constraints in force at `t_s`, and the events of those put in force or withdrawn since the last
        call."""
        now = np.array([active(z, np.array([t_s]))[0] for z in self.zones], bool)
        events = [Event(kind=EventKind.EVENT_CONSTRAINT_ON if now[k] else EventKind.EVENT_CONSTRAINT_OFF,
                        other=self.zones[k].name, detail=self.zones[k].kind)
                  for k in np.flatnonzero(now != self.on).tolist()]
        self.on = now
        return [self._wire[k] for k in np.flatnonzero(now).tolist()], events
