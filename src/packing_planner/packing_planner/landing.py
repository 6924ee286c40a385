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

from packing_planner.object_heightmaps import OrientedHeightmaps

_LEGAL_TOLERANCE = 1e-9  # m, slack on the lid test


def footprint_corner(row: int, col: int, footprint_shape: tuple[int, int]) -> tuple[int, int]:
    """Box pixel under the footprint's pixel (0, 0) when its centre pixel is at (row, col)."""
    return row - footprint_shape[0] // 2, col - footprint_shape[1] // 2


def _check_bottom(bottom: np.ndarray) -> np.ndarray:
    bottom = np.asarray(bottom, dtype=np.float32)
    if bottom.ndim != 2:
        raise ValueError(f"bottom heightmap must be 2-D, got shape {bottom.shape}")
    footprint = np.isfinite(bottom)
    if not footprint.any():
        raise ValueError("bottom heightmap has no finite pixel: the object has an empty footprint")
    if np.isnan(bottom).any() or (bottom == -np.inf).any():
        raise ValueError("bottom heightmap may hold only finite heights and +inf (no object)")
    if float(bottom[footprint].min()) != 0.0:
        raise ValueError(
            f"bottom heightmap must be measured from the object's lowest point (minimum 0), "
            f"got minimum {float(bottom[footprint].min())}"
        )
    return bottom


def landing_height_map(box_heightmap: np.ndarray, bottom: np.ndarray) -> np.ndarray:
    """Height of the object's lowest point at first contact, per footprint-centre pixel.

    z[row, col] = max over footprint pixels (s, t) of
    box_heightmap[corner + (s, t)] - bottom[s, t] (Eq. 1), float32 of the box
    heightmap's shape; NaN where the footprint would cross the box walls. Since
    bottom is 0 at the lowest point and the box heightmap is >= 0, z >= 0.

    Exact and fast: z = max over the distinct bottom levels v of the grey
    dilation of the box heightmap by the flat mask {bottom == v}, minus v; each
    dilation is one cv2.dilate with an arbitrary flat kernel.
    """
    box_heightmap = np.ascontiguousarray(box_heightmap, dtype=np.float32)
    bottom = _check_bottom(bottom)
    box_rows, box_cols = box_heightmap.shape
    foot_rows, foot_cols = bottom.shape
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
    for level in np.unique(bottom[np.isfinite(bottom)]):
        mask_rows, mask_cols = np.nonzero(bottom == level)
        row0, col0 = mask_rows.min(), mask_cols.min()
        kernel = np.zeros((mask_rows.max() - row0 + 1, mask_cols.max() - col0 + 1), dtype=np.uint8)
        kernel[mask_rows - row0, mask_cols - col0] = 1
        # With the anchor at the kernel's (0, 0), dilate(src)[i, j] = max over kernel (a, b) of
        # src[i + a, j + b]; src is cut so that no output pixel we keep reads past its border.
        source = box_heightmap[
            row0 : row0 + valid_rows + kernel.shape[0] - 1,
            col0 : col0 + valid_cols + kernel.shape[1] - 1,
        ]
        dilated = cv2.dilate(source, kernel, anchor=(0, 0), borderType=cv2.BORDER_REPLICATE)
        np.maximum(inside, dilated[:valid_rows, :valid_cols] - level, out=inside)

    landing[inside_window] = inside
    return landing


@lru_cache(maxsize=1)
def _threads() -> ThreadPoolExecutor:
    return ThreadPoolExecutor(max_workers=os.cpu_count() or 1, thread_name_prefix="landing")


def landing_height_maps(box_heightmap: np.ndarray, bottoms: Sequence[np.ndarray]) -> list[np.ndarray]:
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
