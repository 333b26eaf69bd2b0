"""The visual layer of a recording: Foxglove's well-known protobuf schemas derived from StateFrames.

A recording opened in Foxglove shows the UAVs flying over the buildings with no
configuration, because the recorder adds, down-sampled to :data:`VISUAL_PERIOD_NS` of
sim time (5 Hz):

======================================  ====================  =============================================
topic                                   schema                what
======================================  ====================  =============================================
/foxglove/scene/static                  foxglove.SceneUpdate  passive objects (boxes), stations; every 1 s
/foxglove/scene/uavs                    foxglove.SceneUpdate  N <= 200: a sphere, a label and a trajectory
                                                              line per UAV, coloured by state
/foxglove/uavs/points                   foxglove.PointCloud   N > 200: every UAV as one coloured point
/foxglove/uavs/<name>/fix               foxglove.LocationFix  N <= 200: each UAV on the Map panel, 1 Hz
/foxglove/uavs/geojson                  foxglove.GeoJSON      N > 200: every UAV on the Map panel, 1 Hz
/foxglove/map/objects                   foxglove.GeoJSON      the passive objects' footprints; every 1 s
======================================  ====================  =============================================

Colours: flying blue, landed grey, collided red, lost orange, emergency yellow.
Geographic positions are the world frame (x east, y north, z up) as a local tangent
plane at the scenario's origin (:class:`utsim.scenario.GeoOrigin`, WGS-84), converted
by :mod:`utsim.geo`.

Everything per UAV is numpy; only the N <= 200 path builds one protobuf entity per UAV.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.GeoJSON_pb2 import GeoJSON
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf.message import Message

from utsim.geo import enu_to_geodetic
from utsim.messages import AIRBORNE, AWAITING, COLLIDED, EMERGENCY, LOST, StateFrame
from utsim.scenario import GeoOrigin, Scenario
from utsim.schemas import descriptor_set_of

VISUAL_PERIOD_NS = 200_000_000
"""Sim time between two visual updates (5 Hz)."""
STATIC_PERIOD_NS = 1_000_000_000
"""Sim time between two repeats of the static scene (so a seek in Foxglove shows it soon)."""
GEOJSON_PERIOD_NS = 1_000_000_000
MAX_PER_UAV = 200
"""Per-UAV entities, trajectories and LocationFix topics only up to this many UAVs."""
TRAIL_POINTS = 120
"""Trajectory points kept per UAV: the last two minutes, one point per second of sim time."""
TRAIL_PERIOD_NS = 1_000_000_000
MAX_TRAILS = 50
"""Trajectory lines only up to this many UAVs (each update carries every trail whole)."""
FRAME_ID = "world"
UAV_DIAMETER_M = 1.5

SCENE_STATIC = "/foxglove/scene/static"
SCENE_UAVS = "/foxglove/scene/uavs"
UAV_POINTS = "/foxglove/uavs/points"
UAV_GEOJSON = "/foxglove/uavs/geojson"
MAP_OBJECTS = "/foxglove/map/objects"


def fix_topic(uav_name: str) -> str:
    safe = "".join(c if c.isalnum() or c in "_-." else "_" for c in uav_name)
    return f"/foxglove/uavs/{safe}/fix"


# state -> RGBA 0..1
FLYING = (0.12, 0.47, 0.95, 1.0)
LANDED = (0.55, 0.55, 0.55, 1.0)
COLLIDED_RGBA = (0.90, 0.10, 0.10, 1.0)
LOST_RGBA = (1.0, 0.55, 0.0, 1.0)
EMERGENCY_RGBA = (1.0, 0.85, 0.0, 1.0)
AWAITING_RGBA = (0.58, 0.35, 0.85, 1.0)
BUILDING = (0.62, 0.60, 0.56, 0.85)
STATION = (0.15, 0.70, 0.30, 0.9)
ZONE_RGBA = {"no-fly": (0.86, 0.16, 0.16, 0.9), "restricted": (0.9, 0.5, 0.08, 0.9), "keep-in": (0.16, 0.6, 0.24, 0.9)}
"""The airspace's zones in the scene, by kind (as the report and the view colour them)."""
CIRCLE_SIDES = 48
"""A circular zone's outline is a polygon of this many sides."""
STATE_NAMES = ("landed", "flying", "collided", "lost", "emergency", "awaiting")
"""awaiting: on the ground, waiting for the U-space service to authorise its flight."""
_PALETTE = np.array([LANDED, FLYING, COLLIDED_RGBA, LOST_RGBA, EMERGENCY_RGBA, AWAITING_RGBA], np.float32)


def states(status: np.ndarray) -> np.ndarray:
    """(N,) index into STATE_NAMES of each UAV's status bits (collided wins over lost over emergency over
    awaiting)."""
    status = np.asarray(status, np.uint32)
    out = ((status & AIRBORNE) != 0).astype(np.int64)
    out[(status & AWAITING) != 0] = 5
    out[(status & EMERGENCY) != 0] = 4
    out[(status & LOST) != 0] = 3
    out[(status & COLLIDED) != 0] = 2
    return out


def colours(status: np.ndarray) -> np.ndarray:
    """(N, 4) RGBA 0..1 of each UAV's state."""
    return _PALETTE[states(status)]


# --- geodetic coordinates ------------------------------------------------------------------

def to_geodetic(origin: GeoOrigin, position: np.ndarray) -> np.ndarray:
    """(N, 3) latitude deg, longitude deg, altitude m (MSL) of (N, 3) world-frame metres (x east, y north, z up)."""
    lat, lon, alt = enu_to_geodetic(origin, np.asarray(position, np.float64).reshape(-1, 3))
    return np.column_stack([lat, lon, alt]).reshape(-1, 3)


# --- output ------------------------------------------------------------------------------

@dataclass(frozen=True)
class VisualMessage:
    """One message of the visual layer, ready for McapRecording.write."""

    topic: str
    type_name: str
    schema_data: bytes
    data: bytes


_SCHEMAS: dict[str, bytes] = {}


def _message(topic: str, msg: Message) -> VisualMessage:
    name = msg.DESCRIPTOR.full_name
    schema = _SCHEMAS.get(name)
    if schema is None:
        schema = _SCHEMAS[name] = descriptor_set_of(type(msg))
    return VisualMessage(topic, name, schema, msg.SerializeToString())


def _rgba(values: tuple[float, ...] | np.ndarray) -> Color:
    r, g, b, a = (float(v) for v in values)
    return Color(r=r, g=g, b=b, a=a)


_STATE_COLOURS = tuple(_rgba(c) for c in _PALETTE)
"""The Color of each state (index into STATE_NAMES), copied into each UAV's primitives."""
_TRAIL_COLOURS = tuple(_rgba((*c[:3], 0.6)) for c in _PALETTE)


def _stamp(msg: Message, sim_ns: int) -> None:
    msg.timestamp.seconds, msg.timestamp.nanos = divmod(int(sim_ns), 1_000_000_000)


def yaw_corners(obj_position: tuple[float, float, float], half: tuple[float, float, float],
                 quat: tuple[float, float, float, float]) -> np.ndarray:
    """(5, 2) closed footprint (x, y) of a box rotated by `quat` (x, y, z, w) about z."""
    x, y, z, w = quat
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    c, s = math.cos(yaw), math.sin(yaw)
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]], np.float64) * half[:2]
    rot = np.array([[c, -s], [s, c]])
    return corners @ rot.T + np.asarray(obj_position[:2])


class VisualLayer:
    """Derives the visual topics from the StateFrames a recorder writes; holds the trajectories."""

    def __init__(self, scenario: Scenario | None, period_ns: int = VISUAL_PERIOD_NS,
                 max_per_uav: int = MAX_PER_UAV) -> None:
        self._scenario = scenario
        self._period_ns = period_ns
        self._max_per_uav = max_per_uav
        self._origin = scenario.origin if scenario else GeoOrigin()
        self._names = {u.id: u.name for u in scenario.uavs} if scenario else {}
        self._fix_topics: dict[int, str] = {}
        self._next_ns: int | None = None
        self._next_static_ns: int | None = None
        self._next_geojson_ns: int | None = None
        self._trail: np.ndarray = np.zeros((0, 0, 3), np.float32)   # (N, TRAIL_POINTS, 3) ring
        self._trail_ids: np.ndarray = np.zeros(0, np.uint32)
        self._trail_len = 0
        self._trail_ns = 0
        self.frames_used = 0

    def due(self, sim_ns: int) -> bool:
        """Whether a frame at `sim_ns` makes a visual update (cheap: call before decoding)."""
        return self._next_ns is None or sim_ns >= self._next_ns

    def skip(self, sim_ns: int) -> None:
        """Give up the update due at `sim_ns` (the recorder is behind)."""
        self._next_ns = sim_ns + self._period_ns

    def on_frame(self, sim_ns: int, frame: StateFrame) -> list[VisualMessage]:
        """The visual messages of one frame (empty unless :meth:`due`)."""
        if not self.due(sim_ns):
            return []
        self._next_ns = sim_ns + self._period_ns
        self.frames_used += 1
        out: list[VisualMessage] = []
        if self._next_static_ns is None or sim_ns >= self._next_static_ns:
            self._next_static_ns = sim_ns + STATIC_PERIOD_NS
            out += self.static(sim_ns)
        n = int(frame.ids.size)
        if n <= self._max_per_uav:
            self._remember(frame)
            out.append(_message(SCENE_UAVS, self.uav_scene(sim_ns, frame)))
        else:
            out.append(_message(UAV_POINTS, self.points(sim_ns, frame)))
        if self._next_geojson_ns is None or sim_ns >= self._next_geojson_ns:  # the Map panel, 1 Hz
            # one MCAP message per UAV at every update cost the recorder 4 ms a 0.1 s tick at 100 UAVs
            self._next_geojson_ns = sim_ns + GEOJSON_PERIOD_NS
            if n <= self._max_per_uav:
                out += self.fixes(sim_ns, frame)
            else:
                out.append(_message(UAV_GEOJSON, self.uav_geojson(frame)))
        return out

    def name(self, uav_id: int) -> str:
        return self._names.get(int(uav_id), f"uav{int(uav_id)}")

    # --- static scene -------------------------------------------------------------------

    def static(self, sim_ns: int) -> list[VisualMessage]:
        if self._scenario is None:
            return []
        update = SceneUpdate()
        for obj in self._scenario.objects:
            entity = update.entities.add(frame_id=FRAME_ID, id=f"object/{obj.name}", frame_locked=True)
            _stamp(entity, sim_ns)
            cube = entity.cubes.add()
            px, py, pz = obj.position
            cube.pose.position.x, cube.pose.position.y, cube.pose.position.z = px, py, pz
            qx, qy, qz, qw = obj.orientation
            cube.pose.orientation.x, cube.pose.orientation.y = qx, qy
            cube.pose.orientation.z, cube.pose.orientation.w = qz, qw
            hx, hy, hz = obj.half_extents
            cube.size.x, cube.size.y, cube.size.z = 2 * hx, 2 * hy, 2 * hz
            cube.color.CopyFrom(_rgba(BUILDING))
            self._label(entity, obj.name, (px, py, pz + hz + 2.0), _rgba((0.1, 0.1, 0.1, 1.0)))
        for station in self._scenario.stations:
            entity = update.entities.add(frame_id=FRAME_ID, id=f"station/{station.name}", frame_locked=True)
            _stamp(entity, sim_ns)
            cyl = entity.cylinders.add(bottom_scale=1.0, top_scale=1.0)
            sx, sy, sz = station.position
            cyl.pose.position.x, cyl.pose.position.y, cyl.pose.position.z = sx, sy, sz + 0.1
            cyl.pose.orientation.w = 1.0
            cyl.size.x = cyl.size.y = 4.0
            cyl.size.z = 0.2
            cyl.color.CopyFrom(_rgba(STATION))
            self._label(entity, station.name, (sx, sy, sz + 2.0), _rgba(STATION))
        self._airspace(update, sim_ns)
        out = [_message(SCENE_STATIC, update)] if update.entities else []
        if self._scenario.objects:
            out.append(_message(MAP_OBJECTS, self.objects_geojson()))
        return out

    def _airspace(self, update: SceneUpdate, sim_ns: int) -> None:
        """Each zone as the outline of its prism (floor, ceiling and the edges between, coloured by kind), each
        corridor as its centre line halfway up its band."""
        assert self._scenario is not None
        for zone in self._scenario.airspace.zones:
            entity = update.entities.add(frame_id=FRAME_ID, id=f"zone/{zone.name}", frame_locked=True)
            _stamp(entity, sim_ns)
            colour = _rgba(ZONE_RGBA.get(zone.kind, (0.5, 0.5, 0.5, 0.9)))
            ring = (list(zone.polygon) if zone.centre is None else
                    [(zone.centre[0] + zone.radius_m * math.cos(a), zone.centre[1] + zone.radius_m * math.sin(a))
                     for a in np.linspace(0.0, 2.0 * math.pi, CIRCLE_SIDES, endpoint=False).tolist()])
            for z in (zone.floor_m, zone.ceiling_m):
                loop = entity.lines.add(type=LinePrimitive.LINE_LOOP, thickness=2.0, scale_invariant=True)
                loop.pose.orientation.w = 1.0
                for x, y in ring:
                    loop.points.add(x=x, y=y, z=z)
                loop.color.CopyFrom(colour)
            edges = entity.lines.add(type=LinePrimitive.LINE_LIST, thickness=1.0, scale_invariant=True)
            edges.pose.orientation.w = 1.0
            for x, y in ring[:: max(1, len(ring) // 8)]:
                edges.points.add(x=x, y=y, z=zone.floor_m)
                edges.points.add(x=x, y=y, z=zone.ceiling_m)
            edges.color.CopyFrom(colour)
            x, y = ring[0]
            self._label(entity, f"{zone.name} ({zone.kind})", (x, y, zone.ceiling_m + 2.0), colour)
        for corridor in self._scenario.airspace.corridors:
            entity = update.entities.add(frame_id=FRAME_ID, id=f"corridor/{corridor.name}", frame_locked=True)
            _stamp(entity, sim_ns)
            line = entity.lines.add(type=LinePrimitive.LINE_STRIP, thickness=corridor.width_m, scale_invariant=False)
            line.pose.orientation.w = 1.0
            middle = 0.5 * (corridor.floor_m + corridor.ceiling_m)
            for x, y in corridor.points:
                line.points.add(x=x, y=y, z=middle)
            line.color.CopyFrom(_rgba((0.45, 0.45, 0.45, 0.35)))

    def objects_geojson(self) -> GeoJSON:
        assert self._scenario is not None
        features = []
        for obj in self._scenario.objects:
            ring = yaw_corners(obj.position, obj.half_extents, obj.orientation)
            geo = to_geodetic(self._origin, np.column_stack([ring, np.zeros(len(ring))]))
            features.append({"type": "Feature", "properties": {"name": obj.name, "height_m": 2 * obj.half_extents[2]},
                             "geometry": {"type": "Polygon",
                                          "coordinates": [[[round(lon, 8), round(lat, 8)] for lat, lon, _ in geo]]}})
        return GeoJSON(geojson=json.dumps({"type": "FeatureCollection", "features": features}))

    @staticmethod
    def _label(entity: SceneEntity, text: str, at: tuple[float, float, float], colour: Color) -> None:
        label = entity.texts.add(billboard=True, font_size=14.0, scale_invariant=True, text=text)
        label.pose.position.x, label.pose.position.y, label.pose.position.z = at
        label.pose.orientation.w = 1.0
        label.color.CopyFrom(colour)

    # --- UAVs, N <= max_per_uav ------------------------------------------------------------

    def _remember(self, frame: StateFrame) -> None:
        ids = frame.ids
        if not np.array_equal(ids, self._trail_ids):
            self._trail = np.zeros((ids.size, TRAIL_POINTS, 3), np.float32)
            self._trail_ids = ids.copy()
            self._trail_len = 0
            self._trail_ns = 0
        if self._trail_len and frame.sim_time_ns < self._trail_ns + TRAIL_PERIOD_NS:
            return
        self._trail_ns = frame.sim_time_ns
        if self._trail_len == TRAIL_POINTS:
            self._trail[:, :-1] = self._trail[:, 1:]
            self._trail_len -= 1
        self._trail[:, self._trail_len] = frame.position
        self._trail_len += 1

    def uav_scene(self, sim_ns: int, frame: StateFrame) -> SceneUpdate:
        update = SceneUpdate()
        for row, (uav_id, state, (x, y, z)) in enumerate(zip(frame.ids.tolist(), states(frame.status).tolist(),
                                                             frame.position.tolist())):
            name = self.name(uav_id)
            entity = update.entities.add(frame_id=FRAME_ID, id=f"uav/{name}", frame_locked=True)
            _stamp(entity, sim_ns)
            entity.metadata.add(key="state", value=STATE_NAMES[state])
            colour = _STATE_COLOURS[state]
            sphere = entity.spheres.add()
            sphere.pose.position.x, sphere.pose.position.y, sphere.pose.position.z = x, y, z
            sphere.pose.orientation.w = 1.0
            sphere.size.x = sphere.size.y = sphere.size.z = UAV_DIAMETER_M
            sphere.color.CopyFrom(colour)
            self._label(entity, name, (x, y, z + 2.0), colour)
            if self._trail_len >= 2 and frame.ids.size <= MAX_TRAILS:
                line = entity.lines.add(type=LinePrimitive.LINE_STRIP, thickness=2.0, scale_invariant=True)
                line.pose.orientation.w = 1.0
                trail = self._trail[row, :self._trail_len]
                for px, py, pz in trail.tolist():
                    line.points.add(x=px, y=py, z=pz)
                line.color.CopyFrom(_TRAIL_COLOURS[state])
        return update

    def fixes(self, sim_ns: int, frame: StateFrame) -> list[VisualMessage]:
        out = []
        for uav_id, state, (lat, lon, alt) in zip(frame.ids.tolist(), states(frame.status).tolist(),
                                                  to_geodetic(self._origin, frame.position).tolist()):
            fix = LocationFix(frame_id=FRAME_ID, latitude=lat, longitude=lon, altitude=alt,
                              position_covariance_type=LocationFix.PositionCovarianceType.UNKNOWN)
            _stamp(fix, sim_ns)
            fix.color.CopyFrom(_STATE_COLOURS[state])
            out.append(_message(self._fix_topic(uav_id), fix))
        return out

    def _fix_topic(self, uav_id: int) -> str:
        topic = self._fix_topics.get(uav_id)
        if topic is None:
            topic = self._fix_topics[uav_id] = fix_topic(self.name(uav_id))
        return topic

    # --- UAVs, N > max_per_uav: vectorized ------------------------------------------------

    @staticmethod
    def points(sim_ns: int, frame: StateFrame) -> PointCloud:
        """Every UAV as one point of x, y, z float32 and red, green, blue, alpha uint8: built from numpy."""
        n = int(frame.ids.size)
        packed = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgba", "u1", 4)])
        pos = np.asarray(frame.position, np.float32).reshape(n, 3)
        packed["x"], packed["y"], packed["z"] = pos[:, 0], pos[:, 1], pos[:, 2]
        packed["rgba"] = (colours(frame.status) * 255).astype(np.uint8)
        cloud = PointCloud(frame_id=FRAME_ID, point_stride=16, data=packed.tobytes())
        _stamp(cloud, sim_ns)
        cloud.pose.orientation.w = 1.0
        f32, u8 = PackedElementField.NumericType.FLOAT32, PackedElementField.NumericType.UINT8
        for offset, name, kind in ((0, "x", f32), (4, "y", f32), (8, "z", f32), (12, "red", u8), (13, "green", u8),
                                   (14, "blue", u8), (15, "alpha", u8)):
            cloud.fields.add(name=name, offset=offset, type=kind)
        return cloud

    def uav_geojson(self, frame: StateFrame) -> GeoJSON:
        """One MultiPoint feature per UAV state; coordinates formatted in one call, not per-UAV Python objects."""
        geo = to_geodetic(self._origin, frame.position)
        kind = states(frame.status)
        features = []
        for index, state in enumerate(STATE_NAMES):
            rows = np.flatnonzero(kind == index)
            if not rows.size:
                continue
            coords = _lon_lat_pairs(geo[rows, 1], geo[rows, 0])
            r, g, b, _ = (int(v * 255) for v in _PALETTE[index])
            features.append(f'{{"type":"Feature","properties":{{"state":"{state}","count":{rows.size},'
                            f'"style":{{"color":"#{r:02x}{g:02x}{b:02x}"}}}},'
                            f'"geometry":{{"type":"MultiPoint","coordinates":[{coords}]}}}}')
        return GeoJSON(geojson='{"type":"FeatureCollection","features":[' + ",".join(features) + "]}")


def _lon_lat_pairs(lon_deg: np.ndarray, lat_deg: np.ndarray) -> str:
    """'[lon,lat],[lon,lat],...' to 7 decimals (about 1 cm) of (K,) degrees.

    One %-format of all 2K numbers, the same text as formatting each: at 1,500 UAVs 0.6 ms,
    where numpy's per-element np.char.mod and np.char.add took 2.6 ms (an update every
    second of sim time).
    """
    pairs = np.column_stack([lon_deg, lat_deg]).ravel().tolist()
    return ",".join(["[%.7f,%.7f]"] * lon_deg.size) % tuple(pairs)
