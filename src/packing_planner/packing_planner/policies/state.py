"""What a sequence policy sees: the box, the remaining objects and the top-K candidates with their views.

The top K (config.top_k; config.top_k_irregular while most remaining objects
are irregular) are the remaining objects with the largest bounding-box
volume, ties by instance id. Their six principal views
(packing_sim.object_views) are computed on first use and kept for the episode,
so a heuristic that never reads them pays nothing.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Iterable, Mapping, Sequence

import numpy as np

from packing_sim.object_model import ObjectInstance
from packing_sim.object_views import grid_cells, square_principal_views

if TYPE_CHECKING:
    from packing_planner.geometry.object_heightmaps import OrientedHeightmaps


def top_k_by_bbox(objects: Iterable[ObjectInstance], k: int | None) -> list[ObjectInstance]:
    """The k objects with the largest bounding-box volume (ties by instance id); k None: all, in that order."""
    ranked = sorted(objects, key=lambda obj: (-obj.bbox_volume, obj.instance_id))
    return ranked if k is None else ranked[:k]


def candidate_count(remaining: Sequence[ObjectInstance], top_k: int | None, top_k_irregular: int = 0) -> int | None:
    """K for a state: top_k_irregular (when > 0) while most remaining objects are hard-shaped, else top_k.

    Hard is the pool's easy/hard rule (packing_sim.object_sets): objects that
    fill their bounding box or hull poorly, or are thin. None: every object.
    """
    if top_k is None or top_k_irregular <= 0:
        return top_k
    hard = sum(obj.model.difficulty == "hard" for obj in remaining)
    return top_k_irregular if 2 * hard > len(remaining) else top_k


class ObjectViewCache:
    """Six principal views per object instance, computed on first request and kept (one cache per episode).

    `known` views (by instance id; a SelectObject request's, as sim_node's
    catalog sends them) are used as given, after a check of their layout.
    """

    def __init__(self, pixel_size: float, known: Mapping[int, tuple[ObjectInstance, np.ndarray]] | None = None) -> None:
        self.pixel_size = pixel_size  # m, the box heightmap's
        self._views: dict[int, np.ndarray] = {}
        for instance, views in (known or {}).values():
            self._views[instance.instance_id] = checked_views(instance, views, pixel_size)

    def views(self, instance: ObjectInstance) -> np.ndarray:
        """float32 (6, n, n) metres in PRINCIPAL_VIEW_NAMES order, n pixels just covering the largest extent."""
        if instance.instance_id not in self._views:
            self._views[instance.instance_id] = square_principal_views(instance.scaled_mesh(), self.pixel_size)
        return self._views[instance.instance_id]


def checked_views(instance: ObjectInstance, views: np.ndarray, pixel_size: float) -> np.ndarray:
    """`views` as float32 if they are six finite, non-negative square views of the instance at `pixel_size`."""
    views = np.asarray(views, dtype=np.float32)
    side = grid_cells(float(np.max(instance.extents)), pixel_size)
    if views.ndim != 3 or views.shape[0] != 6 or views.shape[1] != views.shape[2] or abs(views.shape[1] - side) > 1:
        raise ValueError(f"object {instance.instance_id}: its views are {views.shape}; an object of largest extent "
                         f"{np.max(instance.extents):.4f} m needs (6, {side}, {side}) at the box's "
                         f"{pixel_size * 1000:g} mm pixels (as sim_node's catalog sends them)")
    if not np.all(np.isfinite(views)) or np.any(views < 0):
        raise ValueError(f"object {instance.instance_id}: its views must be finite depths >= 0 m")
    return views


@dataclass(frozen=True)
class Candidate:
    """One of the top-K objects of a state, with its principal views (computed when first read)."""

    instance: ObjectInstance
    cache: ObjectViewCache | None = field(repr=False)

    @property
    def views(self) -> np.ndarray:
        if self.cache is None:
            raise ValueError(
                "this PackingState has no view cache; build it with views=ObjectViewCache(config.box.pixel_size)"
            )
        return self.cache.views(self.instance)


@dataclass(frozen=True)
class PackingState:
    """The episode's state before a sequence decision (and after a step, for an observer)."""

    box_heightmap: np.ndarray  # box.shape, metres
    remaining: Sequence[ObjectInstance]  # unpacked objects that may still fit
    packed_volume: float  # m^3 of the objects in the box
    stable_flags: tuple[bool, ...] = ()  # one per placement made so far (in the box or not): stayed stable
    top_k: int | None = None  # how many candidates a learned manager chooses from; None: all
    views: ObjectViewCache | None = field(default=None, repr=False)
    # the episode's per-orientation heightmaps of its objects, by instance id (None: policies compute their own)
    heightmaps: Mapping[int, Sequence[OrientedHeightmaps]] | None = field(default=None, repr=False)
    top_k_irregular: int = 0  # candidates instead of top_k while most remaining objects are hard-shaped; 0: top_k

    @cached_property
    def candidates(self) -> tuple[Candidate, ...]:
        """The top-K remaining objects by bounding-box volume (ties by instance id), with their views."""
        k = candidate_count(self.remaining, self.top_k, self.top_k_irregular)
        return tuple(Candidate(obj, self.views) for obj in top_k_by_bbox(self.remaining, k))
