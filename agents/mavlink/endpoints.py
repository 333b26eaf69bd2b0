"""All MAVLink vehicles of one agent host: sockets opened, polled and streamed once per tick.

Vehicle i (0-based index in the scenario, so UAV id i + 1) has system id i + 1 and,
in the default client mode, sends to TARGET:14540+i and TARGET:14550 as PX4 SITL
does (another base and ground-station port keep two runs on one machine apart); in server mode it listens on SERVER_PORT+i and answers whoever talks to it.
Vehicles that a ground station may fly never report PLAN_DONE, so a run with
endpoints goes on until --until or Ctrl-C.
"""

from __future__ import annotations

import logging
import selectors
from typing import Any

from agents.autopilot import Autopilots
from agents.errors import AgentError
from agents.mavlink.config import MavlinkConfig, selected
from agents.mavlink.udp import UdpLink
from agents.mavlink.vehicle import Vehicle

log = logging.getLogger(__name__)

MAX_PORT = 65535


class MavlinkEndpoints:
    """The MAVLink vehicles among `pilots`' rows."""

    def __init__(self, pilots: Autopilots, config: MavlinkConfig, names: list[str]) -> None:
        self.pilots = pilots
        self.config = config
        self.vehicles: list[Vehicle] = []
        self._selector = selectors.DefaultSelector()
        """Every vehicle's socket, registered with its vehicle."""
        rows_by_id = {int(uid): row for row, uid in enumerate(pilots.ids)}
        chosen = [i for i in selected(config.select, names) if i + 1 in rows_by_id]
        try:
            for index in chosen:
                sysid = index + 1
                row = rows_by_id[sysid]
                if config.server_port is not None:
                    bind = (config.bind_host, config.server_port + index)
                    targets = []
                else:
                    if config.base_port + index > MAX_PORT:
                        raise AgentError(f"mavlink vehicle {index} ({names[index]}) would send to port "
                                         f"{config.base_port + index}, past {MAX_PORT}: choose a lower "
                                         "--mavlink-base-port")
                    bind = (config.bind_host, 0)
                    targets = [(config.target_host, config.base_port + index), (config.target_host, config.gcs_port)]
                try:
                    link = UdpLink(sysid, bind, targets, config.key)
                except OSError as exc:
                    raise AgentError(f"mavlink vehicle {index} ({names[index]}): cannot bind udp {bind[0]}:{bind[1]}: "
                                     f"{exc.strerror} (another run or program holds it: choose another "
                                     f"--mavlink-server port)") from exc
                vehicle = Vehicle(pilots, row, link)
                self.vehicles.append(vehicle)
                self._selector.register(link.sock, selectors.EVENT_READ, vehicle)
                pilots.never_done[row] = True
        except (OSError, AgentError):
            self.close()
            raise
        for v in self.vehicles:
            log.info("mavlink vehicle %d (%s): system id %d, udp port %d, sending to %s%s", v.row, names[v.sysid - 1],
                     v.sysid, v.link.port, ", ".join(f"{h}:{p}" for h, p in v.link.targets) or "whoever talks to it",
                     ", signed" if config.key else "")

    def __len__(self) -> int:
        return len(self.vehicles)

    def poll(self) -> None:
        """Handle what every vehicle has received (once the autopilots have seen a first frame): one select
        over every vehicle's socket, then a read only where datagrams wait."""
        if not self.pilots.started:
            return
        ready = {key.data for key, _ in self._selector.select(0)} if self.vehicles else set()
        for vehicle in self.vehicles:
            vehicle.poll(readable=vehicle in ready)

    def stream(self, now_ns: int) -> None:
        """Send what is due; report the notices (emergencies, failsafes); then forget the mission progress reported."""
        notices = self.pilots.notices
        while notices:
            self.statustext(*notices.popleft())
        for vehicle in self.vehicles:
            vehicle.stream(now_ns)
        self.pilots.missions.reached.clear()
        self.pilots.missions.changed.clear()

    def statustext(self, row: int, severity: int, text: str) -> None:
        """STATUSTEXT from row's vehicle, if it has an endpoint."""
        for vehicle in self.vehicles:
            if vehicle.row == row:
                vehicle.statustext(severity, text)

    def inject(self, sysid: int, frames: list[bytes]) -> None:
        """Frames for vehicle `sysid` that came over zenoh (from any thread)."""
        for vehicle in self.vehicles:
            if vehicle.sysid == sysid:
                for frame in frames:
                    vehicle.link.inject(frame)

    def ports(self, names: list[str]) -> list[dict[str, Any]]:
        """What `utsim run` writes into summary.json: one entry per vehicle."""
        return [{"index": v.sysid - 1, "uav": int(self.pilots.ids[v.row]), "name": names[v.sysid - 1],
                 "sysid": v.sysid, "port": v.link.port, "bind": self.config.bind_host,
                 "server": self.config.server_port is not None,
                 "targets": [f"{h}:{p}" for h, p in v.link.targets], "signed": self.config.key is not None}
                for v in self.vehicles]

    def counters(self) -> dict[str, int]:
        return {"received": sum(v.link.received for v in self.vehicles),
                "garbage": sum(v.link.garbage for v in self.vehicles),
                "rejected_signature": sum(v.link.rejected for v in self.vehicles),
                "ignored": sum(v.ignored for v in self.vehicles)}

    def frames(self) -> list[tuple[int, list[bytes], list[bytes]]]:
        """(sysid, frames in, frames out) since the last call, for the zenoh mirror."""
        out = []
        for v in self.vehicles:
            if v.link.frames_in or v.link.frames_out:
                out.append((v.sysid, v.link.frames_in, v.link.frames_out))
                v.link.frames_in, v.link.frames_out = [], []
        return out

    def close(self) -> None:
        self._selector.close()
        for vehicle in self.vehicles:
            vehicle.link.close()
        self.vehicles = []
