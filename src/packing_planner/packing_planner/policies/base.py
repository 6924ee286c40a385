"""The two policy interfaces every packing method is built from.

A sequence policy ranks the unpacked objects; the episode tries them in that
order and packs the first one the placement policy finds a legal placement for.
A placement policy picks an orientation and a position for one object.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np

from packing_sim.object_model import ObjectInstance

from packing_planner.geometry.object_heightmaps import OrientedHeightmaps


@dataclass(frozen=True)
class PackingState:
    """What a sequence policy sees before choosing the next object."""

    box_heightmap: np.ndarray  # box.shape, metres
    remaining: Sequence[ObjectInstance]  # unpacked objects that may still fit
    packed_volume: float  # m^3 of the objects already in the box


@dataclass(frozen=True)
class PlacementChoice:
    """A placement in heightmap terms; see landing.placement_pose for the pose."""

    heightmaps: OrientedHeightmaps  # the chosen orientation's heightmaps
    row: int  # footprint centre pixel (rows = x)
    col: int  # footprint centre pixel (columns = y)
    z: float  # height of the object's lowest point above the box floor (m)
    score: float  # the policy's own score of this choice (higher is better)


class SequencePolicy(Protocol):
    """Ranks the remaining objects, most preferred first."""

    name: str

    def rank(self, state: PackingState) -> list[ObjectInstance]: ...


class PlacementPolicy(Protocol):
    """Chooses a legal placement for one object, or None when there is none."""

    name: str

    def choose(
        self, box_heightmap: np.ndarray, heightmaps: Sequence[OrientedHeightmaps]
    ) -> PlacementChoice | None: ...
