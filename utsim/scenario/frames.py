"""The one conversion from the file's Unity frame (y up, left-handed) to the world frame.

World frame: x east, y north, z up, right-handed. Unity's (x, y, z) maps to world
(x, z, y): swapping two axes also turns the left-handed frame right-handed, so a
rotation R in Unity's frame is P R P in the world frame, P the swap matrix.
"""

from __future__ import annotations

import math

import numpy as np

from utsim.scenario.values import Quat, Vec

_SWAP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])


def unity_to_world(v: Vec) -> Vec:
    return (float(v[0]), float(v[2]), float(v[1]))


def unity_scale_to_world(v: Vec) -> Vec:
    return (abs(float(v[0])), abs(float(v[2])), abs(float(v[1])))


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def unity_euler_to_matrix(euler_deg: Vec) -> np.ndarray:
    """World-frame rotation matrix of Unity Euler angles (degrees; applied z, then x, then y)."""
    x, y, z = (math.radians(a) for a in euler_deg)
    unity = _ry(y) @ _rx(x) @ _rz(z)
    return _SWAP @ unity @ _SWAP


def matrix_to_quat(m: np.ndarray) -> Quat:
    """Rotation matrix to quaternion (x, y, z, w)."""
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = math.sqrt(trace + 1.0) * 2
        w, x, y, z = 0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        w, x, y, z = (m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        w, x, y, z = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        w, x, y, z = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s
    return (float(x), float(y), float(z), float(w))
