"""Training samples for the learned worker from teacher-labelled shards (see labelling.py).

A sample is one labelled state: the input planes of every orientation the
teacher tried there, which plane and which cell each tried candidate scores
at, and the target distribution softmax(teacher score / temperature) over the
candidates. Planes are built once per state and kept in memory as float16;
the square box gives 8 free symmetries (4 rotations x mirror), applied to the
planes and the candidate cells together.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Sequence

import numpy as np

from packing_sim.object_model import ObjectInstance, ObjectModel
from packing_sim.object_sets import with_collision

from packing_planner.geometry.landing import landing_height_map
from packing_planner.geometry.object_heightmaps import OrientedHeightmaps, instance_heightmaps
from packing_planner.learning.label_shards import LabelDataError, ShardStates
from packing_planner.learning.student_inputs import CHANNELS, orientation_planes, working_shape
from packing_planner.policies.physics_teachers import UNSTABLE_PENALTY
from packing_planner.settings import PackingConfig

SYMMETRIES = 8  # k in 0..7: rotate k % 4 quarter turns, then mirror the columns when k >= 4


@dataclass(frozen=True)
class WorkerSample:
    """One state: planes (k, C, h, w), per candidate its plane index and (row, col) cell, the target."""

    planes: np.ndarray
    plane: np.ndarray  # (n,) int
    cell: np.ndarray  # (n, 2) int, at working resolution
    target: np.ndarray  # (n,) float32, sums to 1
    case_seed: int
    stable: np.ndarray  # (n,) float32: 1 where the candidate settled stable in the teacher's trial


def transform(sample: WorkerSample, symmetry: int) -> WorkerSample:
    """The sample under one of the 8 symmetries of the square (planes and cells together)."""
    planes, (rows, cols) = sample.planes, sample.planes.shape[-2:]
    if rows != cols:
        raise ValueError(f"symmetries need square planes, got {rows}x{cols}")
    r, c = sample.cell[:, 0].copy(), sample.cell[:, 1].copy()
    for _ in range(symmetry % 4):  # np.rot90: new[i, j] = old[j, n - 1 - i]
        planes = np.rot90(planes, 1, axes=(-2, -1))
        r, c = cols - 1 - c, r
    if symmetry >= 4:
        planes = planes[..., ::-1]
        c = cols - 1 - c
    return WorkerSample(np.ascontiguousarray(planes), sample.plane, np.stack([r, c], axis=1), sample.target,
                        sample.case_seed, sample.stable)


class LabelledStates(ShardStates):
    """Every labelled placement state of some shards, as WorkerSamples built on first use."""

    def __init__(
        self, paths: Sequence[Path], config: PackingConfig, models: Sequence[ObjectModel], factor: int,
        temperature: float, channels: tuple[str, ...] = CHANNELS,
    ) -> None:
        self.channels = channels  # the input planes built (student_inputs)
        self.object_heightmaps = lru_cache(maxsize=512)(self._object_heightmaps)  # (name, scale) -> per orientation
        super().__init__(paths, config, models, factor, temperature)

    def sample(self, index: int, symmetry: int = 0) -> WorkerSample:
        """State `index` under `symmetry` (planes as float32)."""
        built = self.built(index)
        sample = WorkerSample(built.planes.astype(np.float32), built.plane, built.cell, built.target,
                              built.case_seed, built.stable)
        return transform(sample, symmetry) if symmetry else sample

    def _object_heightmaps(self, name: str, scale: float) -> list[OrientedHeightmaps]:
        model = self._models[name]
        if self.config.heightmaps.object_geometry == "collision" and not model.collision_path:
            model = self._models[name] = with_collision([model], self.config)[0]  # cached decomposition
        return instance_heightmaps(ObjectInstance(0, model, scale), self.config)

    def _build(self, index: int) -> WorkerSample:
        a, i = self._row(index)
        box = self.config.box
        box_heightmap = a["box_heightmap"][i].astype(np.float32)
        by_index = {o.orientation.index: o for o in self.object_heightmaps(str(a["object_name"][i]), float(a["scale"][i]))}
        tried = np.isfinite(a["score"][i])
        orientations = a["orientation_index"][i][tried].astype(int)
        order = sorted(set(orientations.tolist()))
        missing = [k for k in order if k not in by_index]
        if missing:
            raise LabelDataError(f"{self.where(index)}: orientations {missing} are not in the object's set (config differs)")
        planes = np.stack([
            orientation_planes(box_heightmap, by_index[k], landing_height_map(box_heightmap, by_index[k].levels),
                               box, self.factor, self.channels)
            for k in order
        ]).astype(np.float16)
        scores = a["score"][i][tried].astype(np.float64)
        cell = np.stack([a["row"][i][tried] // self.factor, a["col"][i][tried] // self.factor], axis=1).astype(int)
        shape = working_shape(box, self.factor)
        cell = np.minimum(cell, np.array(shape) - 1)
        return WorkerSample(planes, np.searchsorted(order, orientations), cell, self.target(index),
                            int(a["case_seed"]), (scores > -UNSTABLE_PENALTY / 2).astype(np.float32))

    def teacher_scores(self, index: int) -> np.ndarray:
        """The teacher's scores of state `index`'s tried candidates, in HM's order (higher is better)."""
        a, i = self._row(index)
        return a["score"][i][np.isfinite(a["score"][i])].astype(np.float64)

    def target(self, index: int) -> np.ndarray:
        """State `index`'s target over its tried candidates (in HM's order), without building its planes."""
        scores = self.teacher_scores(index)
        weights = np.exp((scores - scores.max()) / self.temperature)
        return (weights / weights.sum()).astype(np.float32)
