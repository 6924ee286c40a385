"""The scene's configuration (box, physics, pool, cases) and the YAML loader the whole suite uses.

`config/packing.yaml` mirrors the defaults below section by section; any key
left out keeps its default. All lengths are metres and all angles radians. The
box frame has its origin at the inner bottom corner of the box, x along the box
length, y along its width, z up.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import yaml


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
    # An object is packed when its settled visual mesh lies inside the box (floor, walls, lid)
    # within this margin: resting contacts lift stacks by 0.5-2 mm, and visual meshes poke up
    # to ~2.5 mm past their convex collision parts into walls and floor (measured).
    inside_tolerance: float = 0.003
    # The box scan ray casts each object's visual mesh, or the convex parts physics collides
    # ("collision": what the next object will actually land on).
    scan_geometry: str = "visual"

    def __post_init__(self) -> None:
        if self.scan_geometry not in ("visual", "collision"):
            raise ValueError(f"sim.scan_geometry must be 'visual' or 'collision', got {self.scan_geometry!r}")
        if not self.inside_tolerance >= 0:
            raise ValueError(f"sim.inside_tolerance must be 0 or more metres, got {self.inside_tolerance}")


@dataclass(frozen=True)
class PoolConfig:
    """Which meshes form the object pool, and the easy/hard rule."""

    sources: tuple[str, ...] = ("ycb", "pybullet")
    min_largest_side: float = 0.07  # leave out dice, marbles, nuts, small fruit and balls
    pybullet_random_urdfs: int = 60  # how many of random_urdfs/000..999 join the pool
    random_urdfs_skip: int = 0  # random_urdfs folders (numeric order) passed over first: held-out meshes
    random_urdf_scale: float = 1.6  # enlarges those blobs (arbitrary URDF size) to YCB-like sizes
    # easy = regular shapes: volume / bbox volume, volume / hull volume, thinness
    easy_min_bbox_fill: float = 0.45
    easy_min_convexity: float = 0.85
    easy_min_thinness: float = 0.15  # smallest / largest extent
    # the easy set holds the easy shapes of at least this volume (m^3): without the
    # smallest ones 50 easy objects overfill the box, so "objects packed" separates methods
    easy_min_volume: float = 0.0002
    max_faces: int = 4000  # canonical meshes are decimated to about this many faces
    decomposition_max_hulls: int = 16
    decomposition_resolution: int = 50000
    convex_enough: float = 0.92  # above this convexity the hull alone is the collision shape
    excluded: tuple[str, ...] = field(default_factory=tuple)
    included: tuple[str, ...] = field(default_factory=tuple)  # when given, the pool is these models alone


class ConfigError(ValueError):
    """A configuration file or override is malformed."""


@dataclass(frozen=True)
class CaseConfig:
    """How a packing case is drawn from an object set."""

    items: int = 50
    scale_min: float = 0.8
    scale_max: float = 1.2
    test_fraction: float = 0.3  # share of seeds reserved for test cases


@dataclass(frozen=True)
class LimitsConfig:
    """What one request may ask for; a larger request is refused with a message before any work."""

    max_items: int = 200  # objects in one case (items, object_names, mesh_paths)
    min_scale: float = 0.01  # an instance's scale (catalog entries, placement requests)
    max_scale: float = 10.0
    max_mesh_file_mb: float = 64.0  # mesh files are refused above this size ...
    max_mesh_faces: int = 1_000_000  # ... or with more triangles
    max_image_pixels: int = 1_000_000  # any image in a request (heightmaps, object views)

    def __post_init__(self) -> None:
        if not (self.max_items >= 1 and 0 < self.min_scale <= self.max_scale and self.max_mesh_file_mb > 0
                and self.max_mesh_faces >= 1 and self.max_image_pixels >= 1):
            raise ValueError(f"limits must be positive with min_scale <= max_scale, got {self}")


@dataclass(frozen=True)
class SceneConfig:
    """What the simulator side reads: the box, physics, the object pool and how cases are drawn.

    The planner's settings (orientations, objective, heightmaps, heuristics, top_k)
    live with the planner: packing_planner.settings.PackingConfig extends this
    with them, and config/packing.yaml holds both.
    """

    box: BoxSpec = field(default_factory=BoxSpec)
    sim: SimConfig = field(default_factory=SimConfig)
    pool: PoolConfig = field(default_factory=PoolConfig)
    cases: CaseConfig = field(default_factory=CaseConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)

    def replace(self, **sections: Any):
        """Copy with whole sections or fields replaced, e.g. replace(box=BoxSpec(resolution=100))."""
        return dataclasses.replace(self, **sections)


def _build(cls: type, values: Mapping[str, Any], where: str) -> Any:
    if not isinstance(values, Mapping):
        raise ConfigError(f"{where} must be a mapping, got {type(values).__name__}")
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ConfigError(f"unknown key(s) {unknown} in {where}; known: {sorted(known)}")
    kwargs = {}
    for name, value in values.items():
        default = getattr(cls(), name)
        if dataclasses.is_dataclass(default):
            kwargs[name] = _build(type(default), value, f"{where}.{name}")
        elif isinstance(default, tuple):
            kwargs[name] = tuple(value)
        elif isinstance(default, bool):
            kwargs[name] = bool(value)
        elif isinstance(default, (int, float)):
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ConfigError(f"{where}.{name} must be a number, got {value!r}")
            kwargs[name] = type(default)(value)
        else:
            kwargs[name] = value
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{where}: {err}") from err


def config_from_dict(values: Mapping[str, Any], config_type: type = SceneConfig, partial: bool = False) -> Any:
    """Build a `config_type` from nested dicts (sections as in config/packing.yaml).

    `partial` ignores top-level sections that `config_type` does not have (the
    sim node reads the suite's file but only its own sections); otherwise an
    unknown key is a ConfigError.
    """
    values = values or {}
    if partial and isinstance(values, Mapping):
        known = {f.name for f in dataclasses.fields(config_type)}
        values = {key: value for key, value in values.items() if key in known}
    return _build(config_type, values, "config")


def load_config(path: str | Path | None = None, config_type: type = SceneConfig, partial: bool = False) -> Any:
    """Load a YAML file into a `config_type` (None: the built-in defaults, identical to config/packing.yaml)."""
    if path is None:
        return config_type()
    path = Path(path)
    try:
        values = yaml.safe_load(path.read_text())
    except OSError as err:
        raise ConfigError(f"cannot read config file {path}: {err}") from err
    except yaml.YAMLError as err:
        raise ConfigError(f"config file {path} is not valid YAML: {err}") from err
    return config_from_dict(values or {}, config_type, partial)


def config_to_dict(config: SceneConfig) -> dict[str, Any]:
    """Plain nested dict of a config (for JSON outputs)."""
    return dataclasses.asdict(config)
