"""Rotations and rigid transforms with unit quaternions in (x, y, z, w) order.

The order is PyBullet's. A pose (position p, quaternion q) maps a point v to
p + R(q) @ v.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

_UNIT_NORM_TOLERANCE = 1e-6


def normalized_quaternion(quaternion: Sequence[float] | np.ndarray) -> np.ndarray:
    """The quaternion as a float array of norm 1 (raises ValueError for a zero or non-4 input)."""
    q = np.asarray(quaternion, dtype=float)
    if q.shape != (4,):
        raise ValueError(f"a quaternion needs 4 numbers (x, y, z, w), got shape {q.shape}")
    norm = float(np.linalg.norm(q))
    if not math.isfinite(norm) or norm < _UNIT_NORM_TOLERANCE:
        raise ValueError(f"quaternion {q.tolist()} has no direction (norm {norm}); pass a unit quaternion")
    return q / norm


def rotation_angle_between(q1: Sequence[float], q2: Sequence[float]) -> float:
    """Angle in [0, pi] of the rotation q1^-1 q2 (q and -q are the same rotation)."""
    dot = abs(float(np.dot(normalized_quaternion(q1), normalized_quaternion(q2))))
    return 2.0 * math.acos(min(1.0, dot))


def quaternion_to_matrix(quaternion: Sequence[float]) -> np.ndarray:
    """3x3 rotation matrix of a quaternion (normalised first)."""
    x, y, z, w = normalized_quaternion(quaternion)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quaternion(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) with w >= 0 of a 3x3 rotation matrix."""
    m = np.asarray(rotation, dtype=float)
    if m.shape != (3, 3):
        raise ValueError(f"a rotation matrix must be 3x3, got shape {m.shape}")
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    # Shepperd's method: divide by the largest of the four candidate terms.
    if trace > max(m[0, 0], m[1, 1], m[2, 2]):
        s = 2.0 * math.sqrt(1.0 + trace)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    elif m[0, 0] >= m[1, 1] and m[0, 0] >= m[2, 2]:
        s = 2.0 * math.sqrt(max(0.0, 1.0 + m[0, 0] - m[1, 1] - m[2, 2]))
        q = [0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] >= m[2, 2]:
        s = 2.0 * math.sqrt(max(0.0, 1.0 + m[1, 1] - m[0, 0] - m[2, 2]))
        q = [(m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(max(0.0, 1.0 + m[2, 2] - m[0, 0] - m[1, 1]))
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s]
    unit = normalized_quaternion(q)
    if unit[3] < 0:
        unit = -unit
    return tuple(float(v) for v in unit)


def transform_points(
    points: np.ndarray, position: Sequence[float], quaternion: Sequence[float]
) -> np.ndarray:
    """Points (N, 3) or a single point (3,) mapped by the pose: p + R @ v."""
    pts = np.asarray(points, dtype=float)
    if pts.shape[-1] != 3:
        raise ValueError(f"points must have 3 coordinates in the last axis, got shape {pts.shape}")
    return pts @ quaternion_to_matrix(quaternion).T + np.asarray(position, dtype=float)
