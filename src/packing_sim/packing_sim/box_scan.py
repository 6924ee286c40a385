"""The box heightmap, ray cast from the settled visual meshes.

Each body's heights are sampled straight down through the centres of the box
pixels under its bounding box (pixel (r, c) at x = (r + 0.5) px, y = (c + 0.5) px,
box frame): the first hit from above is the body's top there (trimesh ray
casting, embree when installed; the height itself is computed in float64 from
the hit triangle's plane). A body's heights are cast once per pose and cached;
the box heightmap is the maximum over the bodies, floor 0, clipped to
[0, box.height].
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import trimesh

from packing_sim.config import BoxSpec
from packing_sim.object_views import vertical_hit_depth

_RAY_START_ABOVE = 0.01  # m: rays start this far above the body's highest vertex


@dataclass(frozen=True, eq=False)
class BodyPose:
    """A body's mesh and pose in the box frame: box point = rotation @ vertex + position."""

    vertices: np.ndarray  # (n, 3) mesh vertices in the body's own frame (already scaled), metres
    faces: np.ndarray  # (m, 3) vertex indices
    position: np.ndarray  # (3,) metres
    rotation: np.ndarray  # (3, 3)


@dataclass(frozen=True)
class BodyHeights:
    """A body's top heights on the box pixels of one window; -inf where no ray hits it."""

    rows: slice
    cols: slice
    heights: np.ndarray  # float64 (rows, cols), metres above the box floor


def pixel_window(low: float, high: float, pixel_size: float, count: int) -> slice:
    """Indices of the pixels (0..count-1) whose centres lie in [low, high] (metres)."""
    first = max(0, math.ceil(low / pixel_size - 0.5))
    last = min(count - 1, math.floor(high / pixel_size - 0.5))
    return slice(first, max(first, last + 1))


def body_heights(vertices: np.ndarray, faces: np.ndarray, box: BoxSpec) -> BodyHeights:
    """Top heights of a mesh (vertices in the box frame) at the box pixel centres under it."""
    px = box.pixel_size
    rows_total, cols_total = box.shape
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    rows = pixel_window(low[0], high[0], px, rows_total)
    cols = pixel_window(low[1], high[1], px, cols_total)
    shape = (rows.stop - rows.start, cols.stop - cols.start)
    heights = np.full(shape[0] * shape[1], -np.inf)
    if heights.size == 0:
        return BodyHeights(rows, cols, heights.reshape(shape))
    centres_x = (np.arange(rows.start, rows.stop) + 0.5) * px
    centres_y = (np.arange(cols.start, cols.stop) + 0.5) * px
    grid_x, grid_y = (grid.ravel() for grid in np.meshgrid(centres_x, centres_y, indexing="ij"))
    origins = np.column_stack([grid_x, grid_y, np.full(grid_x.size, high[2] + _RAY_START_ABOVE)])
    directions = np.broadcast_to([0.0, 0.0, -1.0], origins.shape)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    hit_triangle = mesh.ray.intersects_first(origins, directions)
    hit = np.flatnonzero(hit_triangle >= 0)
    corners = vertices.T[:, faces[hit_triangle[hit]]]  # (3, hits, 3): x, y, z of each corner
    heights[hit] = vertical_hit_depth(corners, grid_x[hit], grid_y[hit])
    return BodyHeights(rows, cols, heights.reshape(shape))


class BoxScanner:
    """Box heightmaps from body poses, casting each body only when its pose changed."""

    def __init__(self, box: BoxSpec) -> None:
        self._box = box
        self._cache: dict[int, tuple[BodyPose, BodyHeights]] = {}

    def scan(self, bodies: Mapping[int, BodyPose]) -> np.ndarray:
        """Heightmap (float32, box.shape; rows along x) of these bodies, clipped to [0, box.height].

        Bodies left out since the last scan are forgotten.
        """
        self._cache = {body_id: self._cached(body_id, pose) for body_id, pose in bodies.items()}
        heightmap = np.zeros(self._box.shape)
        for _pose, heights in self._cache.values():
            window = heightmap[heights.rows, heights.cols]
            np.maximum(window, heights.heights, out=window)
        return np.clip(heightmap, 0.0, self._box.height).astype(np.float32)

    def clear(self) -> None:
        """Forget every cached body (the next scan casts them all)."""
        self._cache = {}

    def _cached(self, body_id: int, pose: BodyPose) -> tuple[BodyPose, BodyHeights]:
        cached = self._cache.get(body_id)
        if cached is not None and _same_pose(cached[0], pose):
            return cached
        vertices = pose.vertices @ pose.rotation.T + pose.position
        return pose, body_heights(vertices, pose.faces, self._box)


def _same_pose(first: BodyPose, second: BodyPose) -> bool:
    return (
        first.vertices is second.vertices
        and np.array_equal(first.position, second.position)
        and np.array_equal(first.rotation, second.rotation)
    )
