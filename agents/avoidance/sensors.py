"""Non-cooperative sensing as an avoidance algorithm sees it: range, field of view, noise, detection probability.

The world's own sensing events (world/sensing.py) are ground truth; this model turns the
ground truth an agent host receives (every UAV of the run in each StateFrame, and the
scenario's moving objects) into what a real on-board sensor would report. Per look:

1. candidates: every UAV of the frame and every moving object whose centre lies within the
   looking UAV's range (``scipy.spatial.KDTree`` trees of lookers and targets: one
   sparse distance query up to the longest range, then each row's own range);
2. field of view: the angle between the direction of flight and the line of sight is at most
   half the FOV (a UAV slower than ``HEADING_MIN_SPEED_MPS`` looks all around);
3. detection: each candidate is reported with probability ``p_detect``, drawn from a
   counter-based hash of (seed, looking UAV, target, look number): the same seed gives the
   same detections however the fleet is split over hosts;
4. noise: reported positions get Gaussian noise of ``noise_sigma_m`` per axis.

Parameters come per UAV from its type (``sensorRange``, ``sensorFov``, ``sensorNoise``,
``sensorDetectProbability`` in the catalogue; defaults: range = ``sensingRange``, 360°, 0 m, 1).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import KDTree

from utsim.scenario.model import PassiveObject, UavType
from utsim.scenario.moving import WaypointLoops
from utsim.spatial import FAST_TREE

HEADING_MIN_SPEED_MPS = 0.1
"""Below this speed a UAV has no direction of flight and its sensor sees all around."""
OBJECT_ID_BASE = 1 << 31
"""Sensed moving objects get ids OBJECT_ID_BASE + their index among the scenario's objects."""


@dataclass(frozen=True)
class SensorParams:
    """One sensor's parameters (per UAV: (N,) arrays in SensorModel)."""

    range_m: float
    fov_deg: float = 360.0
    noise_sigma_m: float = 0.0
    p_detect: float = 1.0

    @classmethod
    def of(cls, uav_type: UavType) -> SensorParams:
        """The sensor of a UAV type: its sensor* fields, the range defaulting to sensing_range_m."""
        return cls(range_m=uav_type.sensor_range_m or uav_type.sensing_range_m, fov_deg=uav_type.sensor_fov_deg,
                   noise_sigma_m=uav_type.sensor_noise_m, p_detect=uav_type.sensor_p_detect)


@dataclass(frozen=True)
class Sensed:
    """K detections, sorted by the looking UAV's row (a row's detections are contiguous)."""

    row: np.ndarray       # (K,) int64 row of the looking UAV (host order)
    target: np.ndarray    # (K,) int64 id of what was seen: a UAV id, or OBJECT_ID_BASE + object index
    is_uav: np.ndarray    # (K,) bool: a UAV (else a moving object)
    position: np.ndarray  # (K, 3) float64 metres, world frame, as measured (noise included)
    velocity: np.ndarray  # (K, 3) float64 m/s, world frame (ground truth: sensors track, they do not guess)
    distance_m: np.ndarray  # (K,) float64 measured centre distance

    @classmethod
    def empty(cls) -> Sensed:
        return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, bool), np.zeros((0, 3)),
                   np.zeros((0, 3)), np.zeros(0))

    @property
    def size(self) -> int:
        return int(self.row.size)

    def of_row(self, row: int) -> Sensed:
        """The detections of one looking UAV."""
        lo, hi = np.searchsorted(self.row, [row, row + 1])
        return Sensed(*(getattr(self, f)[lo:hi] for f in self.__dataclass_fields__))


class SensorModel:
    """The sensors of a host's N UAVs (rows in id order), vectorized over UAVs and targets."""

    def __init__(self, ids: np.ndarray, range_m: np.ndarray, fov_deg: np.ndarray, noise_sigma_m: np.ndarray,
                 p_detect: np.ndarray, seed: int | Sequence[int] = 0) -> None:
        self.ids = np.asarray(ids, dtype=np.int64)
        """(N,) the looking UAVs' ids, ascending."""
        self.range_m = np.asarray(range_m, dtype=np.float64)
        self.cos_half_fov = np.cos(np.radians(np.clip(np.asarray(fov_deg, dtype=np.float64), 0.0, 360.0) / 2))
        self.all_around = np.asarray(fov_deg, dtype=np.float64) >= 360.0
        self.noise_sigma_m = np.asarray(noise_sigma_m, dtype=np.float64)
        self.p_detect = np.asarray(p_detect, dtype=np.float64)
        self.seed = np.uint64(int(np.asarray(seed, dtype=np.int64).ravel()[0]) & 0xFFFFFFFFFFFFFFFF)
        self.looks = 0
        """Looks taken so far: every host looks on the same ticks, so the count keys the draws."""

    @classmethod
    def for_types(cls, ids: np.ndarray, types: Sequence[UavType], seed: int | Sequence[int] = 0) -> SensorModel:
        params = [SensorParams.of(t) for t in types]
        return cls(ids, np.array([p.range_m for p in params]), np.array([p.fov_deg for p in params]),
                   np.array([p.noise_sigma_m for p in params]), np.array([p.p_detect for p in params]), seed)

    def look(self, position: np.ndarray, velocity: np.ndarray, target_ids: np.ndarray,
             target_position: np.ndarray, target_velocity: np.ndarray, target_is_uav: np.ndarray | None = None,
             looking: np.ndarray | None = None) -> Sensed:
        """What the N sensors report now.

        position, velocity: (N, 3) the looking UAVs (metres, m/s); target_*: (M,) ids, (M, 3) positions and
        velocities of everything that can be seen (a UAV never sees itself: targets with its own id are
        skipped); target_is_uav: (M,) bool (default all True); looking: (N,) bool rows whose sensor works now
        (default all).
        """
        n, m = self.ids.size, int(np.asarray(target_ids).size)
        if n == 0 or m == 0:
            return Sensed.empty()
        target_ids = np.asarray(target_ids, dtype=np.int64)
        target_position = np.asarray(target_position, dtype=np.float64).reshape(m, 3)
        target_velocity = np.asarray(target_velocity, dtype=np.float64).reshape(m, 3)
        is_uav = np.ones(m, dtype=bool) if target_is_uav is None else np.asarray(target_is_uav, dtype=bool)
        position = np.asarray(position, dtype=np.float64)
        ranges = np.where(looking, self.range_m, 0.0) if looking is not None else self.range_m
        reach = float(ranges.max())
        if reach <= 0:
            return Sensed.empty()
        pairs = KDTree(position, **FAST_TREE).sparse_distance_matrix(
            KDTree(target_position, **FAST_TREE), reach, output_type="ndarray")
        row, target = pairs["i"].astype(np.int64), pairs["j"].astype(np.int64)
        order = np.lexsort((target, row))
        row, target = row[order], target[order]
        keep = (pairs["v"][order] <= ranges[row]) & (target_ids[target] != self.ids[row])
        offset = target_position[target] - position[row]
        distance = np.linalg.norm(offset, axis=1)
        speed = np.linalg.norm(velocity[row], axis=1)
        cos_angle = np.einsum("ij,ij->i", offset, velocity[row]) / np.maximum(distance * speed, 1e-12)
        in_view = self.all_around[row] | (speed < HEADING_MIN_SPEED_MPS) | (distance < 1e-9) | \
            (cos_angle >= self.cos_half_fov[row] - 1e-12)
        keep &= in_view
        row, target = row[keep], target[keep]
        self.looks += 1
        key = _key(self.seed, self.ids[row], target_ids[target], self.looks)
        detected = _uniform(key, 0) < self.p_detect[row]
        row, target, key = row[detected], target[detected], key[detected]
        measured = target_position[target] + _normal3(key) * self.noise_sigma_m[row, None]
        return Sensed(row=row, target=target_ids[target], is_uav=is_uav[target], position=measured,
                      velocity=target_velocity[target], distance_m=np.linalg.norm(measured - position[row], axis=1))


_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def _mix(x: np.ndarray) -> np.ndarray:
    """SplitMix64's finaliser, element-wise on uint64 (wrapping arithmetic)."""
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


def _key(seed: np.uint64, looker: np.ndarray, target: np.ndarray, look: int) -> np.ndarray:
    with np.errstate(over="ignore"):
        h = _mix(np.asarray(looker, np.int64).astype(np.uint64) + seed * _GOLDEN)
        h = _mix(h ^ (np.asarray(target, np.int64).astype(np.uint64) * _GOLDEN))
        return _mix(h ^ np.uint64(look))


def _uniform(key: np.ndarray, stream: int) -> np.ndarray:
    """(K,) uniform draws in (0, 1), one per key, independent across streams."""
    with np.errstate(over="ignore"):
        bits = _mix(key + np.uint64(stream + 1) * _GOLDEN) >> np.uint64(11)
    return (bits.astype(np.float64) + 0.5) * 2.0 ** -53


def _normal3(key: np.ndarray) -> np.ndarray:
    """(K, 3) standard normal draws (Box-Muller over four uniform streams)."""
    r1, r2 = np.sqrt(-2.0 * np.log(_uniform(key, 1))), np.sqrt(-2.0 * np.log(_uniform(key, 3)))
    a1, a2 = 2.0 * np.pi * _uniform(key, 2), 2.0 * np.pi * _uniform(key, 4)
    return np.stack([r1 * np.cos(a1), r1 * np.sin(a1), r2 * np.cos(a2)], axis=1)


class MovingObjects:
    """Where the scenario's moving objects are (the world's rule: each centre loops its waypoints at its speed)."""

    def __init__(self, objects: Sequence[PassiveObject]) -> None:
        self._loops = WaypointLoops(objects)
        self.indexes = self._loops.indexes
        self.ids = OBJECT_ID_BASE + self.indexes

    def __len__(self) -> int:
        return len(self._loops)

    def state(self, sim_time_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(K, 3) centres (metres) and (K, 3) velocities (m/s) at `sim_time_s`."""
        return self._loops.state(sim_time_s)
