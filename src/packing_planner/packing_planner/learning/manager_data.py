"""Training samples for the learned manager from sequence-teacher shards (see labelling.py).

A sample is one labelled state: the planes of each of its top-K candidate
objects (manager_inputs), their slot ranks, which slots hold an object, and
the target distribution softmax(teacher score / temperature) over the slots
the teacher scored (0 elsewhere). The box and fit planes are built once per
state and kept as float16; the view planes once per (object, scale). No
symmetry augmentation: turning the box would also permute and flip the side
views, and the fit maps already cover a quarter turn.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from packing_sim.object_model import ObjectInstance, ObjectModel
from packing_sim.object_views import square_principal_views

from packing_planner.learning.manager_inputs import CHANNELS, assemble, state_planes, view_planes
from packing_planner.learning.label_shards import ShardStates
from packing_planner.settings import PackingConfig


@dataclass(frozen=True)
class ManagerSample:
    """One state: planes (K, C, h, w), slot ranks (K,), valid slots (K,), target (K,) summing to 1."""

    planes: np.ndarray
    rank: np.ndarray
    valid: np.ndarray
    target: np.ndarray
    case_seed: int


def slot_ranks(slots: int, top_k: int) -> np.ndarray:
    """float32 (slots,): slot k's rank by bounding-box volume among top_k candidates, k / (top_k - 1)."""
    return (np.arange(slots) / max(max(top_k, slots) - 1, 1)).astype(np.float32)


def teacher_target(scores: np.ndarray, temperature: float) -> np.ndarray:
    """softmax(score / temperature) over the finite scores, 0 elsewhere (all 0 when none is finite)."""
    finite = np.isfinite(scores)
    target = np.zeros(scores.shape, np.float32)
    if not finite.any():
        return target
    weights = np.exp((scores[finite] - scores[finite].max()) / temperature)
    target[finite] = weights / weights.sum()
    return target


class LabelledSequenceStates(ShardStates):
    """Every labelled manager state of some shards, as ManagerSamples built on first use."""

    TAKEN = "chosen"
    KIND = "manager"

    def __init__(self, paths: Sequence[Path], config: PackingConfig, models: Sequence[ObjectModel], factor: int,
                 temperature: float, fit_exponent: float = 1.0) -> None:
        self._views: dict[tuple[str, float], tuple[np.ndarray, np.ndarray]] = {}
        self.fit_exponent = fit_exponent  # of the fit maps (manager_inputs.fit_map)
        super().__init__(paths, config, models, factor, temperature)

    def sample(self, index: int) -> ManagerSample:
        """State `index` (planes as float32)."""
        built = self.built(index)
        return ManagerSample(built.planes.astype(np.float32), built.rank, built.valid, built.target, built.case_seed)

    def _object(self, name: str, scale: float) -> tuple[np.ndarray, np.ndarray]:
        """(views, view planes) of one scaled object, computed once."""
        key = (name, scale)
        if key not in self._views:
            mesh = ObjectInstance(0, self._models[name], scale).scaled_mesh()
            views = square_principal_views(mesh, self.config.box.pixel_size)
            self._views[key] = views, view_planes(views, self.config.box, self.factor).astype(np.float16)
        return self._views[key]

    def _build(self, index: int) -> ManagerSample:
        a, i = self._row(index)
        box = self.config.box
        box_heightmap = a["box_heightmap"][i].astype(np.float32)
        names, scales = a["object_name"][i], a["scale"][i]
        slots = names.size
        valid = names != ""
        planes = None
        for k in np.flatnonzero(valid):
            views, objects = self._object(str(names[k]), float(scales[k]))
            state = state_planes(box_heightmap, views, box, self.factor, self.fit_exponent).astype(np.float16)
            if planes is None:
                planes = np.zeros((slots, len(CHANNELS), *state.shape[1:]), np.float16)
            planes[k] = assemble(state, objects)
        target = teacher_target(a["score"][i], self.temperature)
        return ManagerSample(planes, slot_ranks(slots, self.config.top_k), valid, target,
                             int(a["case_seed"]))
