"""Poses (position in metres, quaternion (x, y, z, w)) to and from geometry_msgs/Pose.

The packing poses are in the box frame (origin at the inner bottom corner of the
box, z up) and give the pose of an object's canonical frame.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from geometry_msgs.msg import Pose

from packing_msgs_py.errors import MessageValidationError

QUATERNION_NORM_TOLERANCE = 1e-3


def pose_to_msg(position: Sequence[float], quaternion: Sequence[float]) -> Pose:
    """A Pose from a position (3) and a unit quaternion (x, y, z, w), normalised."""
    x, y, z = _finite_vector(position, 3, "position")
    qx, qy, qz, qw = _unit_quaternion(quaternion)
    msg = Pose()
    msg.position.x, msg.position.y, msg.position.z = x, y, z
    msg.orientation.x, msg.orientation.y = qx, qy
    msg.orientation.z, msg.orientation.w = qz, qw
    return msg


def msg_to_pose(msg: Pose) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """The position (array of 3, metres) and normalised quaternion (x, y, z, w) of a Pose."""
    position = np.array(
        _finite_vector((msg.position.x, msg.position.y, msg.position.z), 3, "position"))
    orientation = msg.orientation
    quaternion = _unit_quaternion((orientation.x, orientation.y, orientation.z, orientation.w))
    return position, quaternion


def _finite_vector(values: Sequence[float], length: int, what: str) -> tuple[float, ...]:
    try:
        vector = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise MessageValidationError(f"{what} must be {length} numbers, got {values!r}") from error
    if vector.shape != (length,):
        raise MessageValidationError(
            f"{what} must be {length} numbers, got shape {vector.shape}: {values!r}")
    if not np.all(np.isfinite(vector)):
        raise MessageValidationError(f"{what} must be finite, got {vector.tolist()}")
    return tuple(float(v) for v in vector)


def _unit_quaternion(values: Sequence[float]) -> tuple[float, float, float, float]:
    quaternion = np.array(_finite_vector(values, 4, "quaternion (x, y, z, w)"))
    norm = float(np.linalg.norm(quaternion))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise MessageValidationError(
            f"quaternion (x, y, z, w) {quaternion.tolist()} has norm {norm:.6g}; a rotation "
            f"needs a unit quaternion (norm within {QUATERNION_NORM_TOLERANCE} of 1)")
    x, y, z, w = (float(v) for v in quaternion / norm)
    return x, y, z, w
