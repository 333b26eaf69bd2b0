"""One MAVLink vehicle: a row of the autopilots on a UDP link, its protocols split as PX4 splits them.

- commands (agents.mavlink.commands_protocol): COMMAND_LONG / COMMAND_INT, SET_MODE, offboard setpoints;
- parameters (agents.mavlink.params_protocol);
- missions (agents.mavlink.mission_protocol);
- streams (agents.mavlink.streams): what is sent unasked, at what interval;
- and here: the ground station's heartbeat (the data-link failsafe), MAVLink FTP, TIMESYNC and
  the STATUSTEXT of what the autopilots announce.

A message for another system, or of a type none of them takes, is counted as ignored.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mav

from agents.comms.datalink import DataLink
from agents.mavlink import ftp
from agents.mavlink.commands_protocol import CommandProtocol
from agents.mavlink.mission_protocol import MissionProtocol
from agents.mavlink.params_protocol import ParamProtocol
from agents.mavlink.protocol import Handler, statustext
from agents.mavlink.streams import Streams
from agents.mavlink.telemetry import Telemetry
from agents.mavlink.udp import Address, UdpLink

if TYPE_CHECKING:
    from agents.autopilot import Autopilots

log = logging.getLogger(__name__)


class Vehicle:
    """Row `row` of `pilots`, seen through MAVLink on `link`."""

    def __init__(self, pilots: Autopilots, row: int, link: UdpLink) -> None:
        self.pilots = pilots
        self.row = row
        self.link = link
        self.sysid = link.sysid
        self.telemetry = Telemetry(pilots, row)
        self.streams = Streams(self.telemetry)
        self.commands = CommandProtocol(pilots, row, self.streams, link.send)
        self.params = ParamProtocol(pilots, row, self.sysid, link.send)
        self.missions = MissionProtocol(pilots, row, self.sysid, link.send, self.telemetry)
        self.datalink = DataLink(pilots.handler, row)
        self._unhandled = 0
        """Messages for another system, of a type no part takes, or that raised."""
        self._handlers: dict[str, Handler] = {
            "HEARTBEAT": self._on_heartbeat, "FILE_TRANSFER_PROTOCOL": self._on_ftp, "TIMESYNC": self._on_timesync,
            **self.commands.handlers(), **self.params.handlers(), **self.missions.handlers()}

    @property
    def ignored(self) -> int:
        """Messages not addressed to this vehicle or not handled."""
        return self._unhandled + self.commands.ignored + self.missions.ignored

    @property
    def message_types(self) -> frozenset[str]:
        """The MAVLink message types this vehicle takes."""
        return frozenset(self._handlers)

    @property
    def acks(self) -> dict[int, int]:
        """COMMAND_ACKs sent, by MAV_RESULT."""
        return self.commands.acks

    # -- per tick ------------------------------------------------------------------------------

    def poll(self, readable: bool = True) -> None:
        """Handle every message that has arrived (on the socket only when `readable`, as a selector says)."""
        for msg, addr in self.link.receive(readable):
            try:
                self.handle(msg, addr)
            except Exception:
                self._unhandled += 1
                log.exception("vehicle %d: %s from %s not handled", self.sysid, msg.get_type(), addr)
        self.missions.retry()

    def stream(self, now_ns: int) -> None:
        """Send what is due at sim time `now_ns`: the data-link failsafe's notice, mission progress, streams."""
        lost = self.datalink.check()
        if lost is not None:
            self.statustext(*lost)
        self.missions.progress()
        for msg in self.streams.due(now_ns):
            self.link.send(msg)

    def statustext(self, severity: int, text: str) -> None:
        self.link.send(statustext(severity, text))

    def handle(self, msg: mav.MAVLink_message, addr: Address) -> None:
        target = getattr(msg, "target_system", None)
        handler = self._handlers.get(msg.get_type())
        if target not in (None, 0, self.sysid) or handler is None:
            self._unhandled += 1
            return
        handler(msg, addr)

    # -- the link itself -----------------------------------------------------------------------

    def _on_heartbeat(self, msg: mav.MAVLink_message, addr: Address) -> None:
        if msg.type == mav.MAV_TYPE_GCS:
            regained = self.datalink.heartbeat()
            if regained is not None:
                self.statustext(mav.MAV_SEVERITY_INFO, regained)

    def _on_ftp(self, msg: mav.MAVLink_message, addr: Address) -> None:
        self.link.send(mav.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                                  list(ftp.reply(bytes(msg.payload)))), addr)

    def _on_timesync(self, msg: mav.MAVLink_message, addr: Address) -> None:
        """A request (tc1 0) is answered with this vehicle's clock, sim ns since the run started, as PX4 does."""
        if msg.tc1 == 0:
            self.link.send(mav.MAVLink_timesync_message(int(self.pilots.nav.now_ns), msg.ts1), addr)
