"""The ray-cast box heightmap: pixel-centre sampling, clipping, and casting a body only when it moved."""
import numpy as np
import pytest
import trimesh

from packing_sim import box_scan
from packing_sim.box_scan import BodyPose, BoxScanner, pixel_window
from packing_sim.config import BoxSpec

BOX = BoxSpec()
PX = BOX.pixel_size


def _cuboid_pose(low, high, position=(0.0, 0.0, 0.0)) -> BodyPose:
    mesh = trimesh.creation.box(bounds=[low, high])
    return BodyPose(np.asarray(mesh.vertices), np.asarray(mesh.faces), np.asarray(position, dtype=float), np.eye(3))


def test_pixel_window_holds_the_pixels_whose_centres_lie_in_the_range():
    assert pixel_window(0.05, 0.11, PX, 200) == slice(25, 55)  # centres 0.051 .. 0.109
    assert pixel_window(0.0509, 0.0511, PX, 200) == slice(25, 26)
    assert pixel_window(0.0511, 0.0529, PX, 200).stop == pixel_window(0.0511, 0.0529, PX, 200).start  # none
    assert pixel_window(-0.1, 0.5, PX, 200) == slice(0, 200)


def test_cuboid_reads_its_top_exactly_on_the_pixels_whose_centres_it_covers():
    # x in [0.0505, 0.1105]: centres 0.051 .. 0.109 -> rows 25..54; y in [0.2, 0.3] -> columns 100..149.
    heightmap = BoxScanner(BOX).scan({7: _cuboid_pose((0.0505, 0.2, 0.0), (0.1105, 0.3, 0.0437))})
    expected = np.zeros(BOX.shape, dtype=np.float32)
    expected[25:55, 100:150] = 0.0437
    assert heightmap.dtype == np.float32 and heightmap.shape == BOX.shape
    np.testing.assert_array_equal(heightmap, expected)


def test_sloped_roof_is_read_at_the_pixel_centres():
    # A wedge: along x its roof rises from 2 cm to 6 cm over 10 cm.
    vertices = np.array([
        [0.1, 0.1, 0.0], [0.2, 0.1, 0.0], [0.2, 0.2, 0.0], [0.1, 0.2, 0.0],
        [0.1, 0.1, 0.02], [0.2, 0.1, 0.06], [0.2, 0.2, 0.06], [0.1, 0.2, 0.02],
    ])
    wedge = trimesh.convex.convex_hull(vertices)
    pose = BodyPose(np.asarray(wedge.vertices), np.asarray(wedge.faces), np.zeros(3), np.eye(3))
    heightmap = BoxScanner(BOX).scan({0: pose})
    centres_x = (np.arange(50, 100) + 0.5) * PX
    np.testing.assert_allclose(heightmap[50:100, 60], 0.02 + 0.4 * (centres_x - 0.1), atol=1e-6)
    assert np.all(heightmap[:50] == 0) and np.all(heightmap[100:] == 0)


def test_heights_are_clipped_to_the_floor_and_the_lid():
    scanner = BoxScanner(BOX)
    heightmap = scanner.scan({
        0: _cuboid_pose((0.1, 0.1, -0.01), (0.2, 0.2, BOX.height + 0.05)),  # through floor and lid
        1: _cuboid_pose((0.25, 0.25, -0.05), (0.3, 0.3, -0.01)),  # under the floor
    })
    assert np.all(heightmap[50:100, 50:100] == pytest.approx(BOX.height))
    assert np.all(heightmap[125:150, 125:150] == 0)


def test_scanner_casts_a_body_again_only_when_its_pose_changed(monkeypatch):
    calls = []
    real_body_heights = box_scan.body_heights
    monkeypatch.setattr(box_scan, "body_heights", lambda *args: calls.append(1) or real_body_heights(*args))
    scanner = BoxScanner(BOX)
    resting = _cuboid_pose((-0.03, -0.03, 0.0), (0.03, 0.03, 0.05), position=(0.1, 0.1, 0.0))
    first = scanner.scan({3: resting})
    again = scanner.scan({3: BodyPose(resting.vertices, resting.faces, resting.position.copy(), np.eye(3))})
    assert len(calls) == 1
    np.testing.assert_array_equal(first, again)

    moved = BodyPose(resting.vertices, resting.faces, np.array([0.3, 0.1, 0.0]), np.eye(3))
    after_move = scanner.scan({3: moved})
    assert len(calls) == 2
    assert after_move[50, 50] == 0 and after_move[150, 50] == pytest.approx(0.05)
    assert np.all(scanner.scan({}) == 0)  # a body left out is gone
