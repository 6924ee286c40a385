"""The discrete set of placement orientations searched by the placement policies.

Euler convention: R = Rz(yaw) @ Ry(pitch) @ Rx(roll), angles in radians, about
the fixed box-frame axes (roll about x first, then pitch about y, then yaw
about z). A rotation is applied to the canonical object (see
packing_sim.object_model) and gives its orientation in the box frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from packing_planner.settings import OrientationConfig

_SAME_ROTATION_TOLERANCE = 1e-6  # max abs difference of matrix entries
_SNAP_TOLERANCE = 1e-12  # entries this close to 0 or +-1 become exact


@dataclass(frozen=True, eq=False)
class Orientation:
    """One placement orientation (compare by index within one orientation_set)."""

    index: int  # position in the list returned by orientation_set
    rotation: np.ndarray  # 3x3, applied to the canonical object (box frame)
    quaternion: tuple[float, float, float, float]  # (x, y, z, w), same rotation, w >= 0
    euler: tuple[float, float, float]  # (roll, pitch, yaw), R = Rz(yaw) Ry(pitch) Rx(roll)


def euler_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) @ Ry(pitch) @ Rx(roll); entries within 1e-12 of 0 or +-1 are made exact."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    rot_x = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    rot_y = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rot_z = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    rotation = rot_z @ rot_y @ rot_x
    rotation[np.abs(rotation) < _SNAP_TOLERANCE] = 0.0
    near_unit = np.abs(np.abs(rotation) - 1.0) < _SNAP_TOLERANCE
    rotation[near_unit] = np.sign(rotation[near_unit])
    return rotation


def matrix_to_quaternion(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation matrix, signed so that w >= 0 (if w = 0: first nonzero > 0)."""
    quaternion = Rotation.from_matrix(np.array(rotation)).as_quat()  # a copy: scipy < 1.12 rejects read-only input
    quaternion[np.abs(quaternion) < _SNAP_TOLERANCE] = 0.0
    leading = quaternion[3] if quaternion[3] != 0.0 else quaternion[np.flatnonzero(quaternion)[0]]
    if leading < 0:
        quaternion = -quaternion
    return tuple(float(value) for value in quaternion)


def _angles(interval: float) -> list[float]:
    steps = int(round(2 * math.pi / interval))
    return [step * interval for step in range(steps)]


def orientation_set(config: OrientationConfig) -> list[Orientation]:
    """Distinct rotations of the roll/pitch/yaw grid over [0, 2pi), identity first.

    Roll and pitch step by config.roll_pitch_interval, yaw by config.yaw_interval;
    the grid is enumerated roll-major (then pitch, then yaw) and a rotation whose
    matrix equals an earlier one within 1e-6 is dropped, so pi/2 everywhere
    gives the 24 rotations of the cube.
    """
    grid = [
        (roll, pitch, yaw)
        for roll in _angles(config.roll_pitch_interval)
        for pitch in _angles(config.roll_pitch_interval)
        for yaw in _angles(config.yaw_interval)
    ]
    kept_rotations = np.empty((len(grid), 3, 3))
    orientations: list[Orientation] = []
    for roll, pitch, yaw in grid:
        rotation = euler_to_matrix(roll, pitch, yaw)
        differences = np.abs(kept_rotations[: len(orientations)] - rotation)
        if np.any(differences.max(axis=(1, 2)) <= _SAME_ROTATION_TOLERANCE):
            continue
        kept_rotations[len(orientations)] = rotation
        rotation.setflags(write=False)
        orientations.append(
            Orientation(
                index=len(orientations),
                rotation=rotation,
                quaternion=matrix_to_quaternion(rotation),
                euler=(roll, pitch, yaw),
            )
        )
    return orientations
