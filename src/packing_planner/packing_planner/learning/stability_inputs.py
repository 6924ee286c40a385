"""The stability critic's input: one planned placement on the box heightmap, as planes at its working resolution.

Box frame, rows along x, columns along y (as the box heightmap). Channels:
- box: the box heightmap before the placement / box height;
- clearance: over the footprint, the gap between the object's bottom and the
  box surface below it (0: contact), clipped at CLEARANCE_SCALE and divided by
  it; 1 outside the footprint (block minimum: a block touches if one pixel does);
- footprint: 1 where the object covers a block;
- top: the object's planned upper surface / box height over the footprint;
- centre: 1 in the block under the object's centre of mass, times the centre's
  height / box height.
The critic sees a window of them centred on the footprint (centred_view), so
what it learns holds wherever the object goes; beyond the box the window
shows walls up to the lid.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from packing_sim.config import BoxSpec
from packing_sim.object_model import ObjectInstance

from packing_planner.geometry.object_heightmaps import OrientedHeightmaps
from packing_planner.geometry.pooling import downsample_max, downsample_min
from packing_planner.learning.worker_data import SYMMETRIES
from packing_planner.policies.base import PlacementPose
from packing_planner.policies.sequence_teachers import HeightmapLookup
from packing_planner.policies.state import PackingState
from packing_planner.settings import PackingConfig

CHANNELS = ("box", "clearance", "footprint", "top", "centre")
CLEARANCE_SCALE = 0.02  # m: a gap this large or larger reads as no support


def pose_placement(heightmaps: OrientedHeightmaps, position: np.ndarray, pixel_size: float
                   ) -> tuple[int, int, float]:
    """(corner row, corner column, z) of a placement from its pose (landing.placement_pose inverted)."""
    corner = (np.asarray(position[:2], dtype=np.float64) - heightmaps.origin_offset[:2]) / pixel_size
    return int(round(corner[0])), int(round(corner[1])), float(position[2] - heightmaps.origin_offset[2])


def placement_planes(box_heightmap: np.ndarray, heightmaps: OrientedHeightmaps, corner_row: int, corner_col: int,
                     z: float, box: BoxSpec, factor: int) -> np.ndarray:
    """float32 (len(CHANNELS), n, n): the footprint's pixel (0, 0) over box pixel (corner_row, corner_col), its
    lowest point at z (m)."""
    rows, cols = np.shape(box_heightmap)
    foot_rows, foot_cols = heightmaps.top.shape
    if corner_row < 0 or corner_col < 0 or corner_row + foot_rows > rows or corner_col + foot_cols > cols:
        raise ValueError(f"footprint of {foot_rows}x{foot_cols} pixels at corner ({corner_row}, {corner_col}) "
                         f"crosses the walls of a {rows}x{cols} box heightmap")
    window = (slice(corner_row, corner_row + foot_rows), slice(corner_col, corner_col + foot_cols))
    footprint = heightmaps.footprint
    gap = np.full((rows, cols), np.inf, dtype=np.float32)
    gap[window] = np.where(footprint, z + heightmaps.bottom - box_heightmap[window], np.inf)
    top = np.zeros((rows, cols), dtype=np.float32)
    top[window] = np.where(footprint, z + heightmaps.top, 0.0)
    pooled_gap = downsample_min(gap, factor)
    covered = np.isfinite(pooled_gap)
    clearance = np.where(covered, np.clip(pooled_gap, 0.0, CLEARANCE_SCALE) / CLEARANCE_SCALE, 1.0)
    centre = np.zeros_like(clearance)
    com_row = int(np.clip((corner_row + heightmaps.com_offset[0] / box.pixel_size) // factor, 0, centre.shape[0] - 1))
    com_col = int(np.clip((corner_col + heightmaps.com_offset[1] / box.pixel_size) // factor, 0, centre.shape[1] - 1))
    centre[com_row, com_col] = (z + heightmaps.com_offset[2]) / box.height
    planes = (downsample_max(box_heightmap, factor) / box.height, clearance, covered,
              downsample_max(top, factor) / box.height, centre)
    return np.stack(planes).astype(np.float32)


OUTSIDE = (1.0, 1.0, 0.0, 0.0, 0.0)  # per channel, what a view shows beyond the box: walls up to the lid


def centred_view(planes: np.ndarray, size: int) -> np.ndarray:
    """A (C, size, size) window of a placement's planes centred on its footprint; beyond the box: OUTSIDE."""
    covered = np.nonzero(planes[2] > 0)
    if covered[0].size == 0:
        raise ValueError("the placement planes hold no footprint")
    centre_row = (int(covered[0].min()) + int(covered[0].max())) // 2
    centre_col = (int(covered[1].min()) + int(covered[1].max())) // 2
    view = np.empty((planes.shape[0], size, size), dtype=planes.dtype)
    view[:] = np.asarray(OUTSIDE, dtype=planes.dtype)[:, None, None]
    first_row, first_col = centre_row - size // 2, centre_col - size // 2
    rows = slice(max(0, first_row), min(planes.shape[1], first_row + size))
    cols = slice(max(0, first_col), min(planes.shape[2], first_col + size))
    view[:, rows.start - first_row:rows.stop - first_row, cols.start - first_col:cols.stop - first_col] = \
        planes[:, rows, cols]
    return view


def symmetric(planes: np.ndarray, symmetry: int) -> np.ndarray:
    """One of the square box's SYMMETRIES (0: identity) of (..., n, n) planes; stability keeps under each."""
    if not 0 <= symmetry < SYMMETRIES:
        raise ValueError(f"symmetry must be in 0..{SYMMETRIES - 1}, got {symmetry}")
    turned = np.rot90(planes, symmetry % 4, axes=(-2, -1))
    return np.ascontiguousarray(turned[..., ::-1] if symmetry >= 4 else turned)


def decision_planes(state: PackingState, instance: ObjectInstance, decision: PlacementPose, orientation_index: int,
                    lookup: HeightmapLookup, config: PackingConfig, factor: int) -> np.ndarray:
    """The critic's planes of a decided placement of `instance` on the state's box heightmap."""
    maps: Sequence[OrientedHeightmaps] = lookup.of(state, instance, getattr(decision, "object_geometry", None))
    heightmaps = next(m for m in maps if m.orientation.index == orientation_index)
    corner_row, corner_col, z = pose_placement(heightmaps, decision.position, config.box.pixel_size)
    return placement_planes(state.box_heightmap, heightmaps, corner_row, corner_col, z, config.box, factor)
