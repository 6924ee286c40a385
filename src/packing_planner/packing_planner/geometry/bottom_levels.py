"""An object's bottom heightmap split by level, ready for the landing-height kernel.

Eq. 1 is z = max over the distinct bottom levels v of (grey dilation of the box
heightmap by the flat mask {bottom == v}) - v. A dilation by an arbitrary mask
costs one pass per mask pixel, a dilation by a rectangle is separable and
costs about rows + columns passes. So every level is split into rectangles
(runs of pixels with the same level and columns on at least
`RECTANGLE_MIN_ROWS` consecutive rows, of at least `RECTANGLE_MIN_PIXELS`
pixels: the flat middle of a box's bottom) and one residual mask (the rest:
rings and edges). The split depends on the bottom only, so it is computed once
per object orientation (OrientedHeightmaps.levels) and reused by every
landing-height map of that orientation.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

RECTANGLE_MIN_ROWS = 3
RECTANGLE_MIN_PIXELS = 64


class BottomHeightmapError(ValueError):
    """A bottom heightmap that cannot describe an object's lower surface."""


@dataclass(frozen=True)
class LevelPart:
    """The footprint pixels at one bottom level: rectangles plus a residual mask."""

    level: float  # m above the object's lowest point
    rectangles: tuple[tuple[int, int, int, int], ...]  # (row, col, rows, cols) in footprint pixels
    mask: np.ndarray | None  # uint8 residual mask, None when the rectangles cover the level
    mask_corner: tuple[int, int]  # footprint pixel of the mask's pixel (0, 0)


@dataclass(frozen=True)
class BottomLevels:
    """A bottom heightmap as its level parts, lowest level first."""

    shape: tuple[int, int]
    parts: tuple[LevelPart, ...]

    @cached_property
    def kernels(self) -> tuple[tuple[int, int, np.ndarray, float], ...]:
        """(row, col, flat uint8 kernel, level) of every rectangle and residual mask, for the dilations."""
        out = []
        for part in self.parts:
            out += [(row, col, np.ones((rows, cols), np.uint8), part.level) for row, col, rows, cols in part.rectangles]
            if part.mask is not None:
                out.append((*part.mask_corner, part.mask, part.level))
        return tuple(out)


def _check_bottom(bottom: np.ndarray) -> np.ndarray:
    """float32 bottom: finite heights from 0 up where the object is, +inf elsewhere."""
    bottom = np.asarray(bottom, dtype=np.float32)
    if bottom.ndim != 2:
        raise BottomHeightmapError(f"bottom heightmap must be 2-D, got shape {bottom.shape}")
    footprint = np.isfinite(bottom)
    if not footprint.any():
        raise BottomHeightmapError("bottom heightmap has no finite pixel: the object has an empty footprint")
    if np.isnan(bottom).any() or (bottom == -np.inf).any():
        raise BottomHeightmapError("bottom heightmap may hold only finite heights and +inf (no object)")
    if float(bottom[footprint].min()) != 0.0:
        raise BottomHeightmapError(
            f"bottom heightmap must be measured from the object's lowest point (minimum 0), "
            f"got minimum {float(bottom[footprint].min())}"
        )
    return bottom


def bottom_levels(bottom: np.ndarray) -> BottomLevels:
    """Split a bottom heightmap into per-level rectangles and residual masks."""
    bottom = _check_bottom(bottom)
    rows, cols = np.nonzero(np.isfinite(bottom))
    values = bottom[rows, cols]
    order = np.lexsort((cols, rows, values))
    rows, cols, values = rows[order], cols[order], values[order]

    # runs: consecutive pixels of one row at one level
    run_start = np.ones(rows.size, bool)
    run_start[1:] = (values[1:] != values[:-1]) | (rows[1:] != rows[:-1]) | (cols[1:] != cols[:-1] + 1)
    starts = np.flatnonzero(run_start)
    ends = np.append(starts[1:], rows.size)
    run_value, run_row = values[starts], rows[starts]
    run_col0, run_col1 = cols[starts], cols[ends - 1] + 1

    # stacks: runs of one level with the same columns on consecutive rows
    by_stack = np.lexsort((run_row, run_col1, run_col0, run_value))
    stack_start = np.ones(by_stack.size, bool)
    v, r, c0, c1 = run_value[by_stack], run_row[by_stack], run_col0[by_stack], run_col1[by_stack]
    stack_start[1:] = (v[1:] != v[:-1]) | (c0[1:] != c0[:-1]) | (c1[1:] != c1[:-1]) | (r[1:] != r[:-1] + 1)
    first = np.flatnonzero(stack_start)
    heights = np.diff(np.append(first, by_stack.size))
    widths = c1[first] - c0[first]
    rectangle = (heights >= RECTANGLE_MIN_ROWS) & (heights * widths >= RECTANGLE_MIN_PIXELS)

    # pixels of the rectangles' runs (disjoint intervals of the sorted pixels), by a difference array
    runs = by_stack[np.repeat(rectangle, heights)]
    marks = np.zeros(rows.size + 1, np.int32)
    np.add.at(marks, starts[runs], 1)
    np.add.at(marks, ends[runs], -1)
    in_rectangle = np.cumsum(marks[:-1]) > 0
    rectangles: dict[float, list[tuple[int, int, int, int]]] = {}
    for k in np.flatnonzero(rectangle):
        i = first[k]
        rectangles.setdefault(float(v[i]), []).append((int(r[i]), int(c0[i]), int(heights[k]), int(widths[k])))

    # the residual pixels, grouped by level (the pixels are sorted by level): each group's bounding box is
    # its mask, all masks carved out of one buffer
    levels, level_starts = np.unique(values, return_index=True)
    level_of = np.repeat(np.arange(levels.size), np.diff(np.append(level_starts, values.size)))
    residual = np.flatnonzero(~in_rectangle)
    masks: dict[int, tuple[np.ndarray, tuple[int, int]]] = {}
    if residual.size:
        residual_level = level_of[residual]
        group = np.flatnonzero(np.append(True, residual_level[1:] != residual_level[:-1]))
        res_rows, res_cols = rows[residual], cols[residual]
        row0, col0 = np.minimum.reduceat(res_rows, group), np.minimum.reduceat(res_cols, group)
        mask_rows = np.maximum.reduceat(res_rows, group) - row0 + 1
        mask_cols = np.maximum.reduceat(res_cols, group) - col0 + 1
        offset = np.append(0, np.cumsum(mask_rows * mask_cols))
        member = np.repeat(np.arange(group.size), np.diff(np.append(group, residual.size)))
        buffer = np.zeros(offset[-1], np.uint8)
        buffer[offset[member] + (res_rows - row0[member]) * mask_cols[member] + res_cols - col0[member]] = 1
        for level, top, left, height, width, start in zip(residual_level[group].tolist(), row0.tolist(),
                                                          col0.tolist(), mask_rows.tolist(), mask_cols.tolist(),
                                                          offset.tolist()):
            masks[level] = (buffer[start : start + height * width].reshape(height, width), (top, left))
    parts = [
        LevelPart(float(level), tuple(rectangles.get(float(level), ())), *masks.get(index, (None, (0, 0))))
        for index, level in enumerate(levels.tolist())
    ]
    return BottomLevels(bottom.shape, tuple(parts))
