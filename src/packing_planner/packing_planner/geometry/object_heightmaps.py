"""Top and bottom heightmaps of an object per orientation (the worker's input).

Heights come from vertical rays through the pixel centres (trimesh ray casting,
embree when installed): the first hit from above gives a column's upper
surface, the first hit from below its lower one, so meshes need not be
watertight. The mesh vertices inside each pixel's column count too: they make
thin parts and tips between pixel centres show, put the object's lowest point
into its bottom heightmap (bottom = 0 there) and give even a tiny object a
footprint of at least one pixel.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Sequence

import numpy as np
import trimesh

from packing_planner.settings import PackingConfig
from packing_planner.geometry.bottom_levels import BottomLevels, bottom_levels
from packing_planner.geometry.orientations import Orientation, orientation_set
from packing_planner.geometry.pooling import downsample_max, downsample_min
from packing_sim.object_model import ObjectInstance
from packing_sim.object_views import ObjectHeightmapError, check_mesh_inputs, surface_columns

_FLOOR_TOLERANCE = 1e-3  # quanta: ray-hit rounding must not push a height one level down


@dataclass(frozen=True, eq=False)
class OrientedHeightmaps:
    """Heightmaps of one object in one orientation, on a grid starting at its AABB min corner.

    Corner frame: x/y origin at the outer corner of pixel (0, 0) (the rotated
    object's bounding-box min corner), z = 0 at the object's lowest point; rows
    run along x, columns along y, pixels have the box heightmap's size.
    """

    orientation: Orientation
    top: np.ndarray  # float32 (h, w): upper surface above the lowest point; 0 where no object
    bottom: np.ndarray  # float32 (h, w): lower surface above the lowest point, floored to the
    # height quantum; +inf where no object
    origin_offset: np.ndarray  # (3,) the instance's canonical origin in the corner frame
    com_offset: np.ndarray  # (3,) centre of mass in the corner frame

    @property
    def height(self) -> float:
        """Object height in this orientation (m)."""
        return float(self.top.max())

    @property
    def footprint(self) -> np.ndarray:
        """bool (h, w): pixels the object covers."""
        return np.isfinite(self.bottom)

    @cached_property
    def levels(self) -> BottomLevels:
        """The bottom split by level for the landing-height kernel (computed once)."""
        return bottom_levels(self.bottom)

    def pooled(self, factor: int) -> OrientedHeightmaps:
        """These heightmaps at 1/factor resolution, top max-pooled and bottom min-pooled (cached).

        Conservative: a landing height computed with them bounds the exact one
        from above. The corner frame and its offsets stay the same.
        """
        cache = self.__dict__.setdefault("_pooled", {})  # frozen: like cached_property, write __dict__
        if factor not in cache:
            cache[factor] = OrientedHeightmaps(
                self.orientation,
                downsample_max(self.top, factor),
                downsample_min(self.bottom, factor),
                self.origin_offset,
                self.com_offset,
            )
        return cache[factor]



def _same_heightmaps(
    first: OrientedHeightmaps, second: OrientedHeightmaps, tolerance: float
) -> bool:
    if first.top.shape != second.top.shape:
        return False
    footprint = first.footprint
    if not np.array_equal(footprint, second.footprint):
        return False
    return bool(
        np.all(np.abs(first.top - second.top) <= tolerance)
        and np.all(np.abs(first.bottom[footprint] - second.bottom[footprint]) <= tolerance)
    )


def oriented_heightmaps(
    mesh: trimesh.Trimesh,
    orientations: Sequence[Orientation],
    pixel_size: float,
    height_quantum: float,
    center_of_mass: np.ndarray,
) -> list[OrientedHeightmaps]:
    """Top/bottom heightmaps of an (already scaled) mesh for each orientation.

    Orientations whose (top, bottom) equal an earlier one's within height_quantum
    (symmetric objects) are left out; the first is kept, so the result is in
    the order of `orientations` and may be shorter.
    """
    check_mesh_inputs(mesh, pixel_size)
    if not height_quantum > 0:
        raise ObjectHeightmapError(
            f"height_quantum must be positive (metres), got {height_quantum}"
        )
    center_of_mass = np.asarray(center_of_mass, dtype=np.float64).reshape(3)
    tolerance = height_quantum * (1 + 1e-6)

    kept: list[OrientedHeightmaps] = []
    for orientation in orientations:
        rotation = np.asarray(orientation.rotation, dtype=np.float64)
        columns = surface_columns(mesh, rotation, pixel_size)
        lowest = columns.bounds_min[2]
        covered = np.isfinite(columns.lower)
        top = np.where(covered, columns.upper - lowest, 0.0).astype(np.float32)
        levels = np.floor((columns.lower[covered] - lowest) / height_quantum + _FLOOR_TOLERANCE)
        bottom = np.full(columns.lower.shape, np.inf, dtype=np.float32)
        bottom[covered] = np.maximum(levels, 0.0) * height_quantum
        candidate = OrientedHeightmaps(
            orientation=orientation,
            top=top,
            bottom=bottom,
            origin_offset=-columns.bounds_min,
            com_offset=rotation @ center_of_mass - columns.bounds_min,
        )
        if not any(_same_heightmaps(candidate, earlier, tolerance) for earlier in kept):
            kept.append(candidate)
    return kept


def instance_heightmaps(
    instance: ObjectInstance, config: PackingConfig, geometry: str | None = None
) -> list[OrientedHeightmaps]:
    """Heightmaps of a scaled instance over the configured orientation set, at box resolution.

    `geometry`: "visual" or "collision"; None takes heightmaps.object_geometry.
    """
    return oriented_heightmaps(
        instance.scaled_mesh(geometry or config.heightmaps.object_geometry),
        orientation_set(config.orientations),
        config.box.pixel_size,
        config.heightmaps.height_quantum,
        instance.center_of_mass,
    )
