"""Heuristic sequence policies: random, bounding-box volume, mesh volume."""
from __future__ import annotations

import numpy as np

from packing_sim.object_model import ObjectInstance

from packing_planner.policies.state import PackingState, top_k_by_bbox


class RandomSequence:
    """Uniformly random order (the paper's Random baseline)."""

    name = "random"

    def __init__(self, seed: int = 0) -> None:
        self._rng = np.random.default_rng(seed)

    def rank(self, state: PackingState) -> list[ObjectInstance]:
        order = self._rng.permutation(len(state.remaining))
        return [state.remaining[i] for i in order]


class BoundingBoxSequence:
    """Largest bounding-box volume first (the paper's B-Box Seq); ties by instance id."""

    name = "bbox"

    def rank(self, state: PackingState) -> list[ObjectInstance]:
        return top_k_by_bbox(state.remaining, None)


class VolumeSequence:
    """Largest mesh volume first (PackIt's heuristic order); ties by instance id."""

    name = "volume"

    def rank(self, state: PackingState) -> list[ObjectInstance]:
        return sorted(state.remaining, key=lambda obj: (-obj.volume, obj.instance_id))
