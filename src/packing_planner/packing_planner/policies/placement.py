"""Heuristic placement policies: random, random legal, HM and its variants (hm-j, hm-contact), PackIt, Stable HM."""
from __future__ import annotations

from dataclasses import fields, replace
from typing import Sequence

import numpy as np

from packing_sim.config import BoxSpec

from packing_planner.settings import CONTACT_PROPOSERS, HeuristicConfig, ObjectiveWeights
from packing_planner.geometry.footprint_sums import footprint_ring
from packing_planner.geometry.pooling import downsample_max
from packing_planner.geometry.landing import footprint_corner, over_lid
from packing_planner.geometry.object_heightmaps import OrientedHeightmaps
from packing_planner.policies.base import PlacementCandidates, PlacementChoice
from packing_planner.policies.placement_search import (
    CoarseCandidates,
    all_landing_maps,
    full_resolution_candidates,
    hm_candidates,
    landing_maps,
    local_landing_height,
    refine_coarse,
)
from packing_planner.policies.static_stability import is_statically_stable


def hm_factor(box: BoxSpec, hm_resolution: int) -> int:
    """Pooling factor from the box resolution to HM's own resolution."""
    if hm_resolution >= box.resolution:
        return 1
    if box.resolution % hm_resolution:
        raise ValueError(
            f"heuristics.hm_resolution={hm_resolution} must divide the box resolution {box.resolution}"
        )
    return box.resolution // hm_resolution


class _SeededPlacement:
    """A randomised placement policy: the box and a seeded generator."""

    def __init__(self, box: BoxSpec, seed: int = 0) -> None:
        self._box = box
        self._rng = np.random.default_rng(seed)


class RandomPlacement(_SeededPlacement):
    """The paper's Random baseline: a random orientation and position, no search.

    Draws an orientation that fits the walls and the box height, then a
    uniformly random footprint position inside the walls, and lowers the object
    there (exact landing height). The lid is not checked: a placement whose
    top sticks out of the box is not made, and that object is left out (see
    episode.run_episode).
    """

    name = "random"

    def choose(
        self, box_heightmap: np.ndarray, heightmaps: Sequence[OrientedHeightmaps]
    ) -> PlacementChoice | None:
        rows, cols = box_heightmap.shape
        fitting = [
            o for o in heightmaps
            if o.bottom.shape[0] <= rows and o.bottom.shape[1] <= cols and not over_lid(o.height, self._box.height)
        ]
        if not fitting:
            return None
        oriented = fitting[int(self._rng.integers(len(fitting)))]
        h, w = oriented.bottom.shape
        corner = (int(self._rng.integers(rows - h + 1)), int(self._rng.integers(cols - w + 1)))
        z = local_landing_height(box_heightmap, oriented.bottom, corner)
        return PlacementChoice(oriented, corner[0] + h // 2, corner[1] + w // 2, z, 0.0)


class RandomLegalPlacement(_SeededPlacement):
    """A uniformly random legal (orientation, position): random, but never over the lid."""

    name = "random-legal"

    def choose(
        self, box_heightmap: np.ndarray, heightmaps: Sequence[OrientedHeightmaps]
    ) -> PlacementChoice | None:
        maps = all_landing_maps(box_heightmap, heightmaps, self._box.height)
        counts = np.array([m.legal.sum() for m in maps], dtype=float)
        if counts.sum() == 0:
            return None
        chosen = maps[self._rng.choice(len(maps), p=counts / counts.sum())]
        rows, cols = np.nonzero(chosen.legal)
        k = self._rng.integers(rows.size)
        row, col = int(rows[k]), int(cols[k])
        return PlacementChoice(chosen.heightmaps, row, col, float(chosen.landing[row, col]), 0.0)


class _ChoiceMemo:
    """A policy's choices on the last box heightmap it searched, by the identity of the object's heightmaps.

    Identity, not equality: callers never copy or change these arrays within a
    decision. Every entry keeps the box and heightmaps it is for, so calls from
    two threads can only miss, never answer for the wrong box.
    """

    def __init__(self) -> None:
        self._entries: dict[int, tuple[np.ndarray, Sequence[OrientedHeightmaps], PlacementChoice | None]] = {}
        self._box: np.ndarray | None = None

    def get(self, box_heightmap: np.ndarray, heightmaps: Sequence[OrientedHeightmaps]) -> tuple[bool, PlacementChoice | None]:
        entry = self._entries.get(id(heightmaps))
        if entry is not None and entry[0] is box_heightmap and entry[1] is heightmaps:
            return True, entry[2]
        return False, None

    def put(self, box_heightmap: np.ndarray, heightmaps: Sequence[OrientedHeightmaps],
            choice: PlacementChoice | None) -> None:
        if self._box is not box_heightmap:
            self._entries, self._box = {}, box_heightmap
        self._entries[id(heightmaps)] = (box_heightmap, heightmaps, choice)


class HeightmapMinimization:
    """HM (Wang & Hauser 2019): minimise the heightmap sum after placement, bottom-left tie-break.

    Searches all orientations and positions at its own resolution
    (`heuristics.hm_resolution`, conservative pooling), then places at full
    resolution with the exact landing height. The choice keeps the whole
    ranking as its candidates (centre pixels at box resolution). The search is
    deterministic, so the choices on the current box heightmap are kept: a
    sequence teacher sharing this instance with the episode's placement
    (`share_hm`) has searched the object it ranks first already.
    """

    name = "hm"

    def __init__(self, box: BoxSpec, heuristics: HeuristicConfig) -> None:
        if not 0.0 <= heuristics.hm_lid_margin < box.height:
            raise ValueError(f"heuristics.hm_lid_margin must be >= 0 m and below the box height ({box.height} m), "
                             f"got {heuristics.hm_lid_margin}")
        self._box = box
        self._heuristics = heuristics
        self._factor = hm_factor(box, heuristics.hm_resolution)
        self._memo = _ChoiceMemo()

    def choose(
        self, box_heightmap: np.ndarray, heightmaps: Sequence[OrientedHeightmaps]
    ) -> PlacementChoice | None:
        known, choice = self._memo.get(box_heightmap, heightmaps)
        if not known:
            choice = self._search(box_heightmap, heightmaps)
            self._memo.put(box_heightmap, heightmaps, choice)
        return choice

    def _search(
        self, box_heightmap: np.ndarray, heightmaps: Sequence[OrientedHeightmaps]
    ) -> PlacementChoice | None:
        candidates, pooled = self._candidates(box_heightmap, heightmaps)
        if candidates.score.size == 0:
            return None
        kept, best = self._ranking(box_heightmap, heightmaps, candidates, pooled)
        ranked = full_resolution_candidates(kept, heightmaps, pooled, self._factor)
        return replace(self._refine(box_heightmap, heightmaps, pooled, candidates, best), candidates=ranked)

    def _ranking(self, box_heightmap, heightmaps, candidates: CoarseCandidates, pooled
                 ) -> tuple[CoarseCandidates, int]:
        """The candidates the choice keeps (scores lower-is-better) and the index of the chosen one: HM's first."""
        return candidates, 0

    def _candidates(self, box_heightmap, heightmaps):
        return hm_candidates(
            box_heightmap,
            list(heightmaps),
            self._factor,
            self._box.height - self._heuristics.hm_lid_margin,
            self._heuristics.hm_tie_break,
            self._box.pixel_size,
        )

    def _refine(self, box_heightmap, heightmaps, pooled, candidates, k: int) -> PlacementChoice:
        index = int(candidates.orientation[k])
        row, col, z = refine_coarse(
            box_heightmap,
            heightmaps[index],
            pooled[index].bottom,
            int(candidates.row[k]),
            int(candidates.col[k]),
            self._factor,
        )
        return PlacementChoice(heightmaps[index], row, col, z, -float(candidates.score[k]))


def objective_values(candidates: CoarseCandidates, box_heightmap: np.ndarray, box: BoxSpec, factor: int,
                     weights: ObjectiveWeights) -> np.ndarray:
    """alpha / (box area x highest point) + beta / (volume under the heightmap) after each coarse candidate.

    J's C and P share the packed volume V + v, the same for every candidate of
    one object, so this ranks candidates as alpha C + beta P after placement.
    """
    area = box.length * box.width
    coarse_pixel_area = area / (box_heightmap.size / factor**2)
    highest = np.maximum(float(np.max(box_heightmap)), candidates.top)
    return weights.alpha / (area * highest) + weights.beta / (candidates.height_sum * coarse_pixel_area)


def objective_order(values: np.ndarray) -> np.ndarray:
    """Candidate indices by value, best first (HM's order breaks ties)."""
    return np.lexsort((np.arange(values.size), -values))


def candidates_at(candidates: CoarseCandidates, rows: np.ndarray | slice) -> CoarseCandidates:
    """The candidates at `rows` (an index array or a slice), in that order."""
    return CoarseCandidates(*(getattr(candidates, f.name)[rows] for f in fields(CoarseCandidates)))


def proposed(candidates: CoarseCandidates, box_heightmap: np.ndarray, box: BoxSpec, factor: int,
             weights: ObjectiveWeights, proposer: str) -> CoarseCandidates:
    """HM's candidates in the proposer's order: HM's own ("hm") or by objective_values ("hm-j")."""
    if proposer == "hm" or candidates.score.size == 0:
        return candidates
    return candidates_at(candidates, objective_order(objective_values(candidates, box_heightmap, box, factor, weights)))


class ObjectiveGreedyHM(HeightmapMinimization):
    """HM's search ranked by the geometric part of J after placement instead of the heightmap sum.

    Ranking by alpha C + beta P after placement (objective_values) has no
    free parameter. HM's score breaks ties. It differs from HM where a
    placement that adds little volume would raise the highest point (C).
    The choice keeps its first `heuristics.objective_candidates` (0: all)
    with the teacher's scores (value / best value - 1, higher is better):
    what a student learns from.
    """

    name = "hm-j"

    def __init__(self, box: BoxSpec, heuristics: HeuristicConfig, weights: ObjectiveWeights) -> None:
        super().__init__(box, heuristics)
        if heuristics.objective_candidates < 0:
            raise ValueError(f"heuristics.objective_candidates must be >= 0, got {heuristics.objective_candidates}")
        self._weights = weights

    def _ranking(self, box_heightmap, heightmaps, candidates: CoarseCandidates, pooled
                 ) -> tuple[CoarseCandidates, int]:
        """Its first objective_candidates by value with their value losses (lower is better), and the best."""
        values = objective_values(candidates, box_heightmap, self._box, self._factor, self._weights)
        order = objective_order(values)[: self._heuristics.objective_candidates or None]
        best = int(order[0])
        return replace(candidates_at(candidates, order), score=1.0 - values[order] / values[best]), best


class ContactHM(HeightmapMinimization):
    """HM's best candidates re-ranked by the heightmap sum minus a bonus for side contact.

    For each of HM's `heuristics.contact_candidates` best coarse candidates,
    the side contact is the sum over the cells just outside the footprint
    of how far the neighbour (a wall counts as the lid's height) rises above
    the object's bottom, at most the object's height: the area of its sides
    that touch something, in HM's units (metres summed over coarse pixels).
    The best by HM's score minus `heuristics.contact_weight` times it is
    the choice, which keeps those candidates in HM's order with the
    teacher's scores (minus HM's score plus the weighted contact, higher is
    better): what a student learns from. With `heuristics.contact_proposer`
    "hm-j" the candidates are hm-j's best (by J's C and P after placement)
    instead of HM's.
    """

    name = "hm-contact"

    def __init__(self, box: BoxSpec, heuristics: HeuristicConfig, weights: ObjectiveWeights) -> None:
        super().__init__(box, heuristics)
        if heuristics.contact_weight < 0 or heuristics.contact_candidates < 1:
            raise ValueError(f"heuristics.contact_weight must be >= 0 and heuristics.contact_candidates >= 1, got "
                             f"{heuristics.contact_weight} and {heuristics.contact_candidates}")
        if heuristics.contact_proposer not in CONTACT_PROPOSERS:
            raise ValueError(f"heuristics.contact_proposer must be one of {', '.join(CONTACT_PROPOSERS)}, got "
                             f"{heuristics.contact_proposer!r}")
        self._weights = weights

    def _candidates(self, box_heightmap, heightmaps):
        candidates, pooled = super()._candidates(box_heightmap, heightmaps)
        return proposed(candidates, box_heightmap, self._box, self._factor, self._weights,
                        self._heuristics.contact_proposer), pooled

    def _ranking(self, box_heightmap, heightmaps, candidates: CoarseCandidates, pooled
                 ) -> tuple[CoarseCandidates, int]:
        """HM's first contact_candidates with their contact scores, and the best of them."""
        scores = self._contact_scores(box_heightmap, heightmaps, candidates, pooled)
        head = replace(candidates_at(candidates, slice(scores.size)), score=scores)
        return head, int(np.lexsort((np.arange(scores.size), scores))[0])

    def _contact_scores(self, box_heightmap, heightmaps, candidates, pooled) -> np.ndarray:
        """HM's score minus the weighted side contact of HM's first contact_candidates (lower is better)."""
        n = min(self._heuristics.contact_candidates, candidates.score.size)
        coarse_box = downsample_max(box_heightmap, self._factor) if self._factor > 1 else box_heightmap
        walled = np.pad(coarse_box.astype(np.float64), 1, constant_values=self._box.height)
        rings: dict[int, np.ndarray] = {}
        contact = np.empty(n)
        for k in range(n):
            index = int(candidates.orientation[k])
            if index not in rings:
                rings[index] = footprint_ring(np.isfinite(pooled[index].bottom))
            ring = rings[index]
            i, j = footprint_corner(int(candidates.row[k]), int(candidates.col[k]), pooled[index].bottom.shape)
            patch = walled[i : i + ring.shape[0], j : j + ring.shape[1]]  # the ring's corner in the padded box
            contact[k] = np.clip(patch[ring] - candidates.z[k], 0.0, heightmaps[index].height).sum()
        return candidates.score[:n] - self._heuristics.contact_weight * contact


class StableHeightmapMinimization(HeightmapMinimization):
    """Stable HM: HM restricted to statically stable placements.

    Walks the HM ranking (at most `heuristics.stable_max_candidates`) and takes
    the first placement whose centre of mass lies over its support polygon and
    stays there for tilts up to `heuristics.stable_min_tilt`; when
    none of them is stable it falls back to plain HM's choice. The choice
    keeps the walked candidates (exact centre pixels, HM's scores) as its
    candidates.
    """

    name = "stable-hm"

    def choose(
        self, box_heightmap: np.ndarray, heightmaps: Sequence[OrientedHeightmaps]
    ) -> PlacementChoice | None:
        candidates, pooled = self._candidates(box_heightmap, heightmaps)
        if candidates.score.size == 0:
            return None
        h = self._heuristics
        walked = []
        for k in range(min(h.stable_max_candidates, candidates.score.size)):
            choice = self._refine(box_heightmap, heightmaps, pooled, candidates, k)
            walked.append(choice)
            corner = footprint_corner(choice.row, choice.col, choice.heightmaps.bottom.shape)
            if is_statically_stable(
                box_heightmap,
                choice.heightmaps,
                corner,
                choice.z,
                self._box.pixel_size,
                h.stable_contact_tolerance,
                h.stable_min_support,
                h.stable_min_tilt,
            ):
                return replace(choice, candidates=_walked_candidates(walked))
        fallback = self._refine(box_heightmap, heightmaps, pooled, candidates, 0)
        return replace(fallback, candidates=_walked_candidates(walked))


def _walked_candidates(walked: list[PlacementChoice]) -> PlacementCandidates:
    return PlacementCandidates(
        np.array([c.heightmaps.orientation.index for c in walked], dtype=np.int64),
        np.array([c.row for c in walked], dtype=np.int64),
        np.array([c.col for c in walked], dtype=np.int64),
        np.array([c.score for c in walked], dtype=np.float64),
    )


class PackItPlacement:
    """PackIt's heuristic: orientation by dimension order, then bottom-left-back fill.

    Orientations are tried flattest first (smallest height), longest side along
    x next; the first one with a legal position wins, at its lowest landing
    height, then smallest x (back), then smallest y (left).
    """

    name = "packit"

    def __init__(self, box: BoxSpec) -> None:
        self._box = box

    def choose(
        self, box_heightmap: np.ndarray, heightmaps: Sequence[OrientedHeightmaps]
    ) -> PlacementChoice | None:
        def dimension_order(oriented: OrientedHeightmaps) -> tuple:
            h, w = oriented.bottom.shape
            return (round(oriented.height, 4), -h, -w, oriented.orientation.index)

        for oriented in sorted(heightmaps, key=dimension_order):
            maps = landing_maps(box_heightmap, oriented, self._box.height)
            if not maps.legal.any():
                continue
            rows, cols = np.nonzero(maps.legal)
            z = maps.landing[rows, cols]
            best = np.lexsort((cols, rows, np.round(z, 4)))[0]
            row, col = int(rows[best]), int(cols[best])
            return PlacementChoice(oriented, row, col, float(z[best]), -float(z[best]))
        return None
