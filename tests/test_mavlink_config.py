"""Which vehicles get MAVLink endpoints (--mavlink), and the signing key (--mavlink-key)."""

from __future__ import annotations

import hashlib

import pytest

from agents.errors import AgentError
from agents.mavlink.config import selected, signing_key
from utsim.keys import Keys

NAMES = ["drone 1", "drone 2", "drone 3", "scout", "drone 5"]


@pytest.mark.parametrize("text, expected", [
    ("none", []), ("", []), ("all", [0, 1, 2, 3, 4]), ("0", [0]), ("3,1", [1, 3]), ("1-3", [1, 2, 3]),
    ("scout,0", [0, 3]), ("drone 5", [4]), ("0-1,1,4", [0, 1, 4]),
])
def test_selection(text: str, expected: list[int]) -> None:
    assert selected(text, NAMES) == expected


@pytest.mark.parametrize("text", ["7", "3-1", "nobody", "1-x"])
def test_a_bad_selection_names_what_is_wrong(text: str) -> None:
    with pytest.raises(AgentError, match="--mavlink"):
        selected(text, NAMES)


def test_more_than_250_vehicles_cannot_all_have_system_ids() -> None:
    with pytest.raises(AgentError, match="system id 251"):
        selected("all", [f"u{i}" for i in range(251)])


def test_signing_key_is_hex_or_a_hashed_passphrase() -> None:
    assert signing_key("ab" * 32) == bytes.fromhex("ab" * 32)
    assert signing_key("secret") == hashlib.sha256(b"secret").digest()


def test_mavlink_keys_carry_mavlink_frames() -> None:
    keys = Keys("r1")
    assert keys.mavlink(7, "out") == "utsim/r1/mavlink/7/out"
    assert keys.message_type(keys.mavlink(7, "in")) == "utsim.v1.MavlinkFrames"
    assert keys.message_type("utsim/r1/mavlink/x/out") is None
    with pytest.raises(Exception, match="direction"):
        keys.mavlink(1, "sideways")
