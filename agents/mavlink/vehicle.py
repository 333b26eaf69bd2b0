"""The MAVLink protocol of one vehicle: commands, modes, parameters, missions, offboard, streams.

Every COMMAND_LONG / COMMAND_INT gets exactly one COMMAND_ACK, to its sender.
Navigation commands go to the host's shared CommandHandler (the one the scenario
plans use); the vehicle itself answers only the commands about the link
(SET_MESSAGE_INTERVAL, REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES, GET_HOME_POSITION).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from pymavlink.dialects.v20 import common as mav

from agents.commands import ACCEPTED, DENIED, Cmd, finite
from agents.datalink import DataLink
from agents.mavlink import ftp
from agents.mavlink.telemetry import DEFAULT_INTERVALS_S, Telemetry
from agents.mavlink.udp import Address, UdpLink
from agents.mission import MissionItem
from agents.nav import Driver
from agents.params import INDEX, SPECS, decode_value, encode_value
from utsim import geo

if TYPE_CHECKING:
    from agents.autopilot import Autopilots

log = logging.getLogger(__name__)

UPLOAD_RETRY_S = 0.5
"""Wall seconds without the next MISSION_ITEM_INT before the request is sent again."""
UPLOAD_RETRIES = 5
MAX_MISSION_ITEMS = 1000
INTERVAL_REPLY = -1
"""The reply to send after GET_MESSAGE_INTERVAL's ack: the MESSAGE_INTERVAL it asked for."""
GLOBAL_INT_FRAMES = (mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                     mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                     mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)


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


class Vehicle:
    """Row `row` of `pilots`, seen through MAVLink on `link`."""

    def __init__(self, pilots: Autopilots, row: int, link: UdpLink) -> None:
        self.pilots = pilots
        self.row = row
        self.link = link
        self.sysid = link.sysid
        self.telemetry = Telemetry(pilots, row)
        self.interval_ns = {m: int(s * 1e9) for m, s in DEFAULT_INTERVALS_S.items()}
        self.next_ns: dict[int, int] = {}
        self.upload: Upload | None = None
        self.uploaded: Upload | None = None
        """The last upload that completed: its last item sent again (the ACK was lost) is acknowledged again."""
        self.ignored = 0
        """Messages not addressed to this vehicle or not handled."""
        self.acks: dict[int, int] = {}
        """COMMAND_ACKs sent, by MAV_RESULT."""
        self.datalink = DataLink(pilots.handler, row)
        self._interval_reply: mav.MAVLink_message | None = None

    # -- per tick ------------------------------------------------------------------------------

    def poll(self, readable: bool = True) -> None:
        """Handle every message that has arrived (on the socket only when `readable`, as a selector says)."""
        for msg, addr in self.link.receive(readable):
            try:
                self.handle(msg, addr)
            except Exception:  # noqa: BLE001 - a bad message must never stop the host
                self.ignored += 1
                log.exception("vehicle %d: %s from %s not handled", self.sysid, msg.get_type(), addr)
        self._retry_upload()

    def stream(self, now_ns: int) -> None:
        """Send the streams that are due at sim time `now_ns`, and mission progress; the data-link failsafe."""
        lost = self.datalink.check()
        if lost is not None:
            self.statustext(*lost)
        missions = self.pilots.missions
        for seq in [s for r, s in missions.reached if r == self.row]:
            self.link.send(mav.MAVLink_mission_item_reached_message(seq))
        for msg_id, interval in self.interval_ns.items():
            if interval <= 0:
                continue
            due = self.next_ns.get(msg_id, now_ns)
            if now_ns >= due:
                msg = self.telemetry.build(msg_id)
                if msg is not None:
                    self.link.send(msg)
                self.next_ns[msg_id] = max(due + interval, now_ns - interval // 2)
        if self.row in missions.changed:
            self.link.send(self.telemetry.mission_current())

    def statustext(self, severity: int, text: str) -> None:
        self.link.send(mav.MAVLink_statustext_message(severity, text.encode()[:50]))

    # -- dispatch ------------------------------------------------------------------------------

    def handle(self, msg: mav.MAVLink_message, addr: Address) -> None:
        target = getattr(msg, "target_system", None)
        if target not in (None, 0, self.sysid):
            self.ignored += 1
            return
        handler = getattr(self, "_on_" + msg.get_type().lower(), None)
        if handler is None:
            self.ignored += 1
            return
        handler(msg, addr)

    def _on_heartbeat(self, msg: mav.MAVLink_message, addr: Address) -> None:
        if msg.type == mav.MAV_TYPE_GCS:
            regained = self.datalink.heartbeat()
            if regained is not None:
                self.statustext(mav.MAV_SEVERITY_INFO, regained)

    def _on_file_transfer_protocol(self, msg: mav.MAVLink_message, addr: Address) -> None:
        self.link.send(mav.MAVLink_file_transfer_protocol_message(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                                                  list(ftp.reply(bytes(msg.payload)))), addr)

    def _on_timesync(self, msg: mav.MAVLink_message, addr: Address) -> None:
        """A request (tc1 0) is answered with this vehicle's clock, sim ns since the run started, as PX4 does."""
        if msg.tc1 == 0:
            self.link.send(mav.MAVLink_timesync_message(int(self.pilots.nav.now_ns), msg.ts1), addr)

    # -- commands ------------------------------------------------------------------------------

    def _on_command_long(self, msg: mav.MAVLink_message, addr: Address) -> None:
        cmd = Cmd(msg.command, msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7,
                  mav.MAV_FRAME_GLOBAL)
        self._command(cmd, msg, addr)

    def _on_command_int(self, msg: mav.MAVLink_message, addr: Address) -> None:
        if msg.frame in GLOBAL_INT_FRAMES:
            x, y = (msg.x / 1e7 if msg.x != 0x7FFFFFFF else float("nan")), \
                (msg.y / 1e7 if msg.y != 0x7FFFFFFF else float("nan"))
        else:
            x, y = float(msg.x), float(msg.y)
        cmd = Cmd(msg.command, msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z, msg.frame)
        self._command(cmd, msg, addr)

    def _command(self, cmd: Cmd, msg: mav.MAVLink_message, addr: Address) -> None:
        result, then = self._link_command(cmd)
        if result is None:
            result = self.pilots.handler.handle(self.row, cmd, Driver.OPERATOR)
        self.acks[result] = self.acks.get(result, 0) + 1
        self.link.send(mav.MAVLink_command_ack_message(cmd.command, result, 0, 0, msg.get_srcSystem(),
                                                       msg.get_srcComponent()), addr)
        if then == INTERVAL_REPLY:
            if self._interval_reply is not None:
                self.link.send(self._interval_reply, addr)
        elif then is not None:
            reply = self.telemetry.build(then)
            if reply is not None:
                self.link.send(reply, addr)

    def _link_command(self, cmd: Cmd) -> tuple[int | None, int | None]:
        """(result, message to send after the ack) of commands about the link; (None, None) for the rest."""
        c = cmd.command
        if c == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not finite(cmd.p1) or not finite(cmd.p2):
                return DENIED, None
            msg_id, interval_us = int(cmd.p1), cmd.p2
            if mav.mavlink_map.get(msg_id) is None:
                return DENIED, None
            if interval_us == 0:
                default = DEFAULT_INTERVALS_S.get(msg_id)
                self.interval_ns[msg_id] = int(default * 1e9) if default else 0
            elif interval_us < 0:
                self.interval_ns[msg_id] = 0
            else:
                if not self.telemetry.builds(msg_id):
                    return DENIED, None
                self.interval_ns[msg_id] = int(interval_us * 1000)
            self.next_ns.pop(msg_id, None)
            return ACCEPTED, None
        if c == mav.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = int(cmd.p1) if finite(cmd.p1) else -1
            if mav.mavlink_map.get(msg_id) is None:
                return DENIED, None
            interval_ns = self.interval_ns.get(msg_id, 0)
            # as PX4: the interval in us, -1 for a message not streamed (0 would mean "the default rate")
            self._interval_reply = mav.MAVLink_message_interval_message(msg_id, interval_ns // 1000 if interval_ns > 0
                                                                        else -1)
            return ACCEPTED, INTERVAL_REPLY
        if c == mav.MAV_CMD_REQUEST_MESSAGE:
            msg_id = int(cmd.p1) if finite(cmd.p1) else -1
            if msg_id in (mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, mav.MAVLINK_MSG_ID_HOME_POSITION) or \
                    self.telemetry.build(msg_id) is not None:
                return ACCEPTED, msg_id
            return DENIED, None
        if c == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return ACCEPTED, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        if c == mav.MAV_CMD_GET_HOME_POSITION:
            return ACCEPTED, mav.MAVLINK_MSG_ID_HOME_POSITION
        return None, None

    def _on_set_mode(self, msg: mav.MAVLink_message, addr: Address) -> None:
        if msg.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.pilots.handler.set_mode(self.row, msg.custom_mode, Driver.OPERATOR)

    # -- offboard ------------------------------------------------------------------------------

    def _on_set_position_target_local_ned(self, msg: mav.MAVLink_message, addr: Address) -> None:
        if msg.coordinate_frame != mav.MAV_FRAME_LOCAL_NED:
            self.ignored += 1
            return
        handler = self.pilots.handler
        mask = msg.type_mask
        if not mask & 0b111:  # position given: local NED about the world origin
            handler.set_position(self.row, geo.ned_to_enu(np.array([msg.x, msg.y, msg.z])))
        elif not mask & 0b111000:
            handler.set_velocity(self.row, geo.ned_to_enu(np.array([msg.vx, msg.vy, msg.vz])))
        self._note_offboard()

    def _on_set_position_target_global_int(self, msg: mav.MAVLink_message, addr: Address) -> None:
        handler = self.pilots.handler
        mask = msg.type_mask
        if not mask & 0b111:
            point = handler.world_point(self.row, Cmd(mav.MAV_CMD_DO_REPOSITION, x=msg.lat_int / 1e7,
                                                      y=msg.lon_int / 1e7, z=msg.alt, frame=msg.coordinate_frame))
            handler.set_position(self.row, point)
        elif not mask & 0b111000:
            handler.set_velocity(self.row, geo.ned_to_enu(np.array([msg.vx, msg.vy, msg.vz])))
        self._note_offboard()

    def _note_offboard(self) -> None:
        nav = self.pilots.nav
        if nav.driver[self.row] == Driver.PLAN:
            nav.driver[self.row] = Driver.OPERATOR

    # -- parameters ----------------------------------------------------------------------------

    def _param_value(self, index: int) -> mav.MAVLink_message:
        spec = SPECS[index]
        value = float(self.pilots.params.values[self.row, index])
        return mav.MAVLink_param_value_message(spec.name.encode(), encode_value(value, spec.kind), spec.kind,
                                               len(SPECS), index)

    def _param_error(self, msg: mav.MAVLink_message, addr: Address, name: str, index: int) -> None:
        """PARAM_ERROR DOES_NOT_EXIST to the asker, as PX4 answers a parameter it does not have."""
        self.link.send(mav.MAVLink_param_error_message(msg.get_srcSystem(), msg.get_srcComponent(), name.encode(),
                                                       index if name == "" else -1,
                                                       mav.MAV_PARAM_ERROR_DOES_NOT_EXIST), addr)

    def _on_param_request_list(self, msg: mav.MAVLink_message, addr: Address) -> None:
        for index in range(len(SPECS)):
            self.link.send(self._param_value(index), addr)

    def _on_param_request_read(self, msg: mav.MAVLink_message, addr: Address) -> None:
        index = msg.param_index
        if index < 0:
            index = INDEX.get(_name(msg.param_id), -1)
        if 0 <= index < len(SPECS):
            self.link.send(self._param_value(index), addr)
        else:
            self._param_error(msg, addr, _name(msg.param_id) if msg.param_index < 0 else "", msg.param_index)

    def _on_param_set(self, msg: mav.MAVLink_message, addr: Address) -> None:
        name = _name(msg.param_id)
        index = INDEX.get(name)
        if index is None:
            log.info("vehicle %d: PARAM_SET of unknown %r refused", self.sysid, name)
            self._param_error(msg, addr, name, -1)
            return
        value = decode_value(msg.param_value, SPECS[index].kind)
        if name == "MAV_SYS_ID":
            value = float(self.sysid)  # takes effect on a reboot, which never comes: keep the live id
        applied = self.pilots.params.set(self.row, name, value)
        if applied is not None and name == "MPC_XY_CRUISE":
            nav = self.pilots.nav
            nav.cruise_mps[self.row] = min(applied, float(nav.fleet.max_speed_mps[self.row]))
        self.link.send(self._param_value(index))  # the echo goes to every peer, as PX4 does

    # -- missions ------------------------------------------------------------------------------

    def _ack(self, addr: Address, msg: mav.MAVLink_message, result: int, mission_type: int) -> None:
        self.link.send(mav.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(), result,
                                                       mission_type), addr)

    def _on_mission_count(self, msg: mav.MAVLink_message, addr: Address) -> None:
        kind = getattr(msg, "mission_type", 0)
        if kind != mav.MAV_MISSION_TYPE_MISSION:
            self._ack(addr, msg, mav.MAV_MISSION_ACCEPTED if msg.count == 0 else mav.MAV_MISSION_UNSUPPORTED, kind)
            return
        up = self.upload
        if up is not None and (msg.get_srcSystem(), msg.get_srcComponent()) != (up.sysid, up.compid):
            # another ground station's upload is in progress: PX4 is busy with its partner
            self.statustext(mav.MAV_SEVERITY_CRITICAL, "Mission upload busy")
            self._ack(addr, msg, mav.MAV_MISSION_ERROR, kind)
            return
        if msg.count > MAX_MISSION_ITEMS:
            self._ack(addr, msg, mav.MAV_MISSION_NO_SPACE, kind)
            return
        if msg.count == 0:
            self.pilots.missions.upload(self.row, [])
            self._ack(addr, msg, mav.MAV_MISSION_ACCEPTED, kind)
            return
        self.upload = Upload(addr, msg.get_srcSystem(), msg.get_srcComponent(), msg.count, kind)
        self._request_next()

    def _request_next(self) -> None:
        up = self.upload
        assert up is not None
        up.asked_at = time.monotonic()
        self.link.send(mav.MAVLink_mission_request_int_message(up.sysid, up.compid, len(up.items),
                                                               up.mission_type), up.peer)

    def _retry_upload(self) -> None:
        up = self.upload
        if up is None or time.monotonic() - up.asked_at < UPLOAD_RETRY_S:
            return
        if up.retries >= UPLOAD_RETRIES:
            log.warning("vehicle %d: mission upload abandoned after %d retries", self.sysid, up.retries)
            self.link.send(mav.MAVLink_mission_ack_message(up.sysid, up.compid, mav.MAV_MISSION_OPERATION_CANCELLED,
                                                           up.mission_type), up.peer)
            self.upload = None
            return
        up.retries += 1
        self._request_next()

    def _on_mission_item_int(self, msg: mav.MAVLink_message, addr: Address) -> None:
        global_frame = msg.frame in GLOBAL_INT_FRAMES
        self._item(msg, addr, msg.x / 1e7 if global_frame else float(msg.x),
                   msg.y / 1e7 if global_frame else float(msg.y))

    def _on_mission_item(self, msg: mav.MAVLink_message, addr: Address) -> None:
        self._item(msg, addr, float(msg.x), float(msg.y))

    def _item(self, msg: mav.MAVLink_message, addr: Address, x: float, y: float) -> None:
        up = self.upload
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        if up is None:
            done = self.uploaded
            if done is not None and partner == (done.sysid, done.compid) and msg.seq == done.count - 1:
                # the last item again: our ACK was lost, so acknowledge once more (as PX4 does)
                self.link.send(mav.MAVLink_mission_ack_message(done.sysid, done.compid, mav.MAV_MISSION_ACCEPTED,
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
        up.items.append(MissionItem(msg.seq, msg.frame, msg.command, msg.param1, msg.param2, msg.param3,
                                    msg.param4, x, y, msg.z, msg.autocontinue))
        up.retries = 0
        if len(up.items) < up.count:
            self._request_next()
            return
        self.pilots.missions.upload(self.row, up.items)
        log.info("vehicle %d: mission of %d items uploaded", self.sysid, len(up.items))
        self.link.send(mav.MAVLink_mission_ack_message(up.sysid, up.compid, mav.MAV_MISSION_ACCEPTED,
                                                       up.mission_type), up.peer)
        self.upload, self.uploaded = None, up

    def _on_mission_request_list(self, msg: mav.MAVLink_message, addr: Address) -> None:
        kind = getattr(msg, "mission_type", 0)
        count = len(self.pilots.missions.items[self.row]) if kind == mav.MAV_MISSION_TYPE_MISSION else 0
        self.link.send(mav.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(), count, kind),
                       addr)

    def _on_mission_request_int(self, msg: mav.MAVLink_message, addr: Address) -> None:
        items = self.pilots.missions.items[self.row]
        kind = getattr(msg, "mission_type", 0)
        if kind != mav.MAV_MISSION_TYPE_MISSION or not 0 <= msg.seq < len(items):
            self._ack(addr, msg, mav.MAV_MISSION_INVALID_SEQUENCE, kind)
            return
        it = items[msg.seq]
        global_frame = it.frame in GLOBAL_INT_FRAMES
        current = int(msg.seq == self.pilots.missions.current[self.row])
        self.link.send(mav.MAVLink_mission_item_int_message(
            msg.get_srcSystem(), msg.get_srcComponent(), it.seq, it.frame, it.command, current, it.autocontinue,
            it.p1, it.p2, it.p3, it.p4, int(round(it.x * 1e7)) if global_frame else int(it.x),
            int(round(it.y * 1e7)) if global_frame else int(it.y), it.z, kind), addr)

    _on_mission_request = _on_mission_request_int

    def _on_mission_ack(self, msg: mav.MAVLink_message, addr: Address) -> None:
        pass

    def _on_mission_clear_all(self, msg: mav.MAVLink_message, addr: Address) -> None:
        kind = getattr(msg, "mission_type", 0)
        if kind in (mav.MAV_MISSION_TYPE_MISSION, mav.MAV_MISSION_TYPE_ALL):
            self.pilots.missions.upload(self.row, [])
        self._ack(addr, msg, mav.MAV_MISSION_ACCEPTED, kind)

    def _on_mission_set_current(self, msg: mav.MAVLink_message, addr: Address) -> None:
        if self.pilots.missions.set_current(self.row, msg.seq) != ACCEPTED:
            self.statustext(mav.MAV_SEVERITY_WARNING, f"mission item {msg.seq} does not exist")


def _name(param_id: str | bytes) -> str:
    if isinstance(param_id, bytes):
        param_id = param_id.decode(errors="replace")
    return param_id.split("\x00", 1)[0]
