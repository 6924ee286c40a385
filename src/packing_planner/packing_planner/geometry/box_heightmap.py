"""The box heightmap: validation of measured maps and analytic updates after a placement.

Rows run along the box x axis, columns along y; a value is the height (m) of
the top surface above the box floor (0 = empty floor).
"""

from __future__ import annotations

import numpy as np

from packing_planner.geometry.landing import footprint_corner
from packing_planner.geometry.object_heightmaps import OrientedHeightmaps

_NEGATIVE_TOLERANCE = 1e-3  # m: sensor noise below the floor that is clipped to 0
_LID_TOLERANCE = 1e-2  # m: heights this far above max_height are still accepted


class HeightmapError(ValueError):
    """A box heightmap is malformed (shape, dtype, NaN/inf, heights out of range)."""


def validate_heightmap(
    heightmap: np.ndarray, expected_shape: tuple[int, int], max_height: float | None = None
) -> np.ndarray:
    """Checked float32 C-contiguous copy of a box heightmap; tiny negative heights become 0."""
    array = np.asarray(heightmap)
    if array.ndim != 2:
        raise HeightmapError(
            f"box heightmap must be 2-D (rows along x, columns along y), got {array.ndim}-D"
        )
    if array.shape != tuple(expected_shape):
        raise HeightmapError(
            f"box heightmap has shape {array.shape}, expected {tuple(expected_shape)} "
            f"(box resolution rows x columns)"
        )
    if not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
        raise HeightmapError(
            f"box heightmap must hold real numbers (metres), got dtype {array.dtype}"
        )
    checked = np.array(array, dtype=np.float32, order="C")
    non_finite = int(np.count_nonzero(~np.isfinite(checked)))
    if non_finite:
        raise HeightmapError(
            f"box heightmap has {non_finite} NaN/inf pixel(s); "
            "fill holes (e.g. with neighbouring heights) first"
        )
    below = int(np.count_nonzero(checked < -_NEGATIVE_TOLERANCE))
    if below:
        raise HeightmapError(
            f"box heightmap has {below} pixel(s) below the floor by more than "
            f"{_NEGATIVE_TOLERANCE} m (min {float(checked.min()):.4f} m); heights are measured "
            "up from the box floor"
        )
    np.maximum(checked, 0.0, out=checked)
    if max_height is not None:
        above = int(np.count_nonzero(checked > max_height + _LID_TOLERANCE))
        if above:
            raise HeightmapError(
                f"box heightmap has {above} pixel(s) above {max_height} m + {_LID_TOLERANCE} m "
                f"(max {float(checked.max()):.4f} m); check the units (metres) and the box height"
            )
    return checked


def place_on_heightmap(
    box_heightmap: np.ndarray, heightmaps: OrientedHeightmaps, row: int, col: int, z: float
) -> np.ndarray:
    """New box heightmap after a placement: footprint centre at (row, col), lowest point at z.

    H[p] = max(H[p], z + top[s, t]) over the object's footprint pixels.
    """
    corner_row, corner_col = footprint_corner(row, col, heightmaps.top.shape)
    foot_rows, foot_cols = heightmaps.top.shape
    box_rows, box_cols = np.shape(box_heightmap)
    if (
        corner_row < 0
        or corner_col < 0
        or corner_row + foot_rows > box_rows
        or corner_col + foot_cols > box_cols
    ):
        raise ValueError(
            f"footprint of {foot_rows}x{foot_cols} pixels centred at ({row}, {col}) crosses "
            f"the walls of a {box_rows}x{box_cols} box heightmap; use a position where the "
            "landing height is finite"
        )
    updated = np.array(box_heightmap, dtype=np.float32, order="C")
    window = updated[corner_row : corner_row + foot_rows, corner_col : corner_col + foot_cols]
    footprint = heightmaps.footprint
    window[footprint] = np.maximum(window[footprint], np.float32(z) + heightmaps.top[footprint])
    return updated
