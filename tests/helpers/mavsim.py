"""A MAVLink test bench without zenoh: autopilots + endpoints + a point-mass world, stepped in a thread.

The simulation thread owns every autopilot and socket; the test thread plays the
ground station with pymavlink over loopback UDP and waits with deadlines. A bench
made with threaded=False is stepped by the test, tick by tick in sim time: what it
`send`s goes in as frames from the zenoh bridge do, and `sent` is what came out.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Sequence

import numpy as np
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from agents.autopilot import Autopilots
from agents.mavlink.config import MavlinkConfig
from agents.mavlink.endpoints import MavlinkEndpoints
from helpers import PointMassWorld
from utsim.scenario import Uav
from utsim.scenario.model import Station

TICK_WALL_S = 0.002
"""Wall time per 20 ms tick: the bench runs at about 10x real time."""


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Bench:
    def __init__(self, uavs: Sequence[Uav], select: str = "all", key: bytes | None = None,
                 stations: Sequence[Station] = (), server: bool = False, threaded: bool = True) -> None:
        self.pilots = Autopilots.for_uavs(uavs, 5_000_000_000, stations=stations)
        self.world = PointMassWorld(sorted(uavs, key=lambda u: u.id))
        self.gcs_port = free_udp_port()
        self.server_port = free_udp_port() if server else None
        config = MavlinkConfig(select=select, target_host="127.0.0.1", base_port=self.gcs_port,
                               gcs_port=self.gcs_port, server_port=self.server_port, bind_host="127.0.0.1", key=key)
        self.names = [u.name for u in sorted(uavs, key=lambda u: u.id)]
        self.endpoints = MavlinkEndpoints(self.pilots, config, self.names)
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True) if threaded else None
        self._codec = mav.MAVLink(None, srcSystem=255, srcComponent=190)
        self._parser = mav.MAVLink(None)
        self.error: BaseException | None = None
        self.last_flags = np.zeros(len(uavs), dtype=np.uint32)
        """(N,) the agent flags of the last tick."""

    def __enter__(self) -> Bench:
        if self._thread is not None:
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(10)
        self.endpoints.close()
        if self.error is not None:
            raise self.error

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                with self.lock:
                    self.step()
                time.sleep(TICK_WALL_S)
        except BaseException as exc:
            self.error = exc

    def step(self) -> int:
        """One tick, as the agent host runs it; returns the sim time it observed, ns."""
        obs = self.world.observe()
        self.endpoints.poll()
        cmd = self.pilots.step(obs)
        self.last_flags = cmd.flags.copy()
        self.endpoints.stream(obs.sim_time_ns)
        self.world.apply(cmd)
        return obs.sim_time_ns

    def send(self, msg: mav.MAVLink_message, sysid: int = 1) -> None:
        """A ground station's message to vehicle `sysid`, handled at the next step."""
        self.endpoints.inject(sysid, [bytes(msg.pack(self._codec))])

    def sent(self) -> list[mav.MAVLink_message]:
        """Every message the vehicles sent since the last call, in order."""
        return [self._parser.decode(bytearray(frame)) for _, _, out in self.endpoints.frames() for frame in out]

    def position(self, row: int = 0) -> np.ndarray:
        with self.lock:
            return self.world.position[row].copy()

    def velocity(self, row: int = 0) -> np.ndarray:
        with self.lock:
            return self.world.velocity[row].copy()

    def gcs(self, index: int = 0, key: bytes | None = None) -> mavutil.mavfile:
        """A ground station: in client mode listening where vehicle `index` sends, in server mode dialling it."""
        if self.server_port is not None:
            conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{self.server_port + index}", source_system=255,
                                              source_component=190, dialect="common")
            conn.mav.heartbeat_send(6, 8, 0, 0, 0)
        else:
            conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{self.gcs_port}", source_system=255,
                                              source_component=190, dialect="common")
        # the bench runs at about 10x real time, so the streams come 10x as fast as from a real vehicle: room
        # for the seconds a test spends not reading (waiting on the world), lest the kernel drop an ACK
        conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
        if key is not None:
            conn.setup_signing(key, sign_outgoing=True)
        return conn


def wait_for(conn: mavutil.mavfile, kind: str | list[str], timeout_s: float = 10.0,
             where: Callable[[object], bool] = lambda m: True) -> object:
    """The first message of `kind` meeting `where`, within `timeout_s` wall seconds; fails otherwise."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=kind, blocking=True, timeout=max(0.01, deadline - time.monotonic()))
        if msg is not None and where(msg):
            return msg
    raise AssertionError(f"no {kind} within {timeout_s} s")


def until(predicate: Callable[[], bool], timeout_s: float = 20.0, poll_s: float = 0.02) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(poll_s)
    raise AssertionError("condition not met in time")


def command(conn: mavutil.mavfile, cmd: int, *params: float, sysid: int = 1, timeout_s: float = 5.0) -> int:
    """COMMAND_LONG and its COMMAND_ACK's result."""
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(sysid, 1, cmd, 0, *p)
    ack = wait_for(conn, "COMMAND_ACK", timeout_s, lambda m: m.command == cmd)
    return int(ack.result)
