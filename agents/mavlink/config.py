"""Which vehicles get MAVLink endpoints, where they send, and the signing key."""

from __future__ import annotations

import hashlib
import re
from collections.abc import Sequence
from dataclasses import dataclass

from agents.errors import AgentError

OFFBOARD_BASE_PORT = 14540
"""PX4 SITL: vehicle i sends to 14540 + i (MAVSDK, MAVProxy: udpin://0.0.0.0:14540)."""
GCS_PORT = 14550
"""QGroundControl listens here."""
MAX_SYSID = 250


@dataclass(frozen=True)
class MavlinkConfig:
    select: str = "none"
    """all | none | comma-separated indexes (0-based, scenario order), names, or ranges A-B."""
    target_host: str = "127.0.0.1"
    base_port: int = OFFBOARD_BASE_PORT
    gcs_port: int = GCS_PORT
    server_port: int | None = None
    """Server mode: vehicle i listens on server_port + i and answers whoever talks to it (sends nowhere else)."""
    bind_host: str = "0.0.0.0"
    key: bytes | None = None
    """32-byte MAVLink 2 signing key: incoming unsigned or wrongly signed messages are rejected."""

    @property
    def enabled(self) -> bool:
        return self.select.strip().lower() != "none"


def signing_key(text: str) -> bytes:
    """64 hex digits as the key itself; anything else hashed with SHA-256 (MAVProxy's `signing setup PASSPHRASE`)."""
    if re.fullmatch(r"[0-9a-fA-F]{64}", text):
        return bytes.fromhex(text)
    return hashlib.sha256(text.encode()).digest()


def selected(select: str, names: Sequence[str]) -> list[int]:
    """0-based vehicle indexes chosen by `select` among vehicles `names` (scenario order)."""
    text = select.strip()
    if text.lower() == "none" or not text:
        return []
    if text.lower() == "all":
        chosen = list(range(len(names)))
    else:
        chosen = []
        by_name = {n: i for i, n in enumerate(names)}
        for part in (p.strip() for p in text.split(",")):
            if part in by_name:
                chosen.append(by_name[part])
            elif re.fullmatch(r"\d+", part):
                chosen.append(int(part))
            elif m := re.fullmatch(r"(\d+)-(\d+)", part):
                lo, hi = int(m.group(1)), int(m.group(2))
                if hi < lo:
                    raise AgentError(f"--mavlink range {part!r}: the end is before the start")
                chosen.extend(range(lo, hi + 1))
            else:
                raise AgentError(f"--mavlink {part!r}: not a vehicle index, range A-B or name "
                                 f"(vehicles: 0..{len(names) - 1})")
        bad = [i for i in chosen if not 0 <= i < len(names)]
        if bad:
            raise AgentError(f"--mavlink: no vehicle {bad[0]} (vehicles: 0..{len(names) - 1})")
    too_big = [i for i in chosen if i + 1 > MAX_SYSID]
    if too_big:
        raise AgentError(f"--mavlink: vehicle {too_big[0]} would need system id {too_big[0] + 1} > {MAX_SYSID}")
    return sorted(set(chosen))
