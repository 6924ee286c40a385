"""Preprocessed object types and their scaled instances.

An ObjectModel is a mesh in its canonical frame: the object rests in its most
likely stable pose on the plane z=0, its bounding box centred at x=y=0. All
later poses refer to this frame: an object pose (position p, rotation R) in the
box frame maps a canonical point v to p + R @ (scale * v).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import trimesh


GEOMETRIES = ("visual", "collision")  # which shape of an object a heightmap is taken of


class MeshError(ValueError):
    """A mesh file cannot be used (unreadable, empty, zero volume, too large ...)."""

    def __init__(self, path: str, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path = path
        self.problem = problem


@dataclass(frozen=True)
class ObjectModel:
    """One object type after preprocessing (all lengths in metres, canonical frame)."""

    name: str  # unique id, e.g. "ycb/024_bowl", "pybullet/random_urdfs/012", "user/tools/drill"
    source_path: str  # the original mesh file
    mesh_path: str  # canonical, repaired mesh (OBJ)
    collision_path: str  # convex parts for physics (multi-part OBJ), canonical frame
    volume: float  # m^3 (from the repaired or voxelized mesh when not watertight)
    extents: tuple[float, float, float]  # canonical bounding-box size
    center_of_mass: tuple[float, float, float]  # canonical frame
    bbox_fill: float  # volume / bounding-box volume
    convexity: float  # volume / convex-hull volume
    thinness: float  # smallest / largest extent
    watertight: bool
    difficulty: str  # "easy" or "hard" (see packing_sim.object_sets)

    @cached_property
    def mesh(self) -> trimesh.Trimesh:
        """The canonical mesh (loaded once per process)."""
        return trimesh.load(self.mesh_path, force="mesh", process=False)

    @cached_property
    def collision_mesh(self) -> trimesh.Trimesh:
        """The convex parts physics collides, as one mesh in the canonical frame (loaded once per process)."""
        if not self.collision_path:
            raise MeshError(self.mesh_path, "no convex decomposition yet (make the case physics-ready first)")
        return trimesh.load(self.collision_path, force="mesh", process=False)

    @property
    def bbox_volume(self) -> float:
        return float(np.prod(self.extents))


@dataclass(frozen=True)
class ObjectInstance:
    """An object of a packing case: a model uniformly scaled about its canonical origin."""

    instance_id: int  # index within the case, 0..items-1
    model: ObjectModel
    scale: float

    @property
    def volume(self) -> float:
        return self.model.volume * self.scale**3

    @property
    def extents(self) -> np.ndarray:
        return np.asarray(self.model.extents) * self.scale

    @property
    def bbox_volume(self) -> float:
        return self.model.bbox_volume * self.scale**3

    @property
    def center_of_mass(self) -> np.ndarray:
        return np.asarray(self.model.center_of_mass) * self.scale

    def scaled_mesh(self, geometry: str = "visual") -> trimesh.Trimesh:
        """A copy of the canonical mesh ("visual") or of the convex parts physics collides ("collision"),
        scaled by this instance's factor."""
        if geometry not in GEOMETRIES:
            raise ValueError(f"geometry must be one of {GEOMETRIES}, got {geometry!r}")
        mesh = (self.model.mesh if geometry == "visual" else self.model.collision_mesh).copy()
        mesh.apply_scale(self.scale)
        return mesh
