"""Tests of compactness, pyramidality, stability rate and the objective on hand-computed scenes."""

import math

import numpy as np
import pytest
import trimesh

from packing_planner.geometry.box_heightmap import place_on_heightmap
from packing_planner.geometry.pooling import downsample_max
from packing_planner.settings import ObjectiveWeights, OrientationConfig
from packing_planner.geometry.landing import landing_height_map
from packing_planner.evaluation.metrics import compactness, objective, pyramidality, stability_rate
from packing_planner.geometry.object_heightmaps import oriented_heightmaps
from packing_planner.geometry.orientations import orientation_set
from packing_sim.config import BoxSpec

BOX = BoxSpec()
IDENTITY = orientation_set(OrientationConfig(math.pi / 2, math.pi / 2))[:1]


def _place_cuboid(box_heightmap, extents, corner):
    """Drop an axis-aligned cuboid with its footprint corner on box pixel `corner`; new map."""
    heightmaps = oriented_heightmaps(
        trimesh.creation.box(extents=extents), IDENTITY, BOX.pixel_size, 0.001, np.zeros(3)
    )[0]
    rows, cols = heightmaps.top.shape
    centre = (corner[0] + rows // 2, corner[1] + cols // 2)
    z = float(landing_height_map(box_heightmap, heightmaps.bottom)[centre])
    return place_on_heightmap(box_heightmap, heightmaps, *centre, z)


def test_empty_box_scores_zero():
    empty = np.zeros(BOX.shape, np.float32)
    assert compactness(0.0, empty, BOX) == 0.0
    assert pyramidality(0.0, empty, BOX) == 0.0


def test_a_layer_covering_the_floor_is_perfectly_compact_and_pyramidal():
    heightmap = _place_cuboid(np.zeros(BOX.shape, np.float32), (0.40, 0.40, 0.10), (0, 0))
    volume = 0.40 * 0.40 * 0.10
    assert compactness(volume, heightmap, BOX) == pytest.approx(1.0, rel=1e-6)
    assert pyramidality(volume, heightmap, BOX) == pytest.approx(1.0, rel=1e-6)


def test_one_small_cuboid_on_the_floor():
    heightmap = _place_cuboid(np.zeros(BOX.shape, np.float32), (0.10, 0.06, 0.04), (20, 30))
    volume = 0.10 * 0.06 * 0.04
    assert compactness(volume, heightmap, BOX) == pytest.approx(
        volume / (0.16 * 0.04), rel=1e-6
    )  # 0.0375
    assert pyramidality(volume, heightmap, BOX) == pytest.approx(1.0, rel=1e-6)


def test_two_stacked_offset_cuboids():
    # A: 20 x 20 x 10 cm in the corner; B: 10 x 10 x 5 cm resting on A, overhanging it by 5 cm in x
    heightmap = _place_cuboid(np.zeros(BOX.shape, np.float32), (0.20, 0.20, 0.10), (0, 0))
    heightmap = _place_cuboid(heightmap, (0.10, 0.10, 0.05), (75, 0))
    assert heightmap.max() == pytest.approx(0.15, abs=1e-6)
    assert np.allclose(heightmap[75:125, :50], 0.15, atol=1e-6)  # B on A, including its overhang
    volume = 0.20 * 0.20 * 0.10 + 0.10 * 0.10 * 0.05  # 4.5 L
    # volume under the heightmap: A's 4 L column less the 0.5 L where B's 5 x 10 cm part on A
    # takes over, plus B's 10 x 10 cm column 15 cm high (1.5 L): 5 L
    projected = 0.20 * 0.20 * 0.10 - 0.05 * 0.10 * 0.10 + 0.10 * 0.10 * 0.15
    assert projected == pytest.approx(0.005)
    assert float(heightmap.sum()) * BOX.pixel_size**2 == pytest.approx(projected, rel=1e-5)
    assert compactness(volume, heightmap, BOX) == pytest.approx(
        0.0045 / (0.16 * 0.15), rel=1e-5
    )  # 0.1875
    assert pyramidality(volume, heightmap, BOX) == pytest.approx(0.0045 / 0.005, rel=1e-5)  # 0.9


def test_pyramidality_keeps_its_units_on_a_downsampled_heightmap():
    heightmap = _place_cuboid(np.zeros(BOX.shape, np.float32), (0.08, 0.08, 0.05), (40, 40))
    volume = 0.08 * 0.08 * 0.05
    assert pyramidality(volume, downsample_max(heightmap, 4), BOX) == pytest.approx(1.0, rel=1e-6)


def test_metrics_on_a_box_longer_than_it_is_wide():
    """A 40 x 20 cm box (200 x 100 px) holding one 20 x 8 x 10 cm block, written by hand."""
    box = BoxSpec(length=0.40, width=0.20, height=0.30, resolution=200)
    heightmap = np.zeros(box.shape, np.float32)
    heightmap[:100, :40] = 0.10
    volume = 0.20 * 0.08 * 0.10
    assert compactness(volume, heightmap, box) == pytest.approx(volume / (0.40 * 0.20 * 0.10), rel=1e-6)
    assert pyramidality(volume, heightmap, box) == pytest.approx(1.0, rel=1e-6)
    assert pyramidality(volume, downsample_max(heightmap, 4), box) == pytest.approx(1.0, rel=1e-6)
    heightmap[:100, 40:] = 0.05  # 5 cm over a hollow beside it: 1.2 L more under the heightmap
    assert pyramidality(volume, heightmap, box) == pytest.approx(0.0016 / 0.0028, rel=1e-6)


def test_objective_weights_the_three_terms():
    weights = ObjectiveWeights(alpha=0.5, beta=0.3, gamma=0.2)
    assert objective(1.0, 0.0, 0.0, weights) == pytest.approx(0.5)
    assert objective(0.0, 1.0, 0.0, weights) == pytest.approx(0.3)
    assert objective(0.0, 0.0, 1.0, weights) == pytest.approx(0.2)
    assert objective(0.4, 0.8, 1.0, weights) == pytest.approx(0.5 * 0.4 + 0.3 * 0.8 + 0.2)
    assert objective(0.0, 0.0, 0.0, weights) == 0.0


def test_stability_rate():
    assert stability_rate([True, False, True, True]) == 0.75
    assert stability_rate([False]) == 0.0
    assert stability_rate(np.array([True, True])) == 1.0
    assert stability_rate([]) == 0.0  # nothing placed: no stability shown
