"""Typed settings of the box, the physics simulator and the object pool.

All lengths are metres and all angles radians. The box frame has its origin at
the inner bottom corner of the box, x along the box length, y along its width,
z up.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class BoxSpec:
    """Inner size of the packing box and the resolution of its heightmap."""

    length: float = 0.40
    width: float = 0.40
    height: float = 0.30
    resolution: int = 200  # heightmap pixels along x; pixels are square

    def __post_init__(self) -> None:
        if min(self.length, self.width, self.height) <= 0:
            raise ValueError(f"box dimensions must be positive, got {self}")
        if self.resolution < 8:
            raise ValueError(f"box resolution must be at least 8 pixels, got {self.resolution}")

    @property
    def pixel_size(self) -> float:
        """Side of one heightmap pixel in metres (2 mm at 200 px over 40 cm)."""
        return self.length / self.resolution

    @property
    def shape(self) -> tuple[int, int]:
        """Heightmap shape (rows along x, columns along y)."""
        return self.resolution, int(round(self.width / self.pixel_size))

    @property
    def volume(self) -> float:
        return self.length * self.width * self.height


@dataclass(frozen=True)
class SimConfig:
    """PyBullet settling and stability-test settings."""

    time_step: float = 1.0 / 240.0
    release_clearance: float = 0.004  # object released this far above its planned pose
    max_settle_time: float = 2.0  # seconds of simulated time per placement
    min_settle_time: float = 0.1
    linear_speed_threshold: float = 0.01  # m/s, settled below this ...
    angular_speed_threshold: float = 0.05  # rad/s ... and below this
    position_tolerance: float = 0.02  # stable if settled within 2 cm ...
    angle_tolerance: float = math.pi / 6  # ... and within pi/6 of the plan
    lateral_friction: float = 0.6
    object_density: float = 500.0  # kg/m^3, mass = density x volume
    freeze_settled: bool = True  # settled objects become static (cheap later steps)


@dataclass(frozen=True)
class PoolConfig:
    """Which meshes form the object pool, and the easy/hard rule."""

    sources: tuple[str, ...] = ("ycb", "pybullet")
    min_largest_side: float = 0.03  # leave out dice, marbles, nuts
    pybullet_random_urdfs: int = 60  # how many of random_urdfs/000..999 join the pool
    # easy = regular shapes: volume / bbox volume, volume / hull volume, thinness
    easy_min_bbox_fill: float = 0.45
    easy_min_convexity: float = 0.85
    easy_min_thinness: float = 0.15  # smallest / largest extent
    decomposition_max_hulls: int = 16
    decomposition_resolution: int = 50000
    convex_enough: float = 0.92  # above this convexity the hull alone is the collision shape
    excluded: tuple[str, ...] = field(default_factory=tuple)
