"""One vehicle's UDP socket and MAVLink 2 codec.

The socket is non-blocking and read once per tick by the host's loop (no thread).
Outgoing telemetry goes to every peer: the configured targets and whoever has
talked to the vehicle; answers go only to the sender. Every frame in or out is also
kept for the zenoh mirror (``frames_in`` / ``frames_out``, emptied by the caller).
Garbage and rejected (unsigned / wrongly signed) input is counted and dropped.
"""

from __future__ import annotations

import logging
import socket
import time
from collections import deque
from collections.abc import Iterator

from pymavlink.dialects.v20 import common as mav

log = logging.getLogger(__name__)

Address = tuple[str, int]
ZENOH_PEER: Address = ("zenoh", 0)
"""Where frames injected from zenoh (`utsim mavlink-bridge`) come from; answers to it go out on zenoh only."""
MAX_DATAGRAM = 65535
SIGNING_EPOCH_S = 1420070400  # 2015-01-01, the MAVLink signing timestamp's origin


def signing_timestamp() -> int:
    """Now, in the signing timestamp's units of 10 microseconds since 2015-01-01."""
    return int((time.time() - SIGNING_EPOCH_S) * 100_000)


class UdpLink:
    """A vehicle's socket, its peers and a MAVLink codec with system id `sysid`, component 1."""

    def __init__(self, sysid: int, bind: Address, targets: list[Address], key: bytes | None = None) -> None:
        self.sysid = sysid
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:  # no SO_REUSEADDR: a second run binding the same port would silently take this one's datagrams
            self.sock.bind(bind)
        except OSError:
            self.sock.close()
            raise
        self.sock.setblocking(False)
        self.port = int(self.sock.getsockname()[1])
        self.targets = list(dict.fromkeys(targets))
        self.peers: list[Address] = list(self.targets)
        self.out = mav.MAVLink(None, srcSystem=sysid, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
        self._parsers: dict[Address, mav.MAVLink] = {}
        self._seq: dict[Address, int] = {}
        """The sequence number of the next frame to each peer (ZENOH_PEER: the mirror)."""
        self.key = key
        if key is not None:
            self.out.signing.secret_key = key
            self.out.signing.sign_outgoing = True
            self.out.signing.link_id = 0
            self.out.signing.timestamp = signing_timestamp()
        self._injected: deque[bytes] = deque()
        """Frames from zenoh: appended by zenoh's thread, taken by the host's (deque's ends are thread-safe)."""
        self.frames_in: list[bytes] = []
        self.frames_out: list[bytes] = []
        self.received = 0
        self.garbage = 0
        """Bytes that were not a valid MAVLink message (bad CRC, truncated, noise)."""
        self.rejected = 0
        """Messages refused by signing (unsigned, wrong key, replayed)."""
        self.send_errors = 0

    def close(self) -> None:
        self.sock.close()

    def _parser(self, addr: Address) -> mav.MAVLink:
        parser = self._parsers.get(addr)
        if parser is None:
            parser = mav.MAVLink(None, srcSystem=self.sysid, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
            parser.robust_parsing = True
            if self.key is not None:
                parser.signing.secret_key = self.key
                parser.signing.timestamp = signing_timestamp()
                parser.signing.allow_unsigned_callback = None
            self._parsers[addr] = parser
        return parser

    def inject(self, data: bytes) -> None:
        """Bytes from a ground station reached over zenoh (any thread); read by the next `receive`."""
        self._injected.append(data)

    def _datagrams(self, readable: bool) -> Iterator[tuple[bytes, Address]]:
        while readable:
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:  # e.g. ICMP port unreachable reported on a later call
                log.debug("vehicle %d: socket error %s", self.sysid, exc)
                continue
            yield data, (addr[0], int(addr[1]))
        while self._injected:
            yield self._injected.popleft(), ZENOH_PEER

    def receive(self, readable: bool = True) -> Iterator[tuple[mav.MAVLink_message, Address]]:
        """Every message waiting on the socket (when `readable`: a selector found datagrams there) or injected
        from zenoh, with its sender."""
        for data, addr in self._datagrams(readable):
            parser = self._parser(addr)
            try:
                messages = parser.parse_buffer(data) or []
            except Exception as exc:
                self.garbage += 1
                log.debug("vehicle %d: undecodable datagram from %s: %s", self.sysid, addr, exc)
                continue
            for msg in messages:
                if isinstance(msg, mav.MAVLink_bad_data):
                    if "signature" in str(getattr(msg, "reason", "")).lower():
                        self.rejected += 1
                    else:
                        self.garbage += 1
                    continue
                if addr == ZENOH_PEER:
                    self.received += 1
                    yield msg, addr  # already on zenoh: not mirrored again
                    continue
                if addr not in self.peers:
                    self.peers.append(addr)
                    log.info("vehicle %d: ground station at %s:%d", self.sysid, *addr)
                self.received += 1
                self.frames_in.append(bytes(msg.get_msgbuf()))
                yield msg, addr

    def send(self, msg: mav.MAVLink_message, to: Address | None = None) -> None:
        """Pack `msg` (signed if a key is set) and send it to `to`, or to every peer.

        Each peer, and the zenoh mirror of `frames_out`, has its own sequence number, as each
        of PX4's MAVLink instances has: a frame sent to one peer is no gap in another's count.
        A frame is packed once per sequence number it goes out with (once, while the peers
        have had the same frames).
        """
        packed: dict[int, bytes] = {}

        def frame_for(dest: Address) -> bytes:
            seq = self._seq.get(dest, 0)
            self._seq[dest] = (seq + 1) % 256
            frame = packed.get(seq)
            if frame is None:
                self.out.seq = seq
                frame = packed[seq] = bytes(msg.pack(self.out))
            return frame

        self.frames_out.append(frame_for(ZENOH_PEER))
        for addr in ([to] if to is not None else self.peers):
            if addr == ZENOH_PEER:
                continue  # the zenoh mirror of frames_out carries it
            try:
                self.sock.sendto(frame_for(addr), addr)
            except OSError:
                self.send_errors += 1
