"""Packing plans: the placements an episode decided, and its metrics.

Poses are in the box frame (origin at the inner bottom corner, z up) and give
the pose of the object's canonical frame (see packing_sim.object_model).
Quaternions are (x, y, z, w).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any


@dataclass(frozen=True)
class PlannedPlacement:
    """One decided placement, with what the simulator made of it."""

    step: int
    object_id: int  # instance id within the case
    object_name: str  # model name, e.g. "ycb/024_bowl"
    mesh_path: str
    scale: float
    position: tuple[float, float, float]  # planned, metres, box frame
    quaternion: tuple[float, float, float, float]  # planned, (x, y, z, w)
    orientation_index: int
    score: float  # the placement policy's score of this choice
    stable: bool  # settled within the position and angle tolerances
    inside_box: bool  # settled mesh inside the box (walls, floor, lid) within sim.inside_tolerance
    settled_position: tuple[float, float, float]
    settled_quaternion: tuple[float, float, float, float]
    planning_time_s: float  # sequence + placement decision time (no physics)


@dataclass(frozen=True)
class EpisodeMetrics:
    """Paper metrics of a finished episode."""

    compactness: float
    pyramidality: float
    stability: float
    packed: int
    latency_s: float  # mean planning time per placed object
    objective: float  # J = alpha C + beta P + gamma S


@dataclass
class PackingPlan:
    """A whole episode: its inputs, placements, the objects left out and metrics."""

    method: str
    set_name: str
    seed: int
    items: int
    placements: list[PlannedPlacement] = field(default_factory=list)
    unpacked: list[int] = field(default_factory=list)  # instance ids never placed in the box
    skipped: list[dict[str, Any]] = field(default_factory=list)  # {"object_id", "reason"} (and "name")
    interrupted: str = ""  # why the episode ended early and failed (a node died, a cancel); "" when it did not
    metrics: EpisodeMetrics | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (tuples become lists)."""
        return asdict(self)
