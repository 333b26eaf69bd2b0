"""What the parts of a MAVLink vehicle share: how they answer, and how they are dispatched to.

Each part of a vehicle (agents.mavlink.commands_protocol, params_protocol, mission_protocol,
streams) serves one of the protocols PX4 serves in its own module, and is built from what it
needs: the autopilots' row it speaks for and a `Send` that puts a message on the vehicle's
link. `handlers()` names the messages it takes, so a part can be driven alone in a test.
"""

from __future__ import annotations

from collections.abc import Callable

from pymavlink.dialects.v20 import common as mav

from agents.mavlink.udp import Address

Send = Callable[[mav.MAVLink_message, Address | None], None]
"""Send a message to one peer (an address), or to every peer (None)."""
Handler = Callable[[mav.MAVLink_message, Address], None]
"""Takes one received message and the address it came from."""
GLOBAL_INT_FRAMES = (mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                     mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT,
                     mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT)
"""Frames whose x, y are latitude and longitude (degrees x 1e7 in the _INT messages)."""


def sender(msg: mav.MAVLink_message) -> tuple[int, int]:
    """(system, component) of a message's sender: who an answer is addressed to."""
    return msg.get_srcSystem(), msg.get_srcComponent()


def text(value: str | bytes) -> str:
    """A MAVLink char[] field (a parameter id, ...) as a string, cut at its first NUL."""
    if isinstance(value, bytes):
        value = value.decode(errors="replace")
    return value.split("\x00", 1)[0]


def statustext(severity: int, words: str) -> mav.MAVLink_message:
    """STATUSTEXT of `words` (cut to the field's 50 bytes)."""
    return mav.MAVLink_statustext_message(severity, words.encode()[:50])
