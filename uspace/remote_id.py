"""Network Remote ID: the latest Remote ID of every flight, and the flights in an area (ASTM F3411's network
Remote ID, U-space's network identification service).

Each UAV's MESSAGE_REMOTE_ID goes to the service over the network as well as over the air:
the service takes it from the UAV's AgentStep, whatever the radio does with the broadcast,
and keeps the newest per UAV. A display application asks for the flights in an area (a query
on ``utsim/<run>/uspace/<name>/remote_id?area=X0,Y0,X1,Y1``, world-frame metres; every flight
without `area`) and gets their records as JSON.
"""

from __future__ import annotations

import json
from collections.abc import Sequence

import numpy as np

from utsim.errors import UtsimError
from utsim.messages import AgentStep
from utsim.proto.utsim_pb2 import MESSAGE_REMOTE_ID


class NetworkRemoteId:
    """The newest Remote ID of every UAV heard, as columns indexed by UAV id - 1."""

    def __init__(self, uav_count: int) -> None:
        self.heard = np.zeros(uav_count, bool)
        self.uas_id = np.full(uav_count, "", dtype=object)
        self.position = np.zeros((uav_count, 3))
        self.velocity = np.zeros((uav_count, 3))
        self.operator = np.zeros((uav_count, 3))
        self.time_s = np.zeros(uav_count)

    def take(self, steps: Sequence[AgentStep]) -> None:
        for step in steps:
            tx = step.transmissions
            mine = np.flatnonzero((tx.kind == MESSAGE_REMOTE_ID) & (tx.sender >= 1) & (tx.sender <= len(self.heard)))
            if not mine.size:
                continue
            rows = tx.sender[mine].astype(np.int64) - 1
            self.heard[rows] = True
            self.uas_id[rows] = tx.text[mine]
            self.position[rows] = tx.position[mine]
            self.velocity[rows] = tx.direction[mine] * tx.speed_mps[mine, None]
            self.operator[rows] = tx.operator[mine]
            self.time_s[rows] = tx.sim_time_ns[mine] / 1e9

    def within(self, area: tuple[float, float, float, float] | None = None) -> list[dict[str, object]]:
        """The records of the flights inside the (x0, y0, x1, y1) box (every flight heard when None), by UAV id."""
        rows = self.heard.copy()
        if area is not None:
            x0, y0, x1, y1 = area
            p = self.position
            rows &= (min(x0, x1) <= p[:, 0]) & (p[:, 0] <= max(x0, x1)) & (min(y0, y1) <= p[:, 1]) & \
                (p[:, 1] <= max(y0, y1))
        return [{"uav": int(k) + 1, "uas_id": str(self.uas_id[k]), "time_s": round(float(self.time_s[k]), 3),
                 "position": [round(float(v), 2) for v in self.position[k]],
                 "velocity": [round(float(v), 2) for v in self.velocity[k]],
                 "operator": [round(float(v), 2) for v in self.operator[k]]} for k in np.flatnonzero(rows).tolist()]

    def answer(self, parameters: str) -> bytes:
        """The JSON answer to a query's parameters ("area=X0,Y0,X1,Y1" or nothing); UtsimError on others."""
        area = None
        for part in filter(None, parameters.split(";")):
            name, _, value = part.partition("=")
            if name != "area":
                raise UtsimError(f"unknown parameter {name!r} (known: area=X0,Y0,X1,Y1)")
            try:
                x0, y0, x1, y1 = (float(v) for v in value.split(","))
            except ValueError:
                raise UtsimError(f"area={value!r} is not X0,Y0,X1,Y1 in metres") from None
            area = (x0, y0, x1, y1)
        return json.dumps(self.within(area)).encode()
