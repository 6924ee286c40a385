"""Quaternion conventions (x, y, z, w) and rigid transforms, checked against scipy."""
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from packing_sim.pose_math import (
    matrix_to_quaternion,
    normalized_quaternion,
    quaternion_to_matrix,
    rotation_angle_between,
    transform_points,
)

IDENTITY = (0.0, 0.0, 0.0, 1.0)
QUARTER_TURN_Z = (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4))
HALF_TURN_X = (1.0, 0.0, 0.0, 0.0)


def _random_quaternions(count: int) -> np.ndarray:
    return Rotation.random(count, random_state=7).as_quat()  # scipy also uses (x, y, z, w)


@pytest.mark.parametrize(
    ("q1", "q2", "angle"),
    [
        (IDENTITY, IDENTITY, 0.0),
        (IDENTITY, QUARTER_TURN_Z, math.pi / 2),
        (QUARTER_TURN_Z, IDENTITY, math.pi / 2),
        (QUARTER_TURN_Z, tuple(-v for v in QUARTER_TURN_Z), 0.0),  # q and -q: same rotation
        (IDENTITY, HALF_TURN_X, math.pi),
        (QUARTER_TURN_Z, (0.0, 0.0, 1.0, 0.0), math.pi / 2),  # 90 deg to 180 deg about z
    ],
)
def test_rotation_angle_between_known_pairs(q1, q2, angle):
    assert rotation_angle_between(q1, q2) == pytest.approx(angle, abs=1e-7)


def test_rotation_angle_between_matches_scipy_relative_rotation():
    first, second = _random_quaternions(50), _random_quaternions(50)[::-1]
    for q1, q2 in zip(first, second):
        expected = (Rotation.from_quat(q1).inv() * Rotation.from_quat(q2)).magnitude()
        assert rotation_angle_between(q1, q2) == pytest.approx(expected, abs=1e-7)


def test_rotation_angle_between_accepts_unnormalised_input():
    assert rotation_angle_between([0, 0, 0, 2.0], [0, 0, 3.0, 3.0]) == pytest.approx(math.pi / 2)


def test_quaternion_to_matrix_matches_scipy():
    for q in _random_quaternions(50):
        np.testing.assert_allclose(quaternion_to_matrix(q), Rotation.from_quat(q).as_matrix(), atol=1e-12)


def test_quarter_turn_about_z_maps_x_to_y():
    np.testing.assert_allclose(quaternion_to_matrix(QUARTER_TURN_Z) @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_matrix_to_quaternion_round_trips_up_to_sign():
    quaternions = np.vstack([_random_quaternions(200), [IDENTITY, HALF_TURN_X, (0, 1, 0, 0), (0, 0, 1, 0)]])
    for q in quaternions:
        recovered = matrix_to_quaternion(quaternion_to_matrix(q))
        assert recovered[3] >= 0
        assert rotation_angle_between(q, recovered) == pytest.approx(0.0, abs=1e-6)
        assert float(np.linalg.norm(recovered)) == pytest.approx(1.0)


def test_transform_points_applies_rotation_then_translation():
    points = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 1.0]])
    moved = transform_points(points, [0.1, 0.2, 0.3], QUARTER_TURN_Z)
    np.testing.assert_allclose(moved, [[0.1, 1.2, 0.3], [-1.9, 0.2, 1.3]], atol=1e-12)
    np.testing.assert_allclose(transform_points(points[0], [0, 0, 0], IDENTITY), points[0])


@pytest.mark.parametrize("bad", [[0, 0, 0, 0], [1, 0, 0], [float("nan"), 0, 0, 1]])
def test_normalized_quaternion_rejects_invalid_input(bad):
    with pytest.raises(ValueError, match="quaternion"):
        normalized_quaternion(bad)


def test_matrix_to_quaternion_rejects_wrong_shape():
    with pytest.raises(ValueError, match="3x3"):
        matrix_to_quaternion(np.eye(4))
