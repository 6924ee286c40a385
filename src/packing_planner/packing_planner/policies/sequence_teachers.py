"""Sequence teachers for the learned manager: objects ranked by how well HM can fit them now.

`bestfit`: among the `heuristics.bestfit_candidates` remaining objects with the
largest bounding-box volume (`heuristics.bestfit_late_candidates` once the
mean box height reaches `bestfit_late_fill` of the box's, if that is set),
pack first the one whose best HM placement adds the least volume under the
box heightmap per unit of its own (mesh) volume: an object that fills a hole
scores near 1, one that leaves voids under or beside it more. With
`heuristics.bestfit_tolerance` t > 0, every ratio within a fraction t of the
best one counts as the best, and of those the object with the largest mesh
volume goes first (so near-ties go to the object that fills more of the box,
not to the smallest one that fits a hole as well). The others follow in
bounding-box order. With `heuristics.bestfit_volume_exponent` p < 1 the voids
are measured per unit of volume**p instead (1 + voids / (V**p
VOLUME_REF**(1-p)); p = 1 is the ratio, p = 0 absolute voids), which favours
smaller objects more. It costs one HM search per scored object, and needs
nothing but the heightmaps (no physics), so a network can learn it from
cheap labels. `scores` keeps the last ranking's
teacher scores (minus the ratio, higher is better) for the labeller.

`bestfit-check` (and `sp-check`, the learned manager's order): bestfit whose
first `heuristics.bestfit_checks` objects, best score first, have the
episode's placement of them (the placement policy's decision, made once per
step: evaluation.episode.StepDecisions) tried in the simulator
(PackingSimulator.try_place: settle, scan, undo; over ROS sim_node's
packing/try_placement): the first one that settles stable goes first, and
those tried before it that did not (or whose trial failed in the engine) go
last (in the scores, their score minus UNSTABLE_PENALTY: below every untried
object). When none settles stable the inner ranking stands. What is tried is
what is placed, with any placement policy. It needs a simulator that can try
placements: the in-process one, or sim_node's over ROS (plan_packing).
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from packing_sim.object_model import ObjectInstance
from packing_sim.object_sets import instance_with_collision

from packing_planner.geometry.box_heightmap import place_on_heightmap
from packing_planner.geometry.object_heightmaps import OrientedHeightmaps, instance_heightmaps
from packing_planner.policies.base import (PlacementChoice, PlacementDecider, PlacementPose, PlacementTrials,
                                           SequencePolicy)
from packing_planner.policies.physics_teachers import try_pose
from packing_planner.policies.placement import HeightmapMinimization
from packing_planner.policies.state import PackingState, top_k_by_bbox
from packing_planner.settings import PackingConfig


class HeightmapLookup:
    """Objects' per-orientation heightmaps: the episode's (state.heightmaps) where it has them, else computed once
    (of `geometry`, the shape a placement was planned on; None: heightmaps.object_geometry)."""

    def __init__(self, config: PackingConfig) -> None:
        self._config = config
        self._own: dict[tuple[int, str], list[OrientedHeightmaps]] = {}

    def of(self, state: PackingState, instance: ObjectInstance,
           geometry: str | None = None) -> Sequence[OrientedHeightmaps]:
        shared = state.heightmaps
        if shared is not None and instance.instance_id in shared:
            return shared[instance.instance_id]
        key = (instance.instance_id, geometry or self._config.heightmaps.object_geometry)
        if key not in self._own:
            if key[1] == "collision":
                instance = instance_with_collision(instance, self._config)
            self._own[key] = instance_heightmaps(instance, self._config, key[1])
        return self._own[key]


def added_volume(box_heightmap: np.ndarray, choice: PlacementChoice, pixel_size: float) -> float:
    """m^3 the placement adds under the box heightmap (the object's volume plus the voids it closes off)."""
    after = place_on_heightmap(box_heightmap, choice.heightmaps, choice.row, choice.col, choice.z)
    return float(np.sum(after, dtype=np.float64) - np.sum(box_heightmap, dtype=np.float64)) * pixel_size**2


VOLUME_REF = 1e-3  # m^3 (1 L): volume**p is scaled by VOLUME_REF**(1-p), so ratios stay near 1 for any p


def weighted_ratio(ratio: float | np.ndarray, volume: float, exponent: float) -> float | np.ndarray:
    """A fit ratio (added volume / volume, or an array of them) as 1 + voids / (volume**p VOLUME_REF**(1-p));
    p = 1 leaves it; an infinite ratio (no legal placement) stays infinite."""
    if exponent == 1.0:
        return ratio
    return 1.0 + (ratio - 1.0) * (volume / VOLUME_REF) ** (1.0 - exponent)


TIE_BONUS = 0.1  # score added to the tied ratios, in proportion to mesh volume (two manager temperatures)


def tied_scores(ratios: dict[int, float], volumes: dict[int, float], tolerance: float) -> dict[int, float]:
    """Teacher scores (higher first): minus the ratio, every ratio within `tolerance` of the best tied at the best.

    Tied objects are ordered by mesh volume through a bonus of up to TIE_BONUS,
    which keeps them above every object outside the tie and, being larger than
    the manager's softmax temperature, shows the order in its soft targets too.
    """
    best = min(ratios.values(), default=math.inf)
    if tolerance <= 0 or not math.isfinite(best):
        return {key: -ratio for key, ratio in ratios.items()}
    threshold = best * (1.0 + tolerance)
    tied = [key for key, ratio in ratios.items() if ratio <= threshold]
    largest = max(volumes[key] for key in tied)
    scores = {key: -ratio for key, ratio in ratios.items()}
    for key in tied:
        scores[key] = -threshold + TIE_BONUS * volumes[key] / max(largest, 1e-12)
    return scores


class BestFitSequence:
    """Best fit by volume ratio over the top candidates by bounding-box volume (teacher `bestfit`)."""

    name = "bestfit"

    def __init__(self, config: PackingConfig) -> None:
        if config.heuristics.bestfit_candidates < 1:
            raise ValueError(
                f"heuristics.bestfit_candidates must be at least 1, got {config.heuristics.bestfit_candidates}"
            )
        if config.heuristics.bestfit_late_candidates < 0:
            raise ValueError(f"heuristics.bestfit_late_candidates must be >= 0 (0: off), "
                             f"got {config.heuristics.bestfit_late_candidates}")
        if not 0.0 <= config.heuristics.bestfit_late_fill <= 1.0:
            raise ValueError(f"heuristics.bestfit_late_fill must be a fraction of the box height in [0, 1], "
                             f"got {config.heuristics.bestfit_late_fill}")
        if not 0.0 <= config.heuristics.bestfit_volume_exponent <= 1.0:
            raise ValueError(f"heuristics.bestfit_volume_exponent must be in [0, 1], "
                             f"got {config.heuristics.bestfit_volume_exponent}")
        if not 0.0 <= config.heuristics.bestfit_tolerance < math.inf:
            raise ValueError(
                f"heuristics.bestfit_tolerance must be a fraction >= 0, got {config.heuristics.bestfit_tolerance}"
            )
        self._config = config
        self._placement = HeightmapMinimization(config.box, config.heuristics)
        self._heightmaps = HeightmapLookup(config)
        self.choices: dict[int, PlacementChoice] = {}  # instance id -> HM's placement in the last ranking
        self.scores: dict[int, float] = {}  # instance id -> teacher score of the last ranking (-inf: no room)

    def share_hm(self, placement: HeightmapMinimization) -> None:
        """Search with the episode's HM placement (the same search), so its choice of our first object is known."""
        self._placement = placement

    def rank(self, state: PackingState) -> list[ObjectInstance]:
        ordered = top_k_by_bbox(state.remaining, None)
        scored = ordered[: self.candidates(state.box_heightmap)]
        self.choices = {}
        ratios = {obj.instance_id: self.fit_ratio(state.box_heightmap, obj, self._heightmaps.of(state, obj))
                  for obj in scored}
        self.scores = tied_scores(ratios, {obj.instance_id: obj.volume for obj in scored},
                                  self._config.heuristics.bestfit_tolerance)
        best = sorted(scored, key=lambda obj: -self.scores[obj.instance_id])  # stable: ties keep bbox order
        return best + ordered[len(scored):]

    def candidates(self, box_heightmap: np.ndarray) -> int:
        """How many of the largest objects to score: the late count once the box is filled far enough."""
        heuristics = self._config.heuristics
        fill = float(np.mean(box_heightmap)) / self._config.box.height
        if heuristics.bestfit_late_candidates > 0 and fill >= heuristics.bestfit_late_fill:
            return heuristics.bestfit_late_candidates
        return heuristics.bestfit_candidates

    def fit_ratio(self, box_heightmap: np.ndarray, instance: ObjectInstance,
                  heightmaps: Sequence[OrientedHeightmaps] | None = None) -> float:
        """1 + voids of HM's placement per unit of volume**p (p = 1: added / volume); inf with no legal placement.

        `heightmaps`: the instance's per-orientation heightmaps (None: computed here).
        """
        if heightmaps is None:
            heightmaps = instance_heightmaps(instance, self._config)
        choice = self._placement.choose(box_heightmap, heightmaps)
        if choice is None:
            return math.inf
        self.choices[instance.instance_id] = choice
        added = added_volume(box_heightmap, choice, self._config.box.pixel_size)
        volume = max(instance.volume, 1e-9)
        return weighted_ratio(added / volume, volume, self._config.heuristics.bestfit_volume_exponent)


UNSTABLE_PENALTY = 10.0  # a tried object that did not settle stable scores this far below its own score


class CheckedSequence:
    """A sequence policy whose first objects have their placements tried in physics (see the module).

    Wraps `inner` (bestfit: `bestfit-check`; the learned manager: `sp-check`);
    `scores` are the inner policy's (if it keeps any) with the unstable tried
    ones lowered by UNSTABLE_PENALTY.
    """

    def __init__(self, inner: SequencePolicy, config: PackingConfig, name: str) -> None:
        if config.heuristics.bestfit_checks < 1:
            raise ValueError(f"heuristics.bestfit_checks must be at least 1, got {config.heuristics.bestfit_checks}")
        self.inner, self.name, self._config = inner, name, config
        self.scores: dict[int, float] = {}

    def share_hm(self, placement: HeightmapMinimization) -> None:
        """Let the inner policy search with the episode's HM placement; see BestFitSequence.share_hm."""
        share = getattr(self.inner, "share_hm", None)
        if share is not None:
            share(placement)

    def rank(self, state: PackingState) -> list[ObjectInstance]:
        raise TypeError(f"sequence policy {self.name!r} checks objects in the simulator: use rank_with_trials")

    def rank_with_trials(
        self, state: PackingState, trials: PlacementTrials, placer: PlacementDecider
    ) -> list[ObjectInstance]:
        """The inner ranking with the first of its objects whose placement (the episode's) settles stable first."""
        ranked = self.inner.rank(state)
        self.scores = dict(getattr(self.inner, "scores", {}))
        made = getattr(self.inner, "choices", None)  # bestfit's: the objects it scored with a legal placement
        candidates = ranked if made is None else [obj for obj in ranked if obj.instance_id in made]

        def settles(instance: ObjectInstance, decision: PlacementPose) -> bool:
            trial = try_pose(trials, instance, decision.position, decision.quaternion)
            return trial is not None and bool(trial[0].stable)

        stable, unstable = first_judged_stable(candidates, self._config.heuristics.bestfit_checks, state, placer,
                                               settles)
        if stable is not None:
            for key in unstable:
                if key in self.scores:
                    self.scores[key] -= UNSTABLE_PENALTY
        return checked_ranking(ranked, stable, unstable)


def first_judged_stable(
    candidates: Sequence[ObjectInstance], checks: int, state: PackingState, placer: PlacementDecider,
    judge: Callable[[ObjectInstance, PlacementPose], bool],
) -> tuple[ObjectInstance | None, list[int]]:
    """The first candidate with a legal placement (the episode's) that `judge` calls stable, judging at most
    `checks` unstable ones first (None when none is); and the ids of those judged unstable before it."""
    unstable: list[int] = []
    for instance in candidates:
        if len(unstable) == checks:
            break
        decision = placer.decide(state.box_heightmap, instance)
        if decision is None:
            continue  # no legal placement: the episode leaves it out
        if judge(instance, decision):
            return instance, unstable
        unstable.append(instance.instance_id)
    return None, unstable


def checked_ranking(ranked: list[ObjectInstance], stable: ObjectInstance | None,
                    unstable: Sequence[int]) -> list[ObjectInstance]:
    """A ranking after its first objects were checked: the first stable one, the unchecked, the unstable last.

    `stable` None (none of the checked was stable): the ranking as it was.
    """
    if stable is None:
        return ranked
    rest = [obj for obj in ranked if obj is not stable]
    return ([stable] + [obj for obj in rest if obj.instance_id not in unstable]
            + [obj for obj in rest if obj.instance_id in unstable])
