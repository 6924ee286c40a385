"""Tests of the discrete placement orientation set."""

import math

import numpy as np
from scipy.spatial.transform import Rotation

from packing_planner.settings import OrientationConfig
from packing_planner.geometry.orientations import euler_to_matrix, matrix_to_quaternion, orientation_set


def _axis_rotation(axis: int, angle: float) -> np.ndarray:
    vector = np.zeros(3)
    vector[axis] = angle
    return Rotation.from_rotvec(vector).as_matrix()


def test_right_angle_grid_gives_the_24_rotations_of_the_cube():
    orientations = orientation_set(OrientationConfig(math.pi / 2, math.pi / 2))
    assert len(orientations) == 24
    assert [o.index for o in orientations] == list(range(24))
    stacked = np.stack([o.rotation for o in orientations])
    # every matrix is a signed permutation with determinant +1, and all 24 differ
    assert np.all(np.isin(stacked, [-1.0, 0.0, 1.0]))
    assert np.allclose(np.linalg.det(stacked), 1.0)
    flat = {tuple(r.astype(int).ravel()) for r in stacked}
    assert len(flat) == 24


def test_identity_comes_first_and_order_is_deterministic():
    first = orientation_set(OrientationConfig())
    second = orientation_set(OrientationConfig())
    assert np.array_equal(first[0].rotation, np.eye(3))
    assert first[0].quaternion == (0.0, 0.0, 0.0, 1.0)
    assert first[0].euler == (0.0, 0.0, 0.0)
    assert [o.euler for o in first] == [o.euler for o in second]
    assert all(np.array_equal(a.rotation, b.rotation) for a, b in zip(first, second))


def test_euler_convention_is_rz_ry_rx():
    roll, pitch, yaw = 0.3, -0.7, 1.9
    expected = _axis_rotation(2, yaw) @ _axis_rotation(1, pitch) @ _axis_rotation(0, roll)
    assert np.allclose(euler_to_matrix(roll, pitch, yaw), expected, atol=1e-12)
    for orientation in orientation_set(OrientationConfig()):
        assert np.allclose(euler_to_matrix(*orientation.euler), orientation.rotation, atol=1e-12)


def test_quaternion_is_xyzw_of_the_same_rotation_with_nonnegative_w():
    for orientation in orientation_set(OrientationConfig(math.pi / 4, math.pi / 4)):
        quaternion = np.asarray(orientation.quaternion)
        assert quaternion[3] >= 0
        assert np.isclose(np.linalg.norm(quaternion), 1.0)
        assert np.allclose(
            Rotation.from_quat(quaternion).as_matrix(), orientation.rotation, atol=1e-9
        )


def test_quaternion_of_a_half_turn_about_z():
    assert np.allclose(matrix_to_quaternion(np.diag([-1.0, -1.0, 1.0])), (0.0, 0.0, 1.0, 0.0))


def test_right_angle_roll_pitch_with_eighth_turn_yaw_gives_6_up_axes_times_8_yaws():
    orientations = orientation_set(OrientationConfig(math.pi / 2, math.pi / 4))
    assert len(orientations) == 48
    # the canonical axis that points up (third row of R) takes each of its 6 values 8 times
    up_axes = [tuple(np.round(o.rotation[2]).astype(int)) for o in orientations]
    assert sorted(set(up_axes)) == sorted(
        [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
    )
    assert all(up_axes.count(axis) == 8 for axis in set(up_axes))


def test_finer_grid_is_deduplicated_and_contains_the_coarse_one():
    coarse = orientation_set(OrientationConfig(math.pi / 2, math.pi / 2))
    fine = orientation_set(OrientationConfig(math.pi / 4, math.pi / 4))
    stacked = np.stack([o.rotation for o in fine])
    assert len(fine) < 8**3
    differences = np.abs(stacked[:, None] - stacked[None, :]).max(axis=(2, 3))
    np.fill_diagonal(differences, np.inf)
    assert differences.min() > 1e-6
    for orientation in coarse:
        assert np.abs(stacked - orientation.rotation).max(axis=(1, 2)).min() < 1e-9
