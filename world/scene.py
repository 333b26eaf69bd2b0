"""The pybullet scene: a ground plane and the scenario's passive objects.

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
        for index, obj in enumerate(objects):
            half = [h + inflate_m for h in obj.half_extents]
            shape = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half, physicsClientId=self._client)
            body = pybullet.createMultiBody(baseMass=0, baseCollisionShapeIndex=shape, basePosition=obj.position,
                                            baseOrientation=obj.orientation, physicsClientId=self._client)
            self._body_to_object[body] = index
        plane = pybullet.createCollisionShape(pybullet.GEOM_PLANE, physicsClientId=self._client)
        self.ground_body = pybullet.createMultiBody(baseMass=0, baseCollisionShapeIndex=plane,
                                                    physicsClientId=self._client)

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
        for lo in range(0, start.shape[0], _BATCH):
            results = pybullet.rayTestBatch(start[lo:lo + _BATCH].tolist(), end[lo:lo + _BATCH].tolist(),
                                            physicsClientId=self._client)
            for offset, result in enumerate(results):
                index = self._body_to_object.get(result[0])
                if index is not None:
                    hits[lo + offset] = index
        return hits

    def inside(self, points: np.ndarray, inflate_m: float) -> np.ndarray:
        """(K,) index of an object containing each point (within `inflate_m`), -1 for none."""
        found = np.full(points.shape[0], -1, dtype=np.int64)
        for index, obj in enumerate(self.objects):
            rot = _quat_matrix(obj.orientation)
            local = (points - np.asarray(obj.position)) @ rot
            half = np.asarray(obj.half_extents) + inflate_m
            found[(found < 0) & (np.abs(local) <= half).all(axis=1)] = index
        return found


def _connect_quietly() -> int:
    with _quiet_output():
        return int(pybullet.connect(pybullet.DIRECT))


def _quat_matrix(q: tuple[float, float, float, float]) -> np.ndarray:
    return np.array(pybullet.getMatrixFromQuaternion(q)).reshape(3, 3)
