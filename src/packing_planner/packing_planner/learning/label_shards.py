"""Label shards (one npz per labelled case, see labelling.py) as one indexed list of states.

`ShardStates` is what the worker's and the manager's training data share: it
reads shards, checks that the pool has their objects, indexes their states in
the order added, and keeps each state's built sample until told to forget it.
Subclasses say whose labels they read (a worker's or a manager's: a shard of
the other kind is refused) and build the samples.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from packing_sim.object_model import ObjectModel

from packing_planner.settings import PackingConfig


class LabelDataError(ValueError):
    """Label shards are missing, empty or name objects the pool does not have."""


def shard_paths(labels: str | Path) -> list[Path]:
    """The case shards of a label folder (OUT/<key>) or of every key folder under it, sorted."""
    folder = Path(labels)
    paths = sorted(folder.glob("case*.npz")) or sorted(folder.glob("*/case*.npz"))
    if not paths:
        raise LabelDataError(f"no label shards (case*.npz) in {folder} or its subfolders; run `packing label` first")
    return paths


TEACHER_OF = {"worker": "placement", "manager": "sequence"}  # which teacher writes each kind of labels


def label_kind(arrays: dict[str, np.ndarray]) -> str:
    """Whose labels a shard's arrays hold: "manager" (a sequence teacher's, per slot) or "worker"."""
    return "manager" if "chosen" in arrays else "worker"


class ShardStates:
    """Every labelled state of some shards; samples built on first use (by the subclass's `_build`)."""

    TAKEN = "taken"  # the array holding each state's action, by its position among the candidates or slots
    KIND = "worker"  # whose labels these states are (label_kind)

    def __init__(self, paths: Sequence[Path], config: PackingConfig, models: Sequence[ObjectModel], factor: int,
                 temperature: float) -> None:
        self.config, self.factor, self.temperature = config, factor, temperature
        self._models = {model.name: model for model in models}
        self._states: list[tuple[int, int]] = []  # (shard, state in the shard)
        self._arrays: list[dict[str, np.ndarray]] = []
        self._paths: list[Path] = []
        self._built: dict[int, Any] = {}
        for path in paths:
            self.add(path)
        if paths and not self._states:
            raise LabelDataError(f"the label shards ({len(paths)}) hold no {self.KIND} states")

    def _count(self, path: Path, arrays: dict[str, np.ndarray]) -> int:
        """How many states the shard holds; raises LabelDataError for a shard of the other kind."""
        count = int(arrays["reward"].shape[0])  # one reward row per state, in both kinds
        kind = label_kind(arrays)
        if count and kind != self.KIND:
            raise LabelDataError(f"{path} holds {kind} labels, not {self.KIND} labels "
                                 f"(label with a {TEACHER_OF[self.KIND]} teacher)")
        return count

    def add(self, path: Path) -> list[int]:
        """The states of one more shard; their indices."""
        with np.load(path) as data:
            arrays = {key: data[key] for key in data.files}
        count = self._count(path, arrays)
        if count == 0:
            return []
        names = arrays["object_name"]
        unknown = sorted(set(names[names != ""]) - set(self._models))
        if unknown:
            raise LabelDataError(f"{path} names objects the pool does not have: {', '.join(unknown[:5])}")
        self._arrays.append(arrays)
        self._paths.append(Path(path))
        first = len(self._states)
        self._states += [(len(self._arrays) - 1, i) for i in range(count)]
        return list(range(first, len(self._states)))

    def forget(self, indices: Sequence[int]) -> None:
        """Drop the built samples of these states (they are rebuilt if sampled again)."""
        for index in indices:
            self._built.pop(index, None)

    def _row(self, index: int) -> tuple[dict[str, np.ndarray], int]:
        """The arrays of state `index`'s shard and its position in them."""
        shard, i = self._states[index]
        return self._arrays[shard], i

    def where(self, index: int) -> str:
        """State `index` as its shard and position, for error messages."""
        shard, i = self._states[index]
        return f"{self._paths[shard]} state {i}"

    def taken(self, index: int) -> int:
        """The action of state `index` (a rollout's or the teacher's), by its position."""
        arrays, i = self._row(index)
        return int(arrays[self.TAKEN][i])

    def reward(self, index: int) -> float:
        """The step's dJ."""
        arrays, i = self._row(index)
        return float(arrays["reward"][i][3])

    def case_seed(self, index: int) -> int:
        """The training seed of the case state `index` comes from."""
        arrays, _ = self._row(index)
        return int(arrays["case_seed"])

    def __len__(self) -> int:
        return len(self._states)

    def built(self, index: int) -> Any:
        """State `index`'s sample, built once."""
        if index not in self._built:
            self._built[index] = self._build(index)
        return self._built[index]

    def _build(self, index: int) -> Any:
        raise NotImplementedError
