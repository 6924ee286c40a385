"""Shared search machinery of the heuristic placement policies.

Landing heights come from `landing.landing_height_map` (the paper's Eq. 1).
Coarse searches (HM at its own resolution) use max-pooled box heightmaps and
min-/max-pooled object heightmaps, which makes every coarse landing height an
upper bound of the exact one: a coarse-legal placement is legal at full
resolution, and its exact height is then computed locally.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np

from packing_planner.geometry.pooling import downsample_max
from packing_planner.geometry.landing import landing_height_map, landing_height_maps, legal_mask, may_be_legal
from packing_planner.geometry.object_heightmaps import OrientedHeightmaps
from packing_planner.policies.base import PlacementCandidates


@dataclass(frozen=True)
class LandingMaps:
    """Landing heights and legality of one orientation over the whole box."""

    heightmaps: OrientedHeightmaps
    landing: np.ndarray  # box-shaped, NaN outside the walls
    legal: np.ndarray  # bool, box-shaped


def landing_maps(box_heightmap: np.ndarray, heightmaps: OrientedHeightmaps, box_height: float) -> LandingMaps:
    """Full-resolution landing heights and the legality mask of one orientation."""
    landing = landing_height_map(box_heightmap, heightmaps.levels)
    return LandingMaps(heightmaps, landing, legal_mask(landing, heightmaps.height, box_height))


def all_landing_maps(
    box_heightmap: np.ndarray, heightmaps: Sequence[OrientedHeightmaps], box_height: float
) -> list[LandingMaps]:
    """landing_maps of every orientation, computed in parallel."""
    landings = landing_height_maps(box_heightmap, [oriented.levels for oriented in heightmaps])
    return [
        LandingMaps(oriented, landing, legal_mask(landing, oriented.height, box_height))
        for oriented, landing in zip(heightmaps, landings)
    ]


def local_landing_height(box_heightmap: np.ndarray, bottom: np.ndarray, corner: tuple[int, int]) -> float:
    """Exact landing height of one footprint whose pixel (0, 0) lies on box pixel `corner`."""
    i, j = corner
    h, w = bottom.shape
    patch = box_heightmap[i : i + h, j : j + w]
    if patch.shape != bottom.shape:
        raise ValueError(f"footprint at corner {corner} leaves the heightmap")
    return float(np.max(patch - bottom))


def footprint_sums(box_heightmap: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Centre-indexed sum of box heights under the footprint (NaN where it leaves the box)."""
    h, w = footprint.shape
    rows, cols = box_heightmap.shape
    out = np.full(box_heightmap.shape, np.nan, np.float32)
    if h > rows or w > cols:
        return out
    sums = cv2.filter2D(
        box_heightmap.astype(np.float32),
        cv2.CV_32F,
        footprint.astype(np.float32),
        anchor=(0, 0),
        borderType=cv2.BORDER_CONSTANT,
    )
    out[h // 2 : h // 2 + rows - h + 1, w // 2 : w // 2 + cols - w + 1] = sums[: rows - h + 1, : cols - w + 1]
    return out


@dataclass(frozen=True)
class CoarseCandidates:
    """Every coarse-legal (orientation, position) with its HM score, best first."""

    orientation: np.ndarray  # index into the heightmaps list
    row: np.ndarray  # coarse centre pixel
    col: np.ndarray
    z: np.ndarray  # coarse (upper-bound) landing height
    score: np.ndarray  # heightmap sum after placement (+ tie-break), lower is better
    top: np.ndarray  # the object's top height after placement (m)
    height_sum: np.ndarray  # coarse heightmap sum after placement, no tie-break (m summed over coarse pixels)


def hm_candidates(
    box_heightmap: np.ndarray,
    heightmaps: list[OrientedHeightmaps] | tuple[OrientedHeightmaps, ...],
    factor: int,
    box_height: float,
    tie_break: float,
    pixel_size: float,
) -> tuple[CoarseCandidates, list[tuple[np.ndarray, np.ndarray]]]:
    """HM scores (Wang & Hauser 2019) of all coarse-legal placements, sorted ascending.

    The score is the sum of the coarse heightmap after placement (metres summed
    over coarse pixels) plus `tie_break * (x + y + top)` with x, y the
    placement's centre and top the object's resulting top height, in metres:
    among equal sums (every orientation of a cuboid adds the same sum) it
    prefers low placements, then the bottom-left corner.
    Also returns the pooled heightmaps of every orientation.
    """
    coarse_box = downsample_max(box_heightmap, factor) if factor > 1 else box_heightmap
    coarse_px = pixel_size * factor
    rows, cols = coarse_box.shape
    grid_x = (np.arange(rows)[:, None] + 0.5) * coarse_px
    grid_y = (np.arange(cols)[None, :] + 0.5) * coarse_px
    bias = tie_break * (grid_x + grid_y)
    base = float(coarse_box.sum())
    pooled = [oriented.pooled(factor) if factor > 1 else oriented for oriented in heightmaps]
    parts = []
    for index, (oriented, coarse) in enumerate(zip(heightmaps, pooled)):
        top, bottom = coarse.top, coarse.bottom
        if not may_be_legal(coarse_box, bottom, oriented.height, box_height):
            continue  # over the lid everywhere: no landing map needed
        landing = landing_height_map(coarse_box, coarse.levels)  # small maps: threads would cost more
        legal = legal_mask(landing, oriented.height, box_height)
        if not legal.any():
            continue
        footprint = np.isfinite(bottom)
        covered = footprint_sums(coarse_box, footprint)
        top_height = landing + oriented.height
        height_sum = base + footprint.sum() * landing + float(top[footprint].sum()) - covered
        score = height_sum + bias + tie_break * top_height
        r, c = np.nonzero(legal)
        parts.append(
            (np.full(r.size, index), r, c, landing[r, c], score[r, c], top_height[r, c], height_sum[r, c])
        )
    if not parts:
        empty = np.zeros(0, np.int64)
        none = empty.astype(float)
        return CoarseCandidates(empty, empty, empty, none, none, none, none), pooled
    orientation, row, col, z, score, top_height, height_sum = (np.concatenate(x) for x in zip(*parts))
    order = np.lexsort((col, row, orientation, score))
    return CoarseCandidates(
        orientation[order], row[order], col[order], z[order], score[order], top_height[order], height_sum[order]
    ), pooled


def full_resolution_candidates(
    candidates: CoarseCandidates,
    heightmaps: Sequence[OrientedHeightmaps],
    pooled: Sequence[OrientedHeightmaps],
    factor: int,
) -> PlacementCandidates:
    """HM's ranked coarse candidates at box resolution (centre pixels as refine_coarse gives them).

    Scores are negated (higher is better), as in the PlacementChoice HM makes.
    """
    coarse_half = np.array([p.bottom.shape for p in pooled], dtype=np.int64).reshape(-1, 2) // 2
    full_half = np.array([o.bottom.shape for o in heightmaps], dtype=np.int64).reshape(-1, 2) // 2
    index = candidates.orientation.astype(np.int64)
    row = (candidates.row - coarse_half[index, 0]) * factor + full_half[index, 0]
    col = (candidates.col - coarse_half[index, 1]) * factor + full_half[index, 1]
    orientation_index = np.array([o.orientation.index for o in heightmaps], dtype=np.int64).reshape(-1)[index]
    return PlacementCandidates(orientation_index, row, col, -candidates.score)


def refine_coarse(
    box_heightmap: np.ndarray,
    oriented: OrientedHeightmaps,
    pooled_bottom: np.ndarray,
    coarse_row: int,
    coarse_col: int,
    factor: int,
) -> tuple[int, int, float]:
    """Full-resolution centre pixel and exact landing height of a coarse placement."""
    hc, wc = pooled_bottom.shape
    corner = ((coarse_row - hc // 2) * factor, (coarse_col - wc // 2) * factor)
    z = local_landing_height(box_heightmap, oriented.bottom, corner)
    h, w = oriented.bottom.shape
    return corner[0] + h // 2, corner[1] + w // 2, max(z, 0.0)
