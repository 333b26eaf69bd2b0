"""What the browser receives: the static scene once (JSON) and one binary frame per update.

Binary frame, little-endian, every array 4-byte aligned (the page reads it with typed-array views,
no per-UAV parsing)::

    offset  type        field
    0       4 bytes     magic b"UTV1"
    4       uint32      n, UAVs in the frame
    8       uint64      sim time, ns
    16      uint64      tick
    24      float32     realtime factor (sim seconds per wall second; 0 unknown)
    28      uint32      airborne UAVs (utsim.messages.UAV_COUNTS)
    32      uint32      collided UAVs
    36      float32     messages per sim second (transmissions the medium handled, last second)
    40      uint32      a, message arcs (deliveries of the last sim second)
    44      uint32      flags (bit 0: the run has ended)
    48      uint32[n]   UAV ids
    ...     float32[n]  x, metres east
    ...     float32[n]  y, metres north
    ...     float32[n]  heading, radians counter-clockwise from east
    ...     uint32[2a]  arcs: sender id, receiver id, ...
    ...     uint8[n]    state: index into :data:`utsim.foxglove.STATE_NAMES`

Down-sampling is by wall time (:class:`Throttle`): whatever the tick rate, at most
`max_rate_hz` frames a second leave the server, each built from the newest StateFrame.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np

from utsim.foxglove import (
    AWAITING_RGBA,
    COLLIDED_RGBA,
    EMERGENCY_RGBA,
    FLYING,
    LANDED,
    LOST_RGBA,
    STATE_NAMES,
    states,
)
from utsim.messages import StateFrame, uav_counts
from utsim.scenario import Scenario
from utsim.scenario.actions import Move

MAGIC = b"UTV1"
HEADER = struct.Struct("<4sIQQfIIfII")
HEADER_BYTES = HEADER.size
FLAG_ENDED = 1
HOVER_SPEED_MPS = 0.2
"""Below this horizontal speed a UAV keeps its last heading."""

_RGBA_BY_STATE = {"landed": LANDED, "flying": FLYING, "collided": COLLIDED_RGBA, "lost": LOST_RGBA,
                  "emergency": EMERGENCY_RGBA, "awaiting": AWAITING_RGBA}


class Throttle:
    """At most `max_rate_hz` updates per second of wall time."""

    def __init__(self, max_rate_hz: float) -> None:
        if not max_rate_hz > 0:
            raise ValueError(f"max_rate_hz must be positive, got {max_rate_hz}")
        self.period_s = 1.0 / max_rate_hz
        self._next_s: float | None = None

    def due(self, now_s: float) -> bool:
        """Whether an update may go out at wall time `now_s` (seconds); if so, the next one waits a period."""
        if self._next_s is not None and now_s < self._next_s:
            return False
        # Keep the cadence without bursts after a stall.
        self._next_s = now_s + self.period_s if self._next_s is None or now_s - self._next_s > self.period_s \
            else self._next_s + self.period_s
        return True

    def wait_s(self, now_s: float) -> float:
        """Seconds until the next update may go out."""
        return 0.0 if self._next_s is None else max(0.0, self._next_s - now_s)


@dataclass
class Counters:
    """The header numbers of one frame."""

    realtime_factor: float = 0.0
    messages_per_s: float = 0.0
    ended: bool = False


class Headings:
    """(N,) heading of each UAV from its velocity, remembered while it hovers."""

    def __init__(self) -> None:
        self._ids = np.zeros(0, np.uint32)
        self._heading = np.zeros(0, np.float32)

    def update(self, ids: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        vx, vy = velocity[:, 0], velocity[:, 1]
        moving = np.hypot(vx, vy) >= HOVER_SPEED_MPS
        fresh = np.arctan2(vy, vx).astype(np.float32)
        if not np.array_equal(ids, self._ids):
            self._ids = ids.copy()
            self._heading = np.zeros(ids.size, np.float32)
        self._heading = np.where(moving, fresh, self._heading).astype(np.float32)
        return self._heading




def encode_frame(frame: StateFrame, heading_rad: np.ndarray, arcs: np.ndarray, counters: Counters) -> bytes:
    """One binary update (layout in the module docstring); `arcs` is (A, 2) uint32 sender, receiver ids."""
    n = int(frame.ids.size)
    arcs = np.ascontiguousarray(arcs, dtype="<u4").reshape(-1, 2)
    status = np.asarray(frame.status, np.uint32)
    counts = uav_counts(status)
    header = HEADER.pack(MAGIC, n, int(frame.sim_time_ns), int(frame.tick), float(counters.realtime_factor),
                         counts["airborne"], counts["collided"],
                         float(counters.messages_per_s), int(arcs.shape[0]), FLAG_ENDED if counters.ended else 0)
    position = np.asarray(frame.position, np.float32).reshape(n, 3)
    return b"".join((
        header,
        np.ascontiguousarray(frame.ids, "<u4").tobytes(),
        np.ascontiguousarray(position[:, 0], "<f4").tobytes(),
        np.ascontiguousarray(position[:, 1], "<f4").tobytes(),
        np.ascontiguousarray(heading_rad, "<f4").tobytes(),
        arcs.tobytes(),
        states(status).astype(np.uint8).tobytes(),
    ))


@dataclass
class DecodedFrame:
    """A binary update read back (what the page sees)."""

    n: int
    sim_time_ns: int
    tick: int
    realtime_factor: float
    airborne: int
    collided: int
    messages_per_s: float
    ended: bool
    ids: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    arcs: np.ndarray
    state: np.ndarray


def decode_frame(data: bytes) -> DecodedFrame:
    if len(data) < HEADER_BYTES or data[:4] != MAGIC:
        raise ValueError("not a UTV1 view frame")
    magic, n, sim, tick, rtf, airborne, collided, rate, a, flags = HEADER.unpack_from(data)
    expected = HEADER_BYTES + 16 * n + 8 * a + n
    if len(data) != expected:
        raise ValueError(f"view frame of {len(data)} bytes, expected {expected} for {n} UAVs and {a} arcs")
    off = HEADER_BYTES

    def take(dtype: str, count: int) -> np.ndarray:
        nonlocal off
        out = np.frombuffer(data, dtype, count, off)
        off += out.nbytes
        return out

    ids, x, y, heading = take("<u4", n), take("<f4", n), take("<f4", n), take("<f4", n)
    arcs = take("<u4", 2 * a).reshape(a, 2)
    return DecodedFrame(n, sim, tick, rtf, airborne, collided, rate, bool(flags & FLAG_ENDED), ids, x, y, heading,
                        arcs, take("u1", n))


# --- the static scene -----------------------------------------------------------------------

def _hex(rgba: tuple[float, ...]) -> str:
    r, g, b = (max(0, min(255, round(v * 255))) for v in rgba[:3])
    return f"#{r:02x}{g:02x}{b:02x}"


def _yaw(quat: tuple[float, float, float, float]) -> float:
    x, y, z, w = quat
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def scene_json(scenario: Scenario | None, run_id: str) -> dict[str, Any]:
    """The static scene the page draws under the UAVs: area, objects, stations, radio sites, the airspace's zones
    and corridors, UAV names and ranges."""
    scene: dict[str, Any] = {
        "type": "scene", "run_id": run_id,
        "states": list(STATE_NAMES), "colours": [_hex(_RGBA_BY_STATE[s]) for s in STATE_NAMES],
        "name": "", "bounds": None, "objects": [], "stations": [], "sites": [], "zones": [], "corridors": [],
        "uavs": {"ids": [], "names": [], "types": [], "sensing_m": [], "tx_m": []},
    }
    if scenario is None:
        return scene
    scene["name"] = scenario.name
    points: list[tuple[float, float]] = []
    for obj in scenario.objects:
        px, py, pz = obj.position
        hx, hy, hz = obj.half_extents
        scene["objects"].append({"name": obj.name, "shape": obj.shape, "x": px, "y": py, "hx": hx, "hy": hy,
                                 "yaw": _yaw(obj.orientation), "height_m": 2 * hz if obj.shape != "Sphere" else 2 * hx,
                                 "path": [[w[0], w[1]] for w in obj.waypoints] if obj.moving else []})
        points += [(px - hx, py - hy), (px + hx, py + hy)]
    for station in scenario.stations:
        scene["stations"].append({"name": station.name, "x": station.position[0], "y": station.position[1]})
        points.append(station.position[:2])
    for site in scenario.radio_sites:
        x, y, _ = site.radio_position
        scene["sites"].append({"id": site.id, "name": site.name, "kind": site.kind, "x": x, "y": y,
                               "range_m": site.range_m})
    for zone in scenario.airspace.zones:
        scene["zones"].append({"name": zone.name, "kind": zone.kind, "floor_m": zone.floor_m,
                               "ceiling_m": zone.ceiling_m, "polygon": [list(p) for p in zone.polygon],
                               "centre": list(zone.centre) if zone.centre is not None else None,
                               "radius_m": zone.radius_m, "from_s": zone.active_from_s, "until_s": zone.active_until_s})
        if zone.centre is not None:
            (cx, cy), r = zone.centre, zone.radius_m
            points += [(cx - r, cy - r), (cx + r, cy + r)]
        points += list(zone.polygon)
    for corridor in scenario.airspace.corridors:
        scene["corridors"].append({"name": corridor.name, "points": [list(p) for p in corridor.points],
                                   "width_m": corridor.width_m, "direction": corridor.direction})
    uavs = scene["uavs"]
    for uav in scenario.uavs:
        uavs["ids"].append(uav.id)
        uavs["names"].append(uav.name)
        uavs["types"].append(uav.type.name)
        uavs["sensing_m"].append(uav.type.sensing_range_m)
        uavs["tx_m"].append(uav.type.tx_range_m)
        points.append(uav.position[:2])
        points += [a.target[:2] for a in uav.actions if isinstance(a, Move)]
    if scenario.area is not None:
        points += [scenario.area.low[:2], scenario.area.high[:2]]
    if points:
        xy = np.asarray(points, np.float64)
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        scene["bounds"] = [float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])]
    return scene
