"""One packing episode: sequence policy -> placement -> simulator, until done.

The episode ends when every object is in the box or no remaining object has a
legal placement. An object found without a legal placement is dropped for good
(the box only fills up), and so is one whose placement raised an error: the
rest of the plan goes on. So is an object that the placement policy puts over
the lid (only a policy that does not check the lid, like the Random baseline,
does): it is not placed, and the episode goes on with the others. The same
loop runs in-process (`packing plan`) and over ROS services (manager_node),
through the two small protocols below.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Callable, Protocol, Sequence

import numpy as np

from packing_msgs_py.plan import EpisodeMetrics, PackingPlan, PlannedPlacement
from packing_sim.config import PackingConfig
from packing_sim.object_model import ObjectInstance
from packing_sim.simulator import PlacementOutcome

from packing_planner.geometry.box_heightmap import validate_heightmap
from packing_planner.geometry.landing import over_lid, placement_pose
from packing_planner.evaluation.metrics import compactness, objective, pyramidality, stability_rate
from packing_planner.geometry.object_heightmaps import OrientedHeightmaps, instance_heightmaps
from packing_planner.policies.base import PackingState, PlacementPolicy, SequencePolicy


@dataclass(frozen=True)
class PlacementDecision:
    """A decided pose (box frame, canonical origin) for one object."""

    position: np.ndarray
    quaternion: tuple[float, float, float, float]
    orientation_index: int
    score: float
    top_height: float  # m above the box floor of the object's planned top


class Placer(Protocol):
    """Decides where one object goes on the current box heightmap (None: nowhere legal)."""

    def decide(self, box_heightmap: np.ndarray, instance: ObjectInstance) -> PlacementDecision | None: ...


class EpisodeSimulator(Protocol):
    """The simulator side of an episode (PackingSimulator, or a ROS client of sim_node)."""

    def place(self, instance: ObjectInstance, position: np.ndarray, quaternion) -> PlacementOutcome: ...

    def scan_heightmap(self) -> np.ndarray: ...


class PolicyPlacer:
    """A placement policy over precomputed per-orientation heightmaps."""

    def __init__(
        self, policy: PlacementPolicy, heightmaps: dict[int, list[OrientedHeightmaps]], pixel_size: float
    ) -> None:
        self.policy = policy
        self.heightmaps = heightmaps
        self.pixel_size = pixel_size

    def decide(self, box_heightmap: np.ndarray, instance: ObjectInstance) -> PlacementDecision | None:
        choice = self.policy.choose(box_heightmap, self.heightmaps[instance.instance_id])
        if choice is None:
            return None
        position, quaternion = placement_pose(choice.heightmaps, choice.row, choice.col, choice.z, self.pixel_size)
        return PlacementDecision(
            position, quaternion, choice.heightmaps.orientation.index, float(choice.score),
            float(choice.z + choice.heightmaps.height),
        )


LOG = logging.getLogger(__name__)


def case_heightmaps(
    case: Sequence[ObjectInstance], config: PackingConfig
) -> tuple[dict[int, list[OrientedHeightmaps]], float]:
    """Top/bottom heightmaps of every orientation of every case object, and the seconds it took."""
    start = time.perf_counter()
    maps = {instance.instance_id: instance_heightmaps(instance, config) for instance in case}
    return maps, time.perf_counter() - start


def run_episode(
    case: Sequence[ObjectInstance],
    sequence: SequencePolicy,
    placer: Placer,
    simulator: EpisodeSimulator,
    config: PackingConfig,
    plan: PackingPlan,
    on_placement: Callable[[PlannedPlacement], None] | None = None,
    deadline: float | None = None,
) -> tuple[PackingPlan, np.ndarray]:
    """Pack `case` into the (freshly reset) simulator's box, filling `plan`.

    Returns the plan (placements, skipped objects, metrics) and the final box
    heightmap. `deadline` is a time.monotonic() value after which no new object
    is started.
    """
    box = config.box
    box_heightmap = validate_heightmap(simulator.scan_heightmap(), box.shape, box.height)
    remaining = list(case)
    packed_volume = 0.0
    while remaining:
        if deadline is not None and time.monotonic() > deadline:
            plan.skipped.extend({"object_id": o.instance_id, "reason": "time budget exhausted"} for o in remaining)
            break
        start = time.perf_counter()
        state = PackingState(box_heightmap, tuple(remaining), packed_volume)
        chosen = None
        for instance in sequence.rank(state):
            decision = placer.decide(box_heightmap, instance)
            if decision is not None:
                chosen = (instance, decision)
                break
            remaining.remove(instance)
            plan.skipped.append({"object_id": instance.instance_id, "reason": "no legal placement"})
        if chosen is None:
            break
        instance, decision = chosen
        planning_time = time.perf_counter() - start
        remaining.remove(instance)
        if over_lid(decision.top_height, box.height):
            plan.skipped.append({"object_id": instance.instance_id, "reason": "placement over the lid"})
            continue
        try:
            outcome = simulator.place(instance, decision.position, decision.quaternion)
        except Exception as err:  # a broken object must not lose the rest of the plan
            LOG.error("placing object %d (%s) failed: %s", instance.instance_id, instance.model.name, err)
            plan.skipped.append({"object_id": instance.instance_id, "reason": f"simulation failed: {err}"})
            continue
        placed = PlannedPlacement(
            step=len(plan.placements),
            object_id=instance.instance_id,
            object_name=instance.model.name,
            mesh_path=instance.model.mesh_path,
            scale=instance.scale,
            position=tuple(float(v) for v in decision.position),
            quaternion=tuple(float(v) for v in decision.quaternion),
            orientation_index=decision.orientation_index,
            score=decision.score,
            stable=bool(outcome.stable),
            inside_box=bool(outcome.inside_box),
            settled_position=tuple(float(v) for v in outcome.settled_position),
            settled_quaternion=tuple(float(v) for v in outcome.settled_quaternion),
            planning_time_s=planning_time,
        )
        plan.placements.append(placed)
        if outcome.inside_box:
            packed_volume += instance.volume
        if on_placement is not None:
            on_placement(placed)
        box_heightmap = validate_heightmap(simulator.scan_heightmap(), box.shape, box.height)
    placed_ids = {p.object_id for p in plan.placements if p.inside_box}
    plan.unpacked = sorted(o.instance_id for o in case if o.instance_id not in placed_ids)
    plan.metrics = episode_metrics(plan, packed_volume, box_heightmap, config)
    return plan, box_heightmap


def episode_metrics(
    plan: PackingPlan, packed_volume: float, box_heightmap: np.ndarray, config: PackingConfig
) -> EpisodeMetrics:
    """C, P, S, objects packed, latency per object and J of a finished episode."""
    c = compactness(packed_volume, box_heightmap, config.box)
    p = pyramidality(packed_volume, box_heightmap, config.box)
    s = stability_rate([placement.stable for placement in plan.placements])
    latency = float(np.mean([x.planning_time_s for x in plan.placements])) if plan.placements else 0.0
    packed = sum(1 for x in plan.placements if x.inside_box)
    return EpisodeMetrics(c, p, s, packed, latency, objective(c, p, s, config.objective))
