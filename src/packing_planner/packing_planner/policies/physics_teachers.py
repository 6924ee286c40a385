"""Teachers for the learned worker: HM's best candidates checked in the simulator.

Both walk HM's ranking (all orientations, HM's resolution, exact landing
height at box resolution) and try at most `heuristics.teacher_candidates` of
them in physics (PackingSimulator.try_place: settle, scan, undo):

- `hm-check`: the first candidate, in HM's order, that settles stable;
- `hm-settled`: among the stable ones, the lowest heightmap sum *after
  settling* (HM's objective measured on the outcome), bottom-left tie-break.

When none of the tried candidates is stable both fall back to HM's own choice;
a trial that fails in the engine counts as unstable. They need a simulator
that can try placements (in-process, or over ROS sim_node's
packing/try_placement in the plan's scene), and cost one settle per tried
candidate. The action keeps the tried candidates with
the teacher's scores (higher is better, the choice first in score order):
what a student is distilled from.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from packing_sim.config import BoxSpec
from packing_sim.object_model import MeshError, ObjectInstance
from packing_sim.simulator import PlacementOutcome, SimulationError

from packing_planner.geometry.landing import placement_pose
from packing_planner.geometry.object_heightmaps import OrientedHeightmaps
from packing_planner.policies.base import PlacementCandidates, PlacementChoice, PlacementTrials
from packing_planner.policies.placement import HeightmapMinimization
from packing_planner.settings import HeuristicConfig


UNSTABLE_PENALTY = 1.0  # an unstable trial scores below -1, under every stable one (those are > -0.1)


def try_pose(
    trials: PlacementTrials, instance: ObjectInstance, position: np.ndarray, quaternion: Sequence[float]
) -> tuple[PlacementOutcome, np.ndarray] | None:
    """A placement tried in physics: its outcome and the box after it; None when the trial fails in the engine.

    Every physics teacher counts a trial that fails as unstable.
    """
    try:
        return trials.try_place(instance, position, quaternion)
    except (MeshError, SimulationError):
        return None


def try_choice(
    trials: PlacementTrials, instance: ObjectInstance, choice: PlacementChoice, pixel_size: float
) -> tuple[PlacementOutcome, np.ndarray] | None:
    """try_pose of an HM choice."""
    position, quaternion = placement_pose(choice.heightmaps, choice.row, choice.col, choice.z, pixel_size)
    return try_pose(trials, instance, position, quaternion)


@dataclass(frozen=True)
class _Trial:
    choice: PlacementChoice  # score: HM's (minus its heightmap-sum objective)
    stable: bool
    settled_sum: float  # m^3 under the box heightmap after settling


class _PhysicsCheckedHM(HeightmapMinimization):
    """HM's top candidates tried in physics; subclasses pick among the trials."""

    def __init__(self, box: BoxSpec, heuristics: HeuristicConfig) -> None:
        super().__init__(box, heuristics)
        if heuristics.teacher_candidates < 1:
            raise ValueError(f"heuristics.teacher_candidates must be at least 1, got {heuristics.teacher_candidates}")

    def choose(self, box_heightmap: np.ndarray, heightmaps: Sequence[OrientedHeightmaps]) -> PlacementChoice | None:
        raise TypeError(f"placement policy {self.name!r} checks candidates in the simulator: use choose_with_trials")

    def choose_with_trials(
        self,
        box_heightmap: np.ndarray,
        heightmaps: Sequence[OrientedHeightmaps],
        instance: ObjectInstance,
        trials: PlacementTrials,
    ) -> PlacementChoice | None:
        candidates, pooled = self._candidates(box_heightmap, heightmaps)
        if candidates.score.size == 0:
            return None
        pixel_area = self._box.pixel_size**2
        tried = []
        for k in range(min(self._heuristics.teacher_candidates, candidates.score.size)):
            choice = self._refine(box_heightmap, heightmaps, pooled, candidates, k)
            trial = try_choice(trials, instance, choice, self._box.pixel_size)
            if trial is None:
                tried.append(_Trial(choice, False, math.inf))
                continue
            outcome, settled = trial
            tried.append(_Trial(choice, bool(outcome.stable), float(np.sum(settled, dtype=np.float64)) * pixel_area))
            if self._done(tried):
                break
        scores = np.array([self._score(trial, rank) for rank, trial in enumerate(tried)])
        best = tried[int(np.argmax(scores))].choice
        tried_set = PlacementCandidates(
            np.array([t.choice.heightmaps.orientation.index for t in tried], dtype=np.int64),
            np.array([t.choice.row for t in tried], dtype=np.int64),
            np.array([t.choice.col for t in tried], dtype=np.int64),
            scores,
        )
        return replace(best, score=float(scores.max()), candidates=tried_set)

    def _done(self, tried: list[_Trial]) -> bool:
        return False

    def _score(self, trial: _Trial, rank: int) -> float:
        raise NotImplementedError


class CheckedHM(_PhysicsCheckedHM):
    """HM's first candidate that settles stable in the simulator (teacher `hm-check`)."""

    name = "hm-check"

    def _done(self, tried: list[_Trial]) -> bool:
        return tried[-1].stable

    def _score(self, trial: _Trial, rank: int) -> float:
        """0 for the stable one (the last tried), unstable ones below in HM's order (HM's choice when none is)."""
        return 0.0 if trial.stable else -UNSTABLE_PENALTY - 1e-3 * rank


class SettledHM(_PhysicsCheckedHM):
    """The stable candidate with the lowest settled heightmap sum, bottom-left first (teacher `hm-settled`)."""

    name = "hm-settled"

    def _score(self, trial: _Trial, rank: int) -> float:
        """Minus the settled sum and HM's tie-break; unstable ones below, in HM's order (HM's choice first)."""
        if not trial.stable:
            return -UNSTABLE_PENALTY - 1e-3 * rank
        tie = self._heuristics.hm_tie_break * self._box.pixel_size
        return -(trial.settled_sum + tie * (trial.choice.row + trial.choice.col))
