"""The mission protocol of one vehicle, as PX4's mavlink_mission answers it.

Upload: MISSION_COUNT, then the vehicle asks for each item (MISSION_REQUEST_INT) and
acknowledges the last (MISSION_ACK). Only the station that started an upload completes it;
another station's MISSION_COUNT meanwhile is answered MAV_MISSION_ERROR; a request
unanswered for UPLOAD_RETRY_S is sent again, UPLOAD_RETRIES times, then the upload is
cancelled; the last item sent again (the ACK was lost) is acknowledged again. Download:
MISSION_REQUEST_LIST, MISSION_COUNT, then each MISSION_REQUEST_INT is answered with its item.
The same protocol carries the geofence (mission_type FENCE), as PX4 takes it: at most
MAX_FENCE_ITEMS items, polygons (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_*, param1 the vertex count,
at least 3), circles (MAV_CMD_NAV_FENCE_CIRCLE_*, param1 the radius) and a return point, in the
global frames (the _INT ones only from MISSION_ITEM_INT); an item that is none of these ends
the upload with its MISSION_ACK result at once. The fence replaces the vehicle's
(agents.safety.geofence), a count of 0 or MISSION_CLEAR_ALL empties it, and a download gives
the items back. Rally points are accepted only empty. Progress goes to every peer:
MISSION_ITEM_REACHED once per item, MISSION_CURRENT when the current item changes.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as mav

from agents.core.cmd import ACCEPTED, MissionItem
from agents.mavlink.protocol import GLOBAL_INT_FRAMES, Handler, Send, sender, statustext
from agents.mavlink.udp import Address
from agents.safety.geofence import (
    CIRCLES,
    FENCE_FRAMES,
    FENCE_INT_FRAMES,
    MAX_FENCE_ITEMS,
    POLYGONS,
    fence_of_items,
)

if TYPE_CHECKING:
    from agents.autopilot import Autopilots
    from agents.mavlink.telemetry import Telemetry

log = logging.getLogger(__name__)

UPLOAD_RETRY_S = 0.5
"""Wall seconds without the next MISSION_ITEM_INT before the request is sent again."""
UPLOAD_RETRIES = 5
MAX_MISSION_ITEMS = 1000


@dataclass
class Upload:
    """A mission upload in progress."""

    peer: Address
    sysid: int
    compid: int
    count: int
    mission_type: int
    items: list[MissionItem] = field(default_factory=list)
    asked_at: float = 0.0
    retries: int = 0
    int_mode: bool = True
    """The items come as MISSION_ITEM_INT (as PX4: the last item's message decides)."""


class MissionProtocol:
    """The mission of row `row` of `pilots`, for the vehicle of system id `sysid`."""

    def __init__(self, pilots: Autopilots, row: int, sysid: int, send: Send, telemetry: Telemetry,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.pilots = pilots
        self.row = row
        self.sysid = sysid
        self.send = send
        self.telemetry = telemetry
        self.clock = clock
        """Wall seconds, for the upload's retries (a ground station waits in wall time)."""
        self.upload: Upload | None = None
        self.uploaded: Upload | None = None
        """The last upload that completed: its last item sent again (the ACK was lost) is acknowledged again."""
        self.ignored = 0
        """Items from a station that is not the upload's partner, or with no upload in progress."""

    def handlers(self) -> dict[str, Handler]:
        return {"MISSION_COUNT": self.on_count, "MISSION_ITEM_INT": self.on_item_int, "MISSION_ITEM": self.on_item,
                "MISSION_REQUEST_LIST": self.on_request_list, "MISSION_REQUEST_INT": self.on_request_int,
                "MISSION_REQUEST": self.on_request_int, "MISSION_ACK": self.on_ack,
                "MISSION_CLEAR_ALL": self.on_clear_all, "MISSION_SET_CURRENT": self.on_set_current}

    # -- per tick ------------------------------------------------------------------------------

    def progress(self) -> None:
        """MISSION_ITEM_REACHED for each item the row completed, MISSION_CURRENT if its current item changed
        (both since the autopilots' lists were last emptied)."""
        missions = self.pilots.missions
        for seq in [s for r, s in missions.reached if r == self.row]:
            self.send(mav.MAVLink_mission_item_reached_message(seq), None)
        if self.row in missions.changed:
            self.send(self.telemetry.mission_current(), None)

    def retry(self) -> None:
        """Ask again for an item that has not come within UPLOAD_RETRY_S; cancel after UPLOAD_RETRIES."""
        up = self.upload
        if up is None or self.clock() - up.asked_at < UPLOAD_RETRY_S:
            return
        if up.retries >= UPLOAD_RETRIES:
            log.warning("vehicle %d: mission upload abandoned after %d retries", self.sysid, up.retries)
            self.send(mav.MAVLink_mission_ack_message(up.sysid, up.compid, mav.MAV_MISSION_OPERATION_CANCELLED,
                                                      up.mission_type), up.peer)
            self.upload = None
            return
        up.retries += 1
        self._request_next()

    # -- upload --------------------------------------------------------------------------------

    def _ack(self, addr: Address, msg: mav.MAVLink_message, result: int, mission_type: int) -> None:
        self.send(mav.MAVLink_mission_ack_message(*sender(msg), result, mission_type), addr)

    def on_count(self, msg: mav.MAVLink_message, addr: Address) -> None:
        kind = getattr(msg, "mission_type", 0)
        if kind not in (mav.MAV_MISSION_TYPE_MISSION, mav.MAV_MISSION_TYPE_FENCE):
            self._ack(addr, msg, mav.MAV_MISSION_ACCEPTED if msg.count == 0 else mav.MAV_MISSION_UNSUPPORTED, kind)
            return
        up = self.upload
        if up is not None and sender(msg) != (up.sysid, up.compid):
            # another ground station's upload is in progress: PX4 is busy with its partner
            self.send(statustext(mav.MAV_SEVERITY_CRITICAL, "Mission upload busy"), None)
            self._ack(addr, msg, mav.MAV_MISSION_ERROR, kind)
            return
        if msg.count > (MAX_FENCE_ITEMS if kind == mav.MAV_MISSION_TYPE_FENCE else MAX_MISSION_ITEMS):
            self._ack(addr, msg, mav.MAV_MISSION_NO_SPACE, kind)
            return
        if msg.count == 0:
            if kind == mav.MAV_MISSION_TYPE_FENCE:
                self.pilots.geofence.clear(self.row)
            else:
                self.pilots.missions.upload(self.row, [])
            self._ack(addr, msg, mav.MAV_MISSION_ACCEPTED, kind)
            return
        self.upload = Upload(addr, *sender(msg), msg.count, kind)
        self._request_next()

    def _request_next(self) -> None:
        up = self.upload
        assert up is not None
        up.asked_at = self.clock()
        self.send(mav.MAVLink_mission_request_int_message(up.sysid, up.compid, len(up.items), up.mission_type),
                  up.peer)

    def on_item_int(self, msg: mav.MAVLink_message, addr: Address) -> None:
        global_frame = msg.frame in GLOBAL_INT_FRAMES
        self._item(msg, addr, msg.x / 1e7 if global_frame else float(msg.x),
                   msg.y / 1e7 if global_frame else float(msg.y), True)

    def on_item(self, msg: mav.MAVLink_message, addr: Address) -> None:
        self._item(msg, addr, float(msg.x), float(msg.y), False)

    def _item(self, msg: mav.MAVLink_message, addr: Address, x: float, y: float, int_mode: bool) -> None:
        up = self.upload
        partner = sender(msg)
        if up is None:
            done = self.uploaded
            if done is not None and partner == (done.sysid, done.compid) and msg.seq == done.count - 1:
                # the last item again: our ACK was lost, so acknowledge once more (as PX4 does)
                self.send(mav.MAVLink_mission_ack_message(done.sysid, done.compid, mav.MAV_MISSION_ACCEPTED,
                                                          done.mission_type), addr)
                return
            self.ignored += 1
            return
        if partner != (up.sysid, up.compid) or getattr(msg, "mission_type", 0) != up.mission_type:
            self.ignored += 1  # only the station that started the upload completes it
            return
        if msg.seq != len(up.items):
            self._request_next()  # a duplicate or one out of order: ask again for the one expected
            return
        item = MissionItem(msg.seq, msg.frame, msg.command, msg.param1, msg.param2, msg.param3, msg.param4, x, y,
                           msg.z, msg.autocontinue)
        up.int_mode = int_mode
        refused = self._fence_item_problem(item, int_mode) if up.mission_type == mav.MAV_MISSION_TYPE_FENCE else None
        if refused is not None:  # as PX4: the item's result at once, and the upload ends
            self.send(statustext(mav.MAV_SEVERITY_CRITICAL, "IGN MISSION_ITEM: Invalid item\t"), None)
            self.send(mav.MAVLink_mission_ack_message(up.sysid, up.compid, refused, up.mission_type), up.peer)
            self.upload = None
            return
        up.items.append(item)
        up.retries = 0
        if len(up.items) < up.count:
            self._request_next()
            return
        result = self._store(up)
        self.send(mav.MAVLink_mission_ack_message(up.sysid, up.compid, result, up.mission_type), up.peer)
        self.upload, self.uploaded = None, (up if result == mav.MAV_MISSION_ACCEPTED else None)

    @staticmethod
    def _fence_item_problem(item: MissionItem, int_mode: bool) -> int | None:
        """The MISSION_ACK result PX4 refuses a fence item with (None: taken)."""
        if item.command not in (*POLYGONS, *CIRCLES, mav.MAV_CMD_NAV_FENCE_RETURN_POINT):
            return mav.MAV_MISSION_UNSUPPORTED
        if item.frame not in FENCE_FRAMES + (FENCE_INT_FRAMES if int_mode else ()):
            return mav.MAV_MISSION_UNSUPPORTED_FRAME
        if item.command in POLYGONS and int(item.p1 + 0.5) < 3:
            return mav.MAV_MISSION_ERROR  # PX4's "Fence: too few vertices"
        return None

    def _store(self, up: Upload) -> int:
        """The complete upload into the vehicle: its mission, or its fence (with PX4's notes on what it drops)."""
        if up.mission_type == mav.MAV_MISSION_TYPE_MISSION:
            self.pilots.missions.upload(self.row, up.items)
            log.info("vehicle %d: mission of %d items uploaded", self.sysid, len(up.items))
            return mav.MAV_MISSION_ACCEPTED
        result, fence = fence_of_items(up.items, self.pilots.handler.origin, up.int_mode)
        if fence is None:
            return result
        for note in self.pilots.geofence.upload(self.row, fence):
            self.send(statustext(mav.MAV_SEVERITY_CRITICAL, note), None)
        log.info("vehicle %d: geofence of %d items uploaded", self.sysid, len(up.items))
        return mav.MAV_MISSION_ACCEPTED

    # -- download and the rest -----------------------------------------------------------------

    def _items(self, kind: int) -> list[MissionItem]:
        """The vehicle's items of `kind`: its mission, its uploaded fence (a scenario's has no items), or none."""
        if kind == mav.MAV_MISSION_TYPE_MISSION:
            return self.pilots.missions.items[self.row]
        if kind == mav.MAV_MISSION_TYPE_FENCE:
            return list(self.pilots.geofence.fence(self.row).items)
        return []

    def on_request_list(self, msg: mav.MAVLink_message, addr: Address) -> None:
        kind = getattr(msg, "mission_type", 0)
        self.send(mav.MAVLink_mission_count_message(*sender(msg), len(self._items(kind)), kind), addr)

    def on_request_int(self, msg: mav.MAVLink_message, addr: Address) -> None:
        kind = getattr(msg, "mission_type", 0)
        items = self._items(kind)
        if not 0 <= msg.seq < len(items):
            self._ack(addr, msg, mav.MAV_MISSION_INVALID_SEQUENCE, kind)
            return
        it = items[msg.seq]
        global_frame = it.frame in GLOBAL_INT_FRAMES
        if kind == mav.MAV_MISSION_TYPE_FENCE:  # as PX4 stores a fence item: param1 only, no autocontinue
            it = MissionItem(it.seq, it.frame, it.command, it.p1, 0.0, 0.0, 0.0, it.x, it.y, it.z, 0)
        current = int(kind == mav.MAV_MISSION_TYPE_MISSION and msg.seq == self.pilots.missions.current[self.row])
        self.send(mav.MAVLink_mission_item_int_message(
            *sender(msg), it.seq, it.frame, it.command, current, it.autocontinue, it.p1, it.p2, it.p3, it.p4,
            int(round(it.x * 1e7)) if global_frame else int(it.x),
            int(round(it.y * 1e7)) if global_frame else int(it.y), it.z, kind), addr)

    def on_ack(self, msg: mav.MAVLink_message, addr: Address) -> None:
        pass  # the end of a download: nothing to do

    def on_clear_all(self, msg: mav.MAVLink_message, addr: Address) -> None:
        kind = getattr(msg, "mission_type", 0)
        if kind in (mav.MAV_MISSION_TYPE_MISSION, mav.MAV_MISSION_TYPE_ALL):
            self.pilots.missions.upload(self.row, [])
        if kind in (mav.MAV_MISSION_TYPE_FENCE, mav.MAV_MISSION_TYPE_ALL):
            self.pilots.geofence.clear(self.row)
        self._ack(addr, msg, mav.MAV_MISSION_ACCEPTED, kind)

    def on_set_current(self, msg: mav.MAVLink_message, addr: Address) -> None:
        if self.pilots.missions.set_current(self.row, msg.seq) != ACCEPTED:
            self.send(statustext(mav.MAV_SEVERITY_WARNING, f"mission item {msg.seq} does not exist"), None)
