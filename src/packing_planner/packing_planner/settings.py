"""The planner's settings, and the whole suite's config: the scene's sections plus these.

config/packing.yaml mirrors PackingConfig section by section; any key left out
keeps its default. Lengths in metres, angles in radians.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from packing_sim import config as scene_config
from packing_sim.config import ConfigError, SceneConfig


@dataclass(frozen=True)
class OrientationConfig:
    """Discrete search intervals of the placement orientation (Euler roll, pitch, yaw)."""

    roll_pitch_interval: float = math.pi / 2
    yaw_interval: float = math.pi / 2

    def __post_init__(self) -> None:
        for name in ("roll_pitch_interval", "yaw_interval"):
            value = getattr(self, name)
            steps = 2 * math.pi / value if value > 0 else 0
            if value <= 0 or abs(steps - round(steps)) > 1e-6:
                raise ConfigError(f"orientations.{name}={value} must divide 2*pi (e.g. pi/2, pi/4)")


@dataclass(frozen=True)
class ObjectiveWeights:
    """J = alpha * compactness + beta * pyramidality + gamma * stability."""

    alpha: float = 0.75
    beta: float = 0.25
    gamma: float = 0.25


@dataclass(frozen=True)
class HeightmapConfig:
    """Object heightmap rendering."""

    height_quantum: float = 0.001  # bottom heightmaps are floored to this step (m)
    object_geometry: str = "visual"  # top/bottom heightmaps of the visual mesh or of the collision parts

    def __post_init__(self) -> None:
        if self.object_geometry not in ("visual", "collision"):
            raise ValueError(f"heightmaps.object_geometry must be 'visual' or 'collision', "
                             f"got {self.object_geometry!r}")


CONTACT_PROPOSERS = ("hm", "hm-j")  # whose ranking gives hm-contact (and a learned worker) its candidates


@dataclass(frozen=True)
class HeuristicConfig:
    """Settings of the heuristic placement policies."""

    hm_resolution: int = 100  # HM's own heightmap resolution (pixels along x)
    hm_tie_break: float = 0.01  # bottom-left term, per metre of x + y, in m^3 units
    hm_lid_margin: float = 0.0  # HM keeps planned tops this far (m) below the lid
    stable_contact_tolerance: float = 0.002  # a bottom pixel within this of the support touches it
    stable_max_candidates: int = 300  # Stable HM checks at most this many HM-ranked candidates
    stable_min_support: int = 3  # contact pixels needed for a support polygon
    stable_min_tilt: float = 0.2  # rad the object must tilt before its centre of mass leaves the support
    contact_candidates: int = 64  # hm-contact re-ranks this many of HM's best candidates
    contact_weight: float = 2.0  # hm-contact: HM score minus this times the side contact
    contact_proposer: str = "hm"  # hm-contact re-ranks the best of this ranking: hm or hm-j
    objective_candidates: int = 0  # hm-j keeps this many of its best candidates to label (0: all)
    teacher_candidates: int = 32  # HM-ranked candidates the physics teachers try in the simulator
    bestfit_candidates: int = 10  # objects (largest bounding box first) the bestfit sequence teacher scores
    bestfit_tolerance: float = 0.0  # bestfit: ratios within this fraction of the best tie; the largest volume wins
    bestfit_late_candidates: int = 0  # bestfit scores this many once the box is bestfit_late_fill full (0: never)
    bestfit_late_fill: float = 0.5  # mean box height over box height from which bestfit_late_candidates apply
    bestfit_volume_exponent: float = 1.0  # bestfit: voids per unit of volume**p (1: the ratio; 0: absolute voids)
    bestfit_checks: int = 5  # bestfit-check tries this many best-scored objects' HM placements in the simulator
    manager_volume_bias: float = 1.0  # sp: added to the network's score per e-fold of a candidate's volume
    worker_candidates: int = 0  # pp re-ranks at most this many of HM's best candidates (0: as many as it was trained on)


@dataclass(frozen=True)
class PackingConfig(SceneConfig):
    """Everything the engine, the benchmark and the planner nodes read."""

    orientations: OrientationConfig = field(default_factory=OrientationConfig)
    objective: ObjectiveWeights = field(default_factory=ObjectiveWeights)
    heightmaps: HeightmapConfig = field(default_factory=HeightmapConfig)
    heuristics: HeuristicConfig = field(default_factory=HeuristicConfig)
    top_k: int = 20  # the manager scores at most this many candidates (largest bbox volume)
    top_k_irregular: int = 30  # this many while most remaining objects are hard-shaped (0: top_k always)

    def __post_init__(self) -> None:
        if self.top_k < 1:
            raise ConfigError(f"top_k={self.top_k} must be at least 1 (the candidates the manager chooses from)")
        if self.top_k_irregular < 0:
            raise ConfigError(f"top_k_irregular={self.top_k_irregular} must be 0 (off) or a candidate count")
        if self.heuristics.worker_candidates < 0:
            raise ConfigError(f"heuristics.worker_candidates={self.heuristics.worker_candidates} must be 0 (the "
                              "worker's own count) or the number of HM candidates the worker re-ranks")
        if self.heuristics.contact_proposer not in CONTACT_PROPOSERS:
            raise ConfigError(f"heuristics.contact_proposer={self.heuristics.contact_proposer!r} must be one of "
                              f"{', '.join(CONTACT_PROPOSERS)} (whose best candidates hm-contact re-ranks)")
        if self.heuristics.objective_candidates < 0:
            raise ConfigError(f"heuristics.objective_candidates={self.heuristics.objective_candidates} must be 0 (all) "
                              "or the number of hm-j's best candidates it keeps")
        if not math.isfinite(self.heuristics.manager_volume_bias):
            raise ConfigError(f"heuristics.manager_volume_bias={self.heuristics.manager_volume_bias} must be finite")


def config_from_dict(values: Mapping[str, Any]) -> PackingConfig:
    """Build a PackingConfig from nested dicts (sections as in config/packing.yaml)."""
    return scene_config.config_from_dict(values, PackingConfig)


def load_config(path: str | Path | None = None) -> PackingConfig:
    """Load a YAML file (None: the built-in defaults, identical to config/packing.yaml)."""
    return scene_config.load_config(path, PackingConfig)
