"""`utsim mavlink-bridge`: a run's MAVLink vehicles as UDP endpoints on another machine.

The agent host mirrors every vehicle's frames on zenoh (``utsim/<run>/mavlink/<sysid>/out``);
the bridge sends them from one local UDP socket per vehicle to HOST:14540+(sysid-1) and
HOST:14550 (and to whoever talks to that socket), and publishes what ground stations
send back on ``utsim/<run>/mavlink/<sysid>/in``, which the agent host handles as if it
had come over its own socket. It stops on the run's end, SIGINT or SIGTERM.
"""

from __future__ import annotations

import logging
import queue
import select
import socket
from dataclasses import dataclass

import zenoh

from agents.mavlink.config import GCS_PORT, MAX_SYSID, OFFBOARD_BASE_PORT
from utsim import zconfig
from utsim.errors import UtsimError
from utsim.keys import Keys
from utsim.proto.utsim_pb2 import MavlinkFrames
from utsim.service import EXIT_INTERRUPTED
from utsim.signals import sigterm_as_interrupt

log = logging.getLogger(__name__)

POLL_S = 0.05
Address = tuple[str, int]


@dataclass(frozen=True)
class BridgeConfig:
    run_id: str
    udp_target: str = "127.0.0.1"
    select: str = "all"
    """System ids to bridge: all, or comma-separated ids / ranges A-B."""
    base_port: int = OFFBOARD_BASE_PORT
    gcs_port: int = GCS_PORT
    bind_host: str = "0.0.0.0"


def wanted_sysids(select: str) -> set[int] | None:
    """None for all; raises UtsimError on a malformed list."""
    text = select.strip().lower()
    if text == "all":
        return None
    ids: set[int] = set()
    for part in text.split(","):
        lo, _, hi = part.strip().partition("-")
        try:
            ids.update(range(int(lo), int(hi or lo) + 1))
        except ValueError:
            raise UtsimError(f"--sysids {part!r}: expected system ids or ranges A-B") from None
    outside = sorted(i for i in ids if not 1 <= i <= MAX_SYSID)
    if outside:
        raise UtsimError(f"--sysids: no system id {outside[0]} (system ids are 1..{MAX_SYSID}: "
                         "a vehicle's index + 1)")
    return ids


class _Port:
    def __init__(self, sysid: int, config: BridgeConfig) -> None:
        self.sysid = sysid
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((config.bind_host, 0))
        self.sock.setblocking(False)
        self.peers: list[Address] = list(dict.fromkeys([(config.udp_target, config.base_port + sysid - 1),
                                                        (config.udp_target, config.gcs_port)]))

    def send(self, frames: list[bytes]) -> None:
        for frame in frames:
            for peer in self.peers:
                try:
                    self.sock.sendto(frame, peer)
                except OSError:
                    pass


class Bridge:
    """Zenoh <-> UDP for the vehicles of one run (no zenoh calls from the socket side's thread but this one)."""

    def __init__(self, session: zenoh.Session, config: BridgeConfig) -> None:
        self.session = session
        self.config = config
        self.keys = Keys(config.run_id)
        self.wanted = wanted_sysids(config.select)
        self.ports: dict[int, _Port] = {}
        self.publishers: dict[int, zenoh.Publisher] = {}
        self.incoming: queue.SimpleQueue[tuple[int, list[bytes], int] | None] = queue.SimpleQueue()
        self.forwarded = 0
        self.subscribers = [session.declare_subscriber(self.keys.any_mavlink("out"), self._on_out),
                            session.declare_subscriber(self.keys.end, lambda s: self.incoming.put(None))]

    def _on_out(self, sample: zenoh.Sample) -> None:
        try:
            sysid = int(self.keys.relative(str(sample.key_expr))[1])
            frames = MavlinkFrames.FromString(sample.payload.to_bytes())
        except Exception as exc:
            log.warning("ignoring %s: %s", sample.key_expr, exc)
            return
        if self.wanted is None or sysid in self.wanted:
            self.incoming.put((sysid, list(frames.frames), int(frames.sim_time_ns)))

    def serve(self) -> int:
        while True:
            try:
                item = self.incoming.get(timeout=POLL_S)
                while True:
                    if item is None:
                        log.info("run ended; forwarded %d frames", self.forwarded)
                        return 0
                    self._forward(*item)
                    item = self.incoming.get_nowait()
            except queue.Empty:
                pass
            self._read_sockets()

    def _forward(self, sysid: int, frames: list[bytes], sim_time_ns: int) -> None:
        port = self.ports.get(sysid)
        if port is None:
            port = self.ports[sysid] = _Port(sysid, self.config)
            log.info("vehicle %d: udp port %d sending to %s", sysid, port.sock.getsockname()[1],
                     ", ".join(f"{h}:{p}" for h, p in port.peers))
        port.send(frames)
        self.forwarded += len(frames)
        self.last_sim_ns = sim_time_ns

    def _read_sockets(self) -> None:
        if not self.ports:
            return
        readable, _, _ = select.select([p.sock for p in self.ports.values()], [], [], 0)
        for port in self.ports.values():
            if port.sock not in readable:
                continue
            while True:
                try:
                    data, addr = port.sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:
                    continue
                peer = (addr[0], int(addr[1]))
                if peer not in port.peers:
                    port.peers.append(peer)
                self._publish_in(port.sysid, data)

    def _publish_in(self, sysid: int, data: bytes) -> None:
        publisher = self.publishers.get(sysid)
        if publisher is None:
            key = self.keys.mavlink(sysid, "in")
            publisher = self.publishers[sysid] = zconfig.publisher(self.session, key, self.keys.message_type(key))
        now = getattr(self, "last_sim_ns", 0)
        publisher.put(MavlinkFrames(sim_time_ns=now, sysid=sysid, frames=[data]).SerializeToString(),
                      attachment=zconfig.sim_time_attachment(now))

    def close(self) -> None:
        for subscriber in self.subscribers:
            subscriber.undeclare()
        for publisher in self.publishers.values():
            publisher.undeclare()
        for port in self.ports.values():
            port.sock.close()


def main(config: BridgeConfig, zenoh_options: zconfig.ZenohOptions) -> int:
    """Bridge until the run ends (0) or an interrupt (130)."""
    Keys(config.run_id)
    wanted_sysids(config.select)
    session = zconfig.open_session(zenoh_options)
    bridge = Bridge(session, config)
    try:
        with sigterm_as_interrupt():
            return bridge.serve()
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    finally:
        bridge.close()
        session.close()
