"""The paper's packing metrics: compactness, pyramidality, stability and the objective J."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from packing_sim.config import BoxSpec

from packing_planner.settings import ObjectiveWeights, PackingConfig


def compactness(total_volume: float, box_heightmap: np.ndarray, box: BoxSpec) -> float:
    """C = packed volume / (box length x width x highest point); 0 for an empty box."""
    top_height = float(np.max(box_heightmap))
    if top_height <= 0:
        return 0.0
    return float(total_volume / (box.length * box.width * top_height))


def pyramidality(total_volume: float, box_heightmap: np.ndarray, box: BoxSpec) -> float:
    """P = packed volume / volume under the heightmap (sum x pixel area); 0 for an empty box.

    The pixel area is the box floor area over the heightmap's pixel count, so a
    downsampled heightmap gives the same units (px^2 at box.shape).
    """
    heights = np.asarray(box_heightmap, dtype=np.float64)
    pixel_area = box.length * box.width / heights.size
    projected_volume = float(heights.sum()) * pixel_area
    if projected_volume <= 0:
        return 0.0
    return float(total_volume / projected_volume)


def objective(
    compactness: float, pyramidality: float, stability: float, weights: ObjectiveWeights
) -> float:
    """J = alpha C + beta P + gamma S."""
    return weights.alpha * compactness + weights.beta * pyramidality + weights.gamma * stability


def stability_rate(stable_flags: Sequence[bool]) -> float:
    """Fraction of placements that stayed stable; 0.0 when nothing was placed (none shown)."""
    flags = list(stable_flags)
    if not flags:
        return 0.0
    return sum(bool(flag) for flag in flags) / len(flags)


@dataclass(frozen=True)
class ObjectiveTerms:
    """C, P, S and J of a box state."""

    compactness: float
    pyramidality: float
    stability: float  # share of the placements so far that stayed stable
    objective: float  # J = alpha C + beta P + gamma S


def objective_terms(
    packed_volume: float, box_heightmap: np.ndarray, stable_flags: Sequence[bool], config: PackingConfig
) -> ObjectiveTerms:
    """C and P from the packed volume (m^3) and the box heightmap, S from the placements' flags; J of them."""
    c = compactness(packed_volume, box_heightmap, config.box)
    p = pyramidality(packed_volume, box_heightmap, config.box)
    s = stability_rate(stable_flags)
    return ObjectiveTerms(c, p, s, objective(c, p, s, config.objective))
