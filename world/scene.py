"""The pybullet scene: a ground plane and the scenario's passive objects.

Boxes, upright cylinders and spheres, as Unity's primitives; moving objects (birds)
are bodies the world moves along their waypoint loops every tick (`move_to`).

pybullet runs headless (DIRECT). Collision queries are batched: one
``rayTestBatch`` per tick tests every moving UAV's swept segment against every
object, so fast UAVs cannot tunnel through a wall between two ticks. Each box is
inflated by the largest UAV radius, so a segment that passes closer than a UAV's
radius to a face counts as a hit (corners are slightly generous).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
from collections.abc import Iterator

import numpy as np

from utsim.scenario import PassiveObject


@contextlib.contextmanager
def _quiet_output() -> Iterator[None]:
    """pybullet prints its build banner to the C-level stderr/stdout; keep service output clean."""
    saved = [os.dup(1), os.dup(2)]
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            os.dup2(devnull.fileno(), 2)
            yield
            ctypes.CDLL(None).fflush(None)
    finally:
        for fd, copy in zip((1, 2), saved):
            os.dup2(copy, fd)
            os.close(copy)


with _quiet_output():
    import pybullet

_BATCH = 16384


class Scene:
    """Owns one pybullet DIRECT client; call close() when done."""

    def __init__(self, objects: tuple[PassiveObject, ...], inflate_m: float) -> None:
        self._client = _connect_quietly()
        self.objects = objects
        self._body_to_object: dict[int, int] = {}
        self._bodies: list[int] = []
        self.positions = np.array([o.position for o in objects], dtype=np.float64).reshape(len(objects), 3)
        """(M, 3) metres: where each object's centre is now."""
        for index, obj in enumerate(objects):
            shape = self._shape(obj, inflate_m)
            body = pybullet.createMultiBody(baseMass=0, baseCollisionShapeIndex=shape, basePosition=obj.position,
                                            baseOrientation=obj.orientation, physicsClientId=self._client)
            self._body_to_object[body] = index
            self._bodies.append(body)
        self._object_of_body = np.full(max(self._bodies, default=-1) + 2, -1, dtype=np.int64)
        """Object index of each pybullet body id (the ground and other bodies: -1)."""
        for body, index in self._body_to_object.items():
            self._object_of_body[body] = index
        self._rotations = [_quat_matrix(o.orientation) for o in objects]
        """Each object's rotation (3, 3): objects move but never turn, so it is worked out once."""
        self._boxes = np.zeros((len(objects), 2, 3))
        """(M, 2, 3) world-axis bounding box (low, high) of each inflated object, for culling rays."""
        for index in range(len(objects)):
            self._refresh_box(index)
        plane = pybullet.createCollisionShape(pybullet.GEOM_PLANE, physicsClientId=self._client)
        self.ground_body = pybullet.createMultiBody(baseMass=0, baseCollisionShapeIndex=plane,
                                                    physicsClientId=self._client)

    def _shape(self, obj: PassiveObject, inflate_m: float) -> int:
        hx, hy, hz = obj.half_extents
        if obj.shape == "Cylinder":
            return int(pybullet.createCollisionShape(pybullet.GEOM_CYLINDER, radius=max(hx, hy) + inflate_m,
                                                     height=2 * (hz + inflate_m), physicsClientId=self._client))
        if obj.shape == "Sphere":
            return int(pybullet.createCollisionShape(pybullet.GEOM_SPHERE, radius=max(hx, hy, hz) + inflate_m,
                                                     physicsClientId=self._client))
        return int(pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[hx + inflate_m, hy + inflate_m,
                                                                                 hz + inflate_m],
                                                 physicsClientId=self._client))

    def _refresh_box(self, index: int) -> None:
        low, high = pybullet.getAABB(self._bodies[index], physicsClientId=self._client)
        self._boxes[index] = (low, high)

    def move_to(self, indexes: np.ndarray, positions: np.ndarray) -> None:
        """Put moving objects `indexes` at `positions` ((K, 3) metres); a few pybullet calls per moved object."""
        for index, position in zip(indexes.tolist(), positions):
            self.positions[index] = position
            pybullet.resetBasePositionAndOrientation(self._bodies[index], position.tolist(),
                                                     self.objects[index].orientation, physicsClientId=self._client)
            self._refresh_box(index)

    def __enter__(self) -> Scene:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        if self._client >= 0:
            pybullet.disconnect(physicsClientId=self._client)
            self._client = -1

    def swept_hits(self, start: np.ndarray, end: np.ndarray) -> np.ndarray:
        """(K,) index of the first object each segment start[i] -> end[i] hits, -1 for none.

        start, end: (K, 3) metres. The ground is not reported (the dynamics handles it).
        """
        hits = np.full(start.shape[0], -1, dtype=np.int64)
        if not self.objects or start.shape[0] == 0:
            return hits
        # only segments whose bounding box meets some object's are ray-tested (vectorized cull, (K, M))
        seg_low, seg_high = np.minimum(start, end), np.maximum(start, end)
        near = ((seg_low[:, None, :] <= self._boxes[None, :, 1, :])
                & (seg_high[:, None, :] >= self._boxes[None, :, 0, :])).all(axis=2).any(axis=1)
        rows = np.flatnonzero(near)
        for lo in range(0, rows.size, _BATCH):
            part = rows[lo:lo + _BATCH]
            results = pybullet.rayTestBatch(start[part].tolist(), end[part].tolist(), physicsClientId=self._client)
            bodies = np.fromiter((r[0] for r in results), np.int64, len(results))
            hits[part] = np.where(bodies >= 0, self._object_of_body[np.clip(bodies, 0, None)], -1)
        return hits

    def inside(self, points: np.ndarray, inflate_m: float) -> np.ndarray:
        """(K,) index of an object containing each point (within `inflate_m`), -1 for none."""
        found = np.full(points.shape[0], -1, dtype=np.int64)
        for index, obj in enumerate(self.objects):
            local = (points - self.positions[index]) @ self._rotations[index]
            hx, hy, hz = obj.half_extents
            if obj.shape == "Sphere":
                inside = np.linalg.norm(local, axis=1) <= max(hx, hy, hz) + inflate_m
            elif obj.shape == "Cylinder":
                inside = ((np.hypot(local[:, 0], local[:, 1]) <= max(hx, hy) + inflate_m)
                          & (np.abs(local[:, 2]) <= hz + inflate_m))
            else:
                inside = (np.abs(local) <= np.array([hx, hy, hz]) + inflate_m).all(axis=1)
            found[(found < 0) & inside] = index
        return found

    def surface_distance(self, points: np.ndarray) -> np.ndarray:
        """(K, M) metres from each point to the surface of each object (0 inside), for sensing."""
        out = np.zeros((points.shape[0], len(self.objects)))
        for index, obj in enumerate(self.objects):
            local = (points - self.positions[index]) @ self._rotations[index]
            hx, hy, hz = obj.half_extents
            if obj.shape == "Sphere":
                out[:, index] = np.maximum(np.linalg.norm(local, axis=1) - max(hx, hy, hz), 0.0)
            elif obj.shape == "Cylinder":
                radial = np.maximum(np.hypot(local[:, 0], local[:, 1]) - max(hx, hy), 0.0)
                vertical = np.maximum(np.abs(local[:, 2]) - hz, 0.0)
                out[:, index] = np.hypot(radial, vertical)
            else:
                out[:, index] = np.linalg.norm(np.maximum(np.abs(local) - np.array([hx, hy, hz]), 0.0), axis=1)
        return out


def _connect_quietly() -> int:
    with _quiet_output():
        return int(pybullet.connect(pybullet.DIRECT))


def _quat_matrix(q: tuple[float, float, float, float]) -> np.ndarray:
    return np.array(pybullet.getMatrixFromQuaternion(q)).reshape(3, 3)
