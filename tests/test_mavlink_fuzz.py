"""Hostile input never escapes a vehicle's handlers: every handled message type with random, extreme fields."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from helpers import PointMassWorld, uav
from pymavlink.dialects.v20 import common as mav

from agents.autopilot import Autopilots
from agents.mavlink.udp import UdpLink
from agents.mavlink.vehicle import Vehicle

INT_RANGES = {"int8_t": (-128, 127), "uint8_t": (0, 255), "int16_t": (-32768, 32767), "uint16_t": (0, 65535),
              "int32_t": (-2**31, 2**31 - 1), "uint32_t": (0, 2**32 - 1), "int64_t": (-2**63, 2**63 - 1),
              "uint64_t": (0, 2**64 - 1)}
FLOATS = (math.nan, math.inf, -math.inf, 0.0, -1.0, 1.0, 1e30, -1e30, 3.0, 400.0, 0.5)
INTERESTING = (0, 1, 2, 3, 4, 5, 6, 16, 20, 21, 22, 176, 178, 192, 300, 400, 511, 512, 31010, 31011)


def value(kind: str, length: int, rng: random.Random) -> object:
    if kind == "char":
        return bytes(rng.randrange(32, 127) for _ in range(rng.randrange(0, length + 1)))
    if kind in ("float", "double"):
        one = lambda: rng.choice(FLOATS) if rng.random() < 0.7 else rng.uniform(-1e4, 1e4)  # noqa: E731
    else:
        lo, hi = INT_RANGES[kind]
        one = lambda: rng.choice([v for v in INTERESTING if lo <= v <= hi] + [lo, hi, rng.randint(lo, hi)])  # noqa: E731
    return [one() for _ in range(length)] if length else one()


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_random_messages_of_every_handled_type_are_answered_or_dropped() -> None:
    rng = random.Random(4)
    craft = uav(1, (0, 0, 5), ["move x10 y10 z0"])
    pilots = Autopilots.for_uavs([craft], 5_000_000_000)
    world = PointMassWorld([craft])
    pilots.step(world.observe())
    link = UdpLink(1, ("127.0.0.1", 0), [])
    vehicle = Vehicle(pilots, 0, link)
    gcs = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    parser = mav.MAVLink(None)
    handled = [cls for cls in mav.mavlink_map.values() if cls.msgname in vehicle.message_types]
    assert len(handled) == len(vehicle.message_types) >= 15
    try:
        for _ in range(150):
            for cls in handled:
                # fieldtypes follow fieldnames; array_lengths follow the wire order (ordered_fieldnames).
                msg = cls(*[value(kind, cls.array_lengths[cls.ordered_fieldnames.index(name)], rng)
                            for name, kind in zip(cls.fieldnames, cls.fieldtypes)])
                if "target_system" in cls.fieldnames:
                    msg.target_system = rng.choice([0, 1, 1, 1, 7])
                wire = parser.decode(bytearray(msg.pack(gcs)))
                vehicle.handle(wire, ("127.0.0.1", 9))
            for _ in range(5):
                command = pilots.step(world.observe())
                assert np.isfinite(command.velocity).all() and np.isfinite(command.yaw).all()
                world.apply(command)
                vehicle.stream(world.tick * 20_000_000)
                assert np.isfinite(pilots.nav.target).all()
    finally:
        link.close()
