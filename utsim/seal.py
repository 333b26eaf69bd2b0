"""Which samples belong to the run: the world's secret seals every sample of its participants.

The world draws a secret when it starts and gives it, in the JoinReply, to each
participant it admits (a query's reply goes only to the one that asked). Every sample the
world or a participant publishes carries as its attachment its sim time (8 bytes,
little-endian, as :func:`utsim.zconfig.sim_time_attachment`) followed by a 16-byte tag:
HMAC-SHA256, under the secret, of the key expression, the sim time and the payload. A
consumer acts on a sample only when its tag checks out, before it parses it, so a sample
of another run (another secret), one moved to another key or sim time, a changed, an
empty or an unsealed one, or one from a zenoh session that never joined, changes
nothing. A sample of this very run sent again is refused by the tick rules instead
(:class:`utsim.clock.TickGuard`, one answer a tick).

In a secure run (``utsim secure-config``) only the services with a certificate of the run
can ask to join, and each only under its own name, so the secret stays with them. A run on
an open network keeps out samples from other runs and stale or damaged ones, not a
malicious peer that joins it.

MAVLink frames (``mavlink/<sysid>/...``, which a bridge outside the run publishes too)
and a replay's samples are not sealed.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from typing import TYPE_CHECKING

from utsim.errors import JoinError, WireError

if TYPE_CHECKING:
    import zenoh

SECRET_BYTES = 32
TAG_BYTES = 16
TIME_BYTES = 8
SEALED_BYTES = TIME_BYTES + TAG_BYTES


class NotOfRun(WireError):
    """A sample whose seal does not check out (another run's, changed, moved, or none)."""


class RunSeal:
    """Seals and opens the samples of one run."""

    def __init__(self, secret: bytes) -> None:
        if len(secret) != SECRET_BYTES:
            raise NotOfRun(f"a run key is {SECRET_BYTES} bytes, this one {len(secret)}")
        self._key = bytes(secret)

    @classmethod
    def new(cls) -> RunSeal:
        return cls(secrets.token_bytes(SECRET_BYTES))

    @property
    def secret(self) -> bytes:
        return self._key

    @property
    def fingerprint(self) -> str:
        """Names this very run (not its secret): two runs under one run id have two fingerprints."""
        return hmac.new(self._key, b"utsim run fingerprint", hashlib.sha256).hexdigest()[:32]

    def _tag(self, key: str, time_bytes: bytes, payload: bytes) -> bytes:
        mac = hmac.new(self._key, key.encode(), hashlib.sha256)
        mac.update(b"\0")
        mac.update(time_bytes)
        mac.update(payload)
        return mac.digest()[:TAG_BYTES]

    def attachment(self, key: str, sim_time_ns: int, payload: bytes) -> bytes:
        """What a sample of `payload` on `key` at `sim_time_ns` carries as its attachment."""
        time_bytes = int(sim_time_ns).to_bytes(TIME_BYTES, "little")
        return time_bytes + self._tag(key, time_bytes, payload)

    def put(self, publisher: zenoh.Publisher | zenoh.ext.AdvancedPublisher, sim_time_ns: int, payload: bytes) -> None:
        """Publish `payload` sealed for the run, on the publisher's own key."""
        publisher.put(payload, attachment=self.attachment(str(publisher.key_expr), sim_time_ns, payload))

    def opened(self, sample: zenoh.Sample) -> bytes:
        """The payload of a zenoh sample sealed for the run; raises :class:`NotOfRun` when it is not."""
        payload = sample.payload.to_bytes()
        attachment = sample.attachment
        self.open(str(sample.key_expr), payload, None if attachment is None else attachment.to_bytes())
        return payload

    def open(self, key: str, payload: bytes, attachment: bytes | None) -> int:
        """The sim time of a sample sealed for this run; raises :class:`NotOfRun` saying why not."""
        if attachment is None or len(attachment) != SEALED_BYTES:
            raise NotOfRun(f"not sealed for the run ({'no' if attachment is None else len(attachment)} "
                           f"attachment bytes, a seal is {SEALED_BYTES})")
        time_bytes, tag = attachment[:TIME_BYTES], attachment[TIME_BYTES:]
        if not hmac.compare_digest(tag, self._tag(key, time_bytes, payload)):
            raise NotOfRun("its seal does not check out: another run's, or changed on the way")
        return int.from_bytes(time_bytes, "little")


def from_join(run_key: bytes) -> RunSeal:
    """The seal of the run a JoinReply admitted to; a reply without a good key is a failed join."""
    if len(run_key) != SECRET_BYTES:
        raise JoinError(f"the world's join reply carries a run key of {len(run_key)} bytes, not {SECRET_BYTES} "
                        "(a world of another UTSim version?)")
    return RunSeal(run_key)
