"""Replay buffers for Q-learning: rollout episodes as label shards, their steps as transitions.

A rollout episode is recorded by the labelling recorders (learning.labelling:
the state, the candidates or slots scored there, the one taken and the step's
reward terms) and written as one shard, so a stopped run's buffer is rebuilt
from its shards. The buffer keeps the last `capacity` episodes over a
LabelledStates (the worker's candidates) or LabelledSequenceStates (the
manager's slots), which build a state's planes on first use. A transition is a
step and the next decision of the same episode (none after the last one).
"""
from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, Sequence


class RolloutStates(Protocol):
    """What the buffer needs of LabelledStates / LabelledSequenceStates."""

    def add(self, path: Path) -> list[int]: ...

    def forget(self, indices: Sequence[int]) -> None: ...

    def sample(self, index: int, *symmetry: int) -> Any: ...

    def taken(self, index: int) -> int: ...

    def reward(self, index: int) -> float: ...


@dataclass(frozen=True)
class Transition:
    """A sampled transition: the state's sample, the action taken, its dJ, the next state's sample."""

    sample: Any  # WorkerSample or ManagerSample
    taken: int  # candidate / slot index within the sample
    reward: float
    next_sample: Any | None  # None: the episode's last decision


class ReplayBuffer:
    """The steps of the last `capacity` rollout episodes as transitions."""

    def __init__(self, states: RolloutStates, capacity: int) -> None:
        self.states, self.capacity = states, capacity
        self._episodes: OrderedDict[int, list[int]] = OrderedDict()
        self._next: dict[int, int] = {}

    def add(self, episode: int, path: Path) -> None:
        """Episode `episode`'s shard joins the buffer; the oldest episode leaves when it is full."""
        indices = self.states.add(path)
        self._episodes[episode] = indices
        self._next.update(zip(indices[:-1], indices[1:]))
        while len(self._episodes) > self.capacity:
            _, gone = self._episodes.popitem(last=False)
            self.states.forget(gone)
            for index in gone:
                self._next.pop(index, None)

    def steps(self) -> list[int]:
        """State indices of every step in the buffer, oldest episode first."""
        return [index for indices in self._episodes.values() for index in indices]

    def __len__(self) -> int:
        return sum(len(indices) for indices in self._episodes.values())

    def transition(self, index: int, *symmetry: int) -> Transition:
        """Step `index` (under a symmetry of the box, for worker states) and its successor."""
        following = self._next.get(index)
        return Transition(self.states.sample(index, *symmetry), self.states.taken(index), self.states.reward(index),
                          None if following is None else self.states.sample(following, *symmetry))
