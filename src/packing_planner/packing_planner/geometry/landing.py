"""Landing heights of an object lowered top-down into the box (the paper's Eq. 1).

A placement is indexed by the box pixel (row, col) under the footprint centre;
the footprint's corner pixel (its pixel (0, 0)) is then (row - h//2, col - w//2)
for a footprint of h x w pixels, i.e. s = -floor(h/2) .. ceil(h/2)-1.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from functools import lru_cache
from typing import Sequence

import cv2
import numpy as np

from packing_sim.core_share import usable_cores

from packing_planner.geometry.bottom_levels import BottomLevels, bottom_levels
from packing_planner.geometry.object_heightmaps import OrientedHeightmaps

_LEGAL_TOLERANCE = 1e-6  # m, slack on the lid test (float32 heights near 0.3 m step by 3e-8 m)


def footprint_corner(row: int, col: int, footprint_shape: tuple[int, int]) -> tuple[int, int]:
    """Box pixel under the footprint's pixel (0, 0) when its centre pixel is at (row, col)."""
    return row - footprint_shape[0] // 2, col - footprint_shape[1] // 2


def landing_height_map(box_heightmap: np.ndarray, bottom: np.ndarray | BottomLevels) -> np.ndarray:
    """Height of the object's lowest point at first contact, per footprint-centre pixel.

    z[row, col] = max over footprint pixels (s, t) of
    box_heightmap[corner + (s, t)] - bottom[s, t] (Eq. 1), float32 of the box
    heightmap's shape; NaN where the footprint would cross the box walls. Since
    bottom is 0 at the lowest point and the box heightmap is >= 0, z >= 0.

    Exact and fast: z = max over the distinct bottom levels v of the grey
    dilation of the box heightmap by the flat mask {bottom == v}, minus v, each
    mask split into rectangles and a residual (see bottom_levels). Pass the
    split (OrientedHeightmaps.levels) to reuse it across calls.
    """
    levels = bottom if isinstance(bottom, BottomLevels) else bottom_levels(bottom)
    box_heightmap = np.ascontiguousarray(box_heightmap, dtype=np.float32)
    box_rows, box_cols = box_heightmap.shape
    foot_rows, foot_cols = levels.shape
    landing = np.full((box_rows, box_cols), np.nan, dtype=np.float32)
    valid_rows, valid_cols = box_rows - foot_rows + 1, box_cols - foot_cols + 1
    if valid_rows <= 0 or valid_cols <= 0:
        return landing

    first_row, first_col = foot_rows // 2, foot_cols // 2
    inside_window = (
        slice(first_row, first_row + valid_rows),
        slice(first_col, first_col + valid_cols),
    )
    if (
        box_heightmap.min() == box_heightmap.max()
    ):  # flat (e.g. empty) box: the lowest point touches
        landing[inside_window] = box_heightmap.flat[0]
        return landing

    # inside[i, j] is the landing height with the footprint's corner at box pixel (i, j).
    inside = np.full((valid_rows, valid_cols), -np.inf, dtype=np.float32)
    term = np.empty_like(inside)
    for row, col, kernel, level in levels.kernels:
        # With the anchor at the kernel's (0, 0), dilate(src)[i, j] = max over kernel (a, b) of
        # src[i + a, j + b]; src is cut so that no output pixel we keep reads past its border.
        rows, cols = kernel.shape
        source = box_heightmap[row : row + valid_rows + rows - 1, col : col + valid_cols + cols - 1]
        dilated = cv2.dilate(source, kernel, anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)
        np.subtract(dilated[:valid_rows, :valid_cols], level, out=term)
        np.maximum(inside, term, out=inside)

    landing[inside_window] = inside
    return landing


def may_be_legal(box_heightmap: np.ndarray, bottom: np.ndarray, object_height: float, box_height: float,
                 samples: int = 5) -> bool:
    """False only where no position is legal (see legal_mask): a quick test before the landing-height map.

    Eq. 1 is a maximum over every footprint pixel; over a few of them (a samples x samples grid of the
    footprint's bounding box and its lowest pixel), less 1e-6 m, it is a lower bound of the landing
    height. Where that bound already puts the top over the lid at every position inside the walls, the
    exact map would too, so the answer is exact: False never drops a legal position.
    """
    box_heightmap = np.asarray(box_heightmap, dtype=np.float32)
    bottom = np.asarray(bottom, dtype=np.float32)
    foot_rows, foot_cols = bottom.shape
    valid_rows, valid_cols = box_heightmap.shape[0] - foot_rows + 1, box_heightmap.shape[1] - foot_cols + 1
    if valid_rows <= 0 or valid_cols <= 0:
        return False
    rows, cols = _sample_grid(foot_rows, foot_cols, samples)
    sampled = np.isfinite(bottom[rows, cols])
    lowest = np.unravel_index(np.argmin(bottom), bottom.shape)
    bound = np.full((valid_rows, valid_cols), -np.inf, dtype=np.float32)
    term = np.empty_like(bound)
    for r, c in zip(rows[sampled].tolist() + [int(lowest[0])], cols[sampled].tolist() + [int(lowest[1])]):
        np.subtract(box_heightmap[r : r + valid_rows, c : c + valid_cols], bottom[r, c], out=term)
        np.maximum(bound, term, out=bound)
    return bool(legal_mask(bound - np.float32(1e-6), object_height, box_height).any())


@lru_cache(maxsize=4096)
def _sample_grid(rows: int, cols: int, samples: int) -> tuple[np.ndarray, np.ndarray]:
    """may_be_legal's grid over a rows x cols footprint: `samples` evenly spaced indices per axis, no repeats."""
    picks = [np.unique(np.linspace(0, size - 1, samples).round().astype(int)) for size in (rows, cols)]
    grid = np.meshgrid(*picks, indexing="ij")
    for axis in grid:
        axis.flags.writeable = False
    return grid[0], grid[1]


@lru_cache(maxsize=1)
def _threads() -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=usable_cores(), thread_name_prefix="landing")


# A forked child inherits the cached pool but none of its threads, and would wait on them forever.
os.register_at_fork(after_in_child=_threads.cache_clear)


def landing_height_maps(
    box_heightmap: np.ndarray, bottoms: Sequence[np.ndarray | BottomLevels]
) -> list[np.ndarray]:
    """landing_height_map of each bottom (e.g. every orientation), on one thread per core.

    cv2.dilate releases the GIL, so the orientations run in parallel.
    """
    box_heightmap = np.ascontiguousarray(box_heightmap, dtype=np.float32)
    if len(bottoms) < 2:
        return [landing_height_map(box_heightmap, bottom) for bottom in bottoms]
    return list(_threads().map(lambda bottom: landing_height_map(box_heightmap, bottom), bottoms))


def over_lid(top_height: float, box_height: float) -> bool:
    """True when an object whose top is `top_height` above the floor sticks out of the box."""
    return top_height > box_height + _LEGAL_TOLERANCE


def legal_mask(landing: np.ndarray, object_height: float, box_height: float) -> np.ndarray:
    """bool: the footprint is inside the walls and the object's top stays under the lid."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(landing) & (landing + object_height <= box_height + _LEGAL_TOLERANCE)


def placement_pose(
    heightmaps: OrientedHeightmaps, row: int, col: int, z: float, pixel_size: float
) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """Box-frame pose of the instance's canonical frame for a placement at (row, col, z).

    Returns the position (m) of the canonical origin, corner * pixel_size +
    origin_offset with the lowest point at height z, and the quaternion (x, y, z, w).
    """
    corner_row, corner_col = footprint_corner(row, col, heightmaps.top.shape)
    position = np.asarray(heightmaps.origin_offset, dtype=np.float64) + np.array(
        [corner_row * pixel_size, corner_col * pixel_size, z]
    )
    return position, heightmaps.orientation.quaternion
