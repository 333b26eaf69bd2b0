"""Broadcast Remote ID: every flying UAV says who and where it is, once a second (ASTM F3411, EU 2019/945).

When the scenario asks for it (`<airspace remoteId="true">`), each powered, non-collided UAV
transmits a MESSAGE_REMOTE_ID at 1 Hz of sim time (REMOTE_ID_PERIOD_NS): its UAS id (text,
UAS_ID_PREFIX and its id, as a serial number would read), its position, velocity (direction
and speed) and time, and its operator's place (`operator`: where it took off, ASTM's
operator location type "take-off"). It is a message of the medium like any other: range,
fading and congestion decide who hears it, and receivers count and log it. The MAVLink side
streams the same as OPEN_DRONE_ID_BASIC_ID, _LOCATION and _SYSTEM to the vehicle's ground
stations (agents.mavlink.telemetry).
"""

from __future__ import annotations

import numpy as np

from agents.comms.broadcast import PeriodicBroadcaster
from agents.core.airframes import Airframes
from utsim import messages
from utsim.proto.utsim_pb2 import MESSAGE_REMOTE_ID

REMOTE_ID_PERIOD_NS = 1_000_000_000
"""ASTM F3411's broadcast rate for the location message: at least once a second."""
UAS_ID_PREFIX = "UTSIM"


def uas_id(uav_id: int) -> str:
    """The UAS id a UAV broadcasts: at most 20 characters, as MAVLink's uas_id holds."""
    return f"{UAS_ID_PREFIX}{int(uav_id):010d}"


class RemoteId:
    """The Remote ID broadcasts of N UAVs; `numbering`, the host's periodic broadcaster, gives their message ids
    (one sequence per sender for every kind it sends)."""

    def __init__(self, fleet: Airframes, numbering: PeriodicBroadcaster) -> None:
        self.fleet = fleet
        self.numbering = numbering
        self.clock = PeriodicBroadcaster(fleet, REMOTE_ID_PERIOD_NS)
        """When the next broadcast is due (its own sequence is not used)."""
        self.ids = np.array([uas_id(i) for i in fleet.ids.tolist()], dtype=object)

    def due(self, sim_time_ns: int, step_ns: int) -> bool:
        return self.clock.due(sim_time_ns, step_ns)

    def messages(self, senders: np.ndarray, tick: int, sim_time_ns: int, position: np.ndarray, velocity: np.ndarray,
                 battery: np.ndarray, home: np.ndarray) -> messages.Transmissions:
        """One MESSAGE_REMOTE_ID per row of the (N,) mask `senders`, in id order; `home` (N, 3): where each took off."""
        sent = self.numbering.messages(senders, tick, sim_time_ns, position, velocity, battery, MESSAGE_REMOTE_ID)
        rows = np.flatnonzero(senders)
        sent.text = self.ids[rows].copy()
        sent.operator = np.asarray(home[rows], np.float32)
        return sent
