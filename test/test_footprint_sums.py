"""Footprint and ring means of a heightmap at every placement: a brute-force check, walls at the lid."""
import numpy as np

from packing_planner.geometry.footprint_sums import footprint_mean, footprint_ring
from packing_planner.geometry.landing import footprint_corner


def test_the_footprint_mean_is_the_mean_under_the_footprint_placed_at_each_cell_walls_reading_the_lid():
    rng = np.random.default_rng(0)
    heightmap = rng.random((12, 15)).astype(np.float32)
    kernel = rng.random((5, 4)) > 0.4
    means = footprint_mean(heightmap, kernel, 9.0)
    walled = np.pad(heightmap, 5, constant_values=9.0)
    for row in range(12):
        for col in range(15):
            i, j = footprint_corner(row, col, kernel.shape)
            expected = walled[i + 5 : i + 5 + 5, j + 5 : j + 5 + 4][kernel].mean()
            assert abs(means[row, col] - expected) < 1e-5, (row, col)


def test_the_ring_is_the_eight_neighbours_outside_the_footprint():
    footprint = np.zeros((3, 4), bool)
    footprint[1, 1:3] = True
    ring = footprint_ring(footprint)
    assert ring.shape == (5, 6) and not ring[2, 2:4].any()
    assert ring[1:4, 1:5].sum() == 12 - 2 and not ring[0].any() and not ring[:, 0].any()
