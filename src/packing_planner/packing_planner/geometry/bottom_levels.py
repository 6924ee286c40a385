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
from functools import cached_property, lru_cache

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
    """A bottom heightmap as flat dilation kernels, each at one level: the rectangles, then one residual
    mask per level that has one (lowest level first within each)."""

    shape: tuple[int, int]
    kernels: tuple[tuple[int, int, np.ndarray, float], ...]  # (row, col, flat uint8 kernel, level)
    rectangle_count: int  # the first kernels are rectangles

    @cached_property
    def parts(self) -> tuple[LevelPart, ...]:
        """The kernels grouped by level, lowest first."""
        rectangles: dict[float, list[tuple[int, int, int, int]]] = {}
        for row, col, kernel, level in self.kernels[: self.rectangle_count]:
            rectangles.setdefault(level, []).append((row, col, *kernel.shape))
        masks = {level: (kernel, (row, col)) for row, col, kernel, level in self.kernels[self.rectangle_count :]}
        return tuple(LevelPart(level, tuple(rectangles.get(level, ())), *masks.get(level, (None, (0, 0))))
                     for level in sorted(rectangles.keys() | masks.keys()))


@lru_cache(maxsize=4096)
def _ones(rows: int, cols: int) -> np.ndarray:
    """A read-only flat rectangular kernel (shared: many objects have rectangles of one size)."""
    kernel = np.ones((rows, cols), np.uint8)
    kernel.flags.writeable = False
    return kernel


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
    rows, cols = np.nonzero(np.isfinite(bottom))  # row-major, so a stable sort by level keeps rows, then columns
    values = bottom[rows, cols]
    order = np.argsort(values, kind="stable")
    rows, cols, values = rows[order], cols[order], values[order]
    new_level = np.empty(rows.size, bool)
    new_level[0], new_level[1:] = True, values[1:] != values[:-1]
    level_of = np.cumsum(new_level) - 1

    # runs: consecutive pixels of one row at one level
    run_start = new_level.copy()
    run_start[1:] |= (rows[1:] != rows[:-1]) | (cols[1:] != cols[:-1] + 1)
    starts = np.flatnonzero(run_start)
    ends = np.append(starts[1:], rows.size)
    run_level, run_row = level_of[starts], rows[starts]
    run_col0, run_col1 = cols[starts], cols[ends - 1] + 1

    # stacks: runs of one level with the same columns on consecutive rows (one sort key: level, columns, row)
    span_rows, span_cols = bottom.shape[0], bottom.shape[1] + 1
    key = ((run_level * span_cols + run_col0) * span_cols + run_col1) * span_rows + run_row
    by_stack = np.argsort(key)
    stack_start = np.ones(by_stack.size, bool)
    lv, r, c0, c1 = run_level[by_stack], run_row[by_stack], run_col0[by_stack], run_col1[by_stack]
    stack_start[1:] = (lv[1:] != lv[:-1]) | (c0[1:] != c0[:-1]) | (c1[1:] != c1[:-1]) | (r[1:] != r[:-1] + 1)
    first = np.flatnonzero(stack_start)
    heights = np.diff(np.append(first, by_stack.size))
    widths = c1[first] - c0[first]
    rectangle = (heights >= RECTANGLE_MIN_ROWS) & (heights * widths >= RECTANGLE_MIN_PIXELS)
    level_values = values[new_level].tolist()

    at = first[rectangle]  # each rectangle's first run, in stack order
    kernels = [(top, left, _ones(height, width), level_values[level]) for top, left, height, width, level in zip(
        r[at].tolist(), c0[at].tolist(), heights[rectangle].tolist(), widths[rectangle].tolist(), lv[at].tolist())]
    rectangle_count = len(kernels)
    in_rectangle = np.zeros(rows.size, bool)
    if rectangle_count:  # pixels of the rectangles' runs (disjoint intervals of the sorted pixels)
        runs = by_stack[np.repeat(rectangle, heights)]
        marks = np.zeros(rows.size + 1, np.int32)
        marks[starts[runs]] += 1
        marks[ends[runs]] -= 1
        in_rectangle = np.cumsum(marks[:-1]) > 0

    # the residual pixels, grouped by level (the pixels are sorted by level): each group's bounding box is
    # its mask, all masks carved out of one buffer
    residual = np.flatnonzero(~in_rectangle)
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
        kernels += [(top, left, buffer[start : start + height * width].reshape(height, width), level_values[index])
                    for index, top, left, height, width, start in zip(
                        residual_level[group].tolist(), row0.tolist(), col0.tolist(), mask_rows.tolist(),
                        mask_cols.tolist(), offset.tolist())]
    return BottomLevels(bottom.shape, tuple(kernels), rectangle_count)
