"""The learned manager's input planes for one candidate object (numpy only; no torch here).

Per candidate, at the manager's working resolution (the box heightmap's pixels
grouped factor x factor): the box heightmap (block maximum), the object's six
principal views (packing_sim.object_views, stable pose) centred on a canvas of
the box's size at the box's pixel size, so sizes compare, and two "fit" maps:
for the stable pose as it is and turned a quarter about z, the volume a
placement with its footprint centre at each cell would add under the box
heightmap (Eq. 1's landing height, then the object's top surface) per unit of
the object's own volume (with a fit exponent p < 1, the bestfit teacher's
voids per unit of volume**p: sequence_teachers.weighted_ratio), clipped to
[0, FIT_CLIP] and divided by it, 1 where the placement is illegal. That is
the bestfit teacher's quantity for two of the orientations, cheaply at
coarse resolution (the worker's landing-height channel
plays the same part). Heights are divided by the box height: every plane lies
in [0, 1].
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from packing_sim.config import BoxSpec

from packing_planner.geometry.bottom_levels import BottomLevels, bottom_levels
from packing_planner.geometry.pooling import downsample_max, downsample_min
from packing_planner.geometry.landing import landing_height_map, legal_mask
from packing_planner.learning.student_inputs import canvas, working_shape
from packing_planner.policies.sequence_teachers import weighted_ratio

CHANNELS = ("box", "front", "rear", "left", "right", "top", "bottom", "fit", "fit_turned")
FIT_CHANNELS = (CHANNELS.index("fit"), CHANNELS.index("fit_turned"))
FIT_CLIP = 4.0  # added volume / object volume above this reads as "no fit"
BOTTOM_QUANTUM = 0.002  # m: bottoms floored to this step (few levels keep Eq. 1 fast; lower is conservative)
_TOP, _BOTTOM = 4, 5  # PRINCIPAL_VIEW_NAMES slots


def _stable_pose_surfaces(views: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(top, bottom) heightmaps of the stable pose from the top and bottom views, cropped to the footprint,
    heights above the lowest point (bottom +inf off the footprint), and the object's height."""
    top_view, bottom_view = views[_TOP], views[_BOTTOM]
    covered = (top_view > 0) | (bottom_view > 0)
    if not covered.any():
        raise ValueError("the object's top and bottom views are empty: no footprint")
    rows, cols = np.flatnonzero(covered.any(axis=1)), np.flatnonzero(covered.any(axis=0))
    window = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
    height = float(top_view.max())
    footprint = covered[window]
    top = np.where(footprint, top_view[window], 0.0).astype(np.float32)
    lifted = np.floor(np.maximum(height - bottom_view[window], 0.0) / BOTTOM_QUANTUM) * BOTTOM_QUANTUM
    bottom = np.where(footprint, lifted, np.inf).astype(np.float32)
    return top, bottom, height


@dataclass(frozen=True)
class FitShape:
    """One pose of an object at the manager's working resolution, as its fit map needs it (fixed per object)."""

    top: np.ndarray  # float32 block maximum of the top surface
    footprint: np.ndarray  # bool: cells the pose covers
    levels: BottomLevels  # block minimum of the bottom, split for Eq. 1
    height: float  # m
    volume: float  # box pixels x m: the object's volume at box resolution


def fit_shape(top: np.ndarray, bottom: np.ndarray, height: float, factor: int) -> FitShape:
    """A pose's FitShape from its top and bottom heightmaps (as _stable_pose_surfaces gives them)."""
    coarse_top, coarse_bottom = downsample_max(top, factor), downsample_min(bottom, factor)
    footprint = np.isfinite(coarse_bottom)
    volume = max(float(np.sum(top - np.where(np.isfinite(bottom), bottom, top))), 1e-9)
    return FitShape(coarse_top, footprint, bottom_levels(np.where(footprint, coarse_bottom, np.inf)), height, volume)


def fit_shapes(views: np.ndarray, factor: int) -> tuple[FitShape, FitShape]:
    """The stable pose's FitShapes, as it is and turned a quarter about z (the two fit maps)."""
    top, bottom, height = _stable_pose_surfaces(views)
    return fit_shape(top, bottom, height, factor), fit_shape(top.T, bottom.T, height, factor)


def fit_map(box_heightmap: np.ndarray, top: np.ndarray, bottom: np.ndarray, height: float, box: BoxSpec,
            factor: int, exponent: float = 1.0) -> np.ndarray:
    """float32 working_shape: added volume / object volume per footprint-centre cell (weighted as
    bestfit's ratio with volume exponent `exponent`), /FIT_CLIP; 1 if illegal."""
    coarse_box = downsample_max(box_heightmap, factor)
    return shape_fit_map(coarse_box, fit_shape(top, bottom, height, factor), box, factor, exponent)


def shape_fit_map(coarse_box: np.ndarray, shape: FitShape, box: BoxSpec, factor: int,
                  exponent: float = 1.0) -> np.ndarray:
    """fit_map from the box heightmap at working resolution (block maximum) and the pose's FitShape."""
    fit = np.ones(coarse_box.shape, np.float32)
    landing = landing_height_map(coarse_box, shape.levels)
    legal = legal_mask(landing, shape.height, box.height)
    if not legal.any():
        return fit
    foot_rows, foot_cols = shape.footprint.shape
    valid_rows, valid_cols = coarse_box.shape[0] - foot_rows + 1, coarse_box.shape[1] - foot_cols + 1
    under = cv2.filter2D(coarse_box, -1, shape.footprint.astype(np.float32), anchor=(0, 0),
                         borderType=cv2.BORDER_CONSTANT)[:valid_rows, :valid_cols]
    window = (slice(foot_rows // 2, foot_rows // 2 + valid_rows), slice(foot_cols // 2, foot_cols // 2 + valid_cols))
    area = float(shape.footprint.sum())
    added = area * landing[window] + float(shape.top[shape.footprint].sum()) - under
    ratio = weighted_ratio(added * factor**2 / shape.volume, shape.volume * box.pixel_size**2, exponent)
    fit[window] = np.where(legal[window], np.clip(ratio, 0.0, FIT_CLIP) / FIT_CLIP, 1.0)
    return fit


def view_planes(views: np.ndarray, box: BoxSpec, factor: int) -> np.ndarray:
    """float32 (6, *working_shape): the views centred on a box-sized canvas, pooled, / box height (per object)."""
    centred = np.stack([canvas(view, box.shape) for view in views])
    return np.clip(np.stack([downsample_max(view, factor) for view in centred]) / np.float32(box.height), 0.0, 1.0)


def state_planes(box_heightmap: np.ndarray, views: np.ndarray, box: BoxSpec, factor: int,
                 fit_exponent: float = 1.0, shapes: tuple[FitShape, FitShape] | None = None) -> np.ndarray:
    """float32 (3, *working_shape): the box plane and the two fit maps, which change with the box.

    shapes: fit_shapes(views, factor) when already computed (they do not change during an episode).
    """
    coarse_box = downsample_max(box_heightmap, factor)
    fits = [shape_fit_map(coarse_box, shape, box, factor, fit_exponent)
            for shape in (fit_shapes(views, factor) if shapes is None else shapes)]
    box_plane = np.clip(coarse_box / np.float32(box.height), 0.0, 1.0)
    return np.stack([box_plane, *fits]).astype(np.float32)


def assemble(state: np.ndarray, objects: np.ndarray) -> np.ndarray:
    """One candidate's planes in CHANNELS order from its state_planes and view_planes."""
    return np.concatenate([state[:1], objects, state[1:]])


def candidate_planes(box_heightmap: np.ndarray, views: np.ndarray, box: BoxSpec, factor: int,
                     object_planes: np.ndarray | None = None) -> np.ndarray:
    """float32 (len(CHANNELS), *working_shape) planes of one candidate; views: (6, n, n) metres.

    object_planes: view_planes(views, ...) when already computed (they do not change during an episode).
    """
    state = state_planes(box_heightmap, views, box, factor)
    planes = assemble(state, view_planes(views, box, factor) if object_planes is None else object_planes)
    if planes.shape[1:] != working_shape(box, factor):
        raise ValueError(f"planes of shape {planes.shape[1:]} for a working shape {working_shape(box, factor)}")
    return planes.astype(np.float32)
