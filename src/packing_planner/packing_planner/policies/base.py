"""The two policy interfaces every packing method is built from, and the action a placement keeps.

A sequence policy ranks the unpacked objects; the episode tries them in that
order and packs the first one the placement policy finds a legal placement for.
A placement policy picks an orientation and a position for one object.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, Sequence

import numpy as np

from packing_sim.object_model import ObjectInstance

from packing_planner.geometry.object_heightmaps import OrientedHeightmaps
from packing_planner.policies.state import PackingState

if TYPE_CHECKING:
    from packing_sim.simulator import PlacementOutcome


class SequencePolicyError(RuntimeError):
    """A sequence policy broke its contract (ranked none of the remaining objects)."""


@dataclass(frozen=True)
class PlacementCandidates:
    """The (orientation, position) candidates a placement was chosen from, best first (parallel arrays)."""

    orientation_index: np.ndarray  # int, index into the configured orientation set
    row: np.ndarray  # int, footprint centre pixel at box resolution (rows = x)
    col: np.ndarray  # int, footprint centre pixel at box resolution (columns = y)
    score: np.ndarray  # float, the policy's score of each candidate (higher is better)

    def __len__(self) -> int:
        return int(self.score.size)


@dataclass(frozen=True)
class PlacementAction:
    """A placement policy's action in heightmap terms: what a replay buffer stores."""

    orientation_index: int  # index into the configured orientation set
    row: int  # footprint centre pixel (rows = x)
    col: int  # footprint centre pixel (columns = y)
    candidates: PlacementCandidates | None = None  # what it was chosen from; None: no ranked set (random, PackIt)


@dataclass(frozen=True)
class PlacementChoice:
    """A placement in heightmap terms; see landing.placement_pose for the pose."""

    heightmaps: OrientedHeightmaps  # the chosen orientation's heightmaps
    row: int  # footprint centre pixel (rows = x)
    col: int  # footprint centre pixel (columns = y)
    z: float  # height of the object's lowest point above the box floor (m)
    score: float  # the policy's own score of this choice (higher is better)
    candidates: PlacementCandidates | None = None  # the ranked set it came from, when the policy has one

    @property
    def action(self) -> PlacementAction:
        return PlacementAction(self.heightmaps.orientation.index, int(self.row), int(self.col), self.candidates)


class SequencePolicy(Protocol):
    """Ranks objects of state.remaining (at least one), most preferred first.

    A heuristic ranks every remaining object; a learned manager may rank only
    state.candidates (the top-K by bounding-box volume, with their views).
    """

    name: str

    def rank(self, state: PackingState) -> list[ObjectInstance]: ...


class PlacementPolicy(Protocol):
    """Chooses a legal placement for one object, or None when there is none."""

    name: str

    def choose(
        self, box_heightmap: np.ndarray, heightmaps: Sequence[OrientedHeightmaps]
    ) -> PlacementChoice | None: ...


class PlacementTrials(Protocol):
    """Tries a placement in physics without keeping it (PackingSimulator.try_place)."""

    def try_place(
        self, instance: ObjectInstance, position: np.ndarray, quaternion: Sequence[float]
    ) -> tuple[PlacementOutcome, np.ndarray]: ...


class PlacementPose(Protocol):
    """A decided pose (box frame, canonical origin): evaluation.episode.PlacementDecision."""

    position: np.ndarray
    quaternion: Sequence[float]


class PlacementDecider(Protocol):
    """The episode's placement of one object on the current box heightmap: a pose, or None (nowhere legal).

    evaluation.episode's placers; within one decision each object is decided
    once, so a placement tried in physics is the one then made.
    """

    def decide(self, box_heightmap: np.ndarray, instance: ObjectInstance) -> PlacementPose | None: ...


class TrialSequencePolicy(Protocol):
    """A sequence policy that checks objects in the simulator: the episode's placements of them, tried."""

    name: str

    def rank_with_trials(
        self, state: PackingState, trials: PlacementTrials, placer: PlacementDecider
    ) -> list[ObjectInstance]: ...


class TrialPlacementPolicy(Protocol):
    """A placement policy that checks its candidates in the simulator (a teacher; in-process only)."""

    name: str

    def choose_with_trials(
        self,
        box_heightmap: np.ndarray,
        heightmaps: Sequence[OrientedHeightmaps],
        instance: ObjectInstance,
        trials: PlacementTrials,
    ) -> PlacementChoice | None: ...
