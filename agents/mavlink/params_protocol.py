"""The parameter protocol of one vehicle, as PX4's mavlink_parameters answers it.

PARAM_REQUEST_LIST sends every parameter, PARAM_REQUEST_READ one (by name or index),
PARAM_SET stores a value (kept within its range) and echoes it to every peer. A name or
index the vehicle does not have is answered with PARAM_ERROR DOES_NOT_EXIST, to the asker.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mav

from agents.core.params import INDEX, SPECS, decode_value, encode_value
from agents.mavlink.protocol import Handler, Send, sender, text
from agents.mavlink.udp import Address

if TYPE_CHECKING:
    from agents.autopilot import Autopilots

log = logging.getLogger(__name__)


class ParamProtocol:
    """Parameters of row `row` of `pilots`, for the vehicle of system id `sysid`."""

    def __init__(self, pilots: Autopilots, row: int, sysid: int, send: Send) -> None:
        self.pilots = pilots
        self.row = row
        self.sysid = sysid
        self.send = send

    def handlers(self) -> dict[str, Handler]:
        return {"PARAM_REQUEST_LIST": self.on_request_list, "PARAM_REQUEST_READ": self.on_request_read,
                "PARAM_SET": self.on_set}

    def value(self, index: int) -> mav.MAVLink_message:
        """PARAM_VALUE of parameter `index`."""
        spec = SPECS[index]
        value = float(self.pilots.params.values[self.row, index])
        return mav.MAVLink_param_value_message(spec.name.encode(), encode_value(value, spec.kind), spec.kind,
                                               len(SPECS), index)

    def _error(self, msg: mav.MAVLink_message, addr: Address, name: str, index: int) -> None:
        self.send(mav.MAVLink_param_error_message(*sender(msg), name.encode(),
                                                  index if name == "" else -1, mav.MAV_PARAM_ERROR_DOES_NOT_EXIST),
                  addr)

    def on_request_list(self, msg: mav.MAVLink_message, addr: Address) -> None:
        for index in range(len(SPECS)):
            self.send(self.value(index), addr)

    def on_request_read(self, msg: mav.MAVLink_message, addr: Address) -> None:
        index = msg.param_index
        if index < 0:
            index = INDEX.get(text(msg.param_id), -1)
        if 0 <= index < len(SPECS):
            self.send(self.value(index), addr)
        else:
            self._error(msg, addr, text(msg.param_id) if msg.param_index < 0 else "", msg.param_index)

    def on_set(self, msg: mav.MAVLink_message, addr: Address) -> None:
        name = text(msg.param_id)
        index = INDEX.get(name)
        if index is None:
            log.info("vehicle %d: PARAM_SET of unknown %r refused", self.sysid, name)
            self._error(msg, addr, name, -1)
            return
        value = decode_value(msg.param_value, SPECS[index].kind)
        if name == "MAV_SYS_ID":
            value = float(self.sysid)  # takes effect on a reboot, which never comes: keep the live id
        applied = self.pilots.params.set(self.row, name, value)
        if applied is not None and name == "MPC_XY_CRUISE":
            nav = self.pilots.nav
            nav.cruise_mps[self.row] = min(applied, float(nav.fleet.max_speed_mps[self.row]))
        self.send(self.value(index), None)  # the echo goes to every peer, as PX4 does
