"""One packing episode: sequence policy -> placement -> simulator, until done.

The episode ends when every object is in the box or no remaining object has a
legal placement. An object found without a legal placement is dropped for good
(the box only fills up), and so is one whose placement failed in the engine
(ENGINE_ERRORS: a bad mesh, a failed simulation): the rest of the plan goes
on. So is an object that the placement policy puts over the lid (only a
policy that does not check the lid, like the Random baseline, does): it is not
placed, and the episode goes on with the others. The same loop runs
in-process (`packing plan`) and over ROS services (manager_node), through the
two small protocols below.

Each step (a decided placement) can be observed as (state, action, reward,
next state) for a replay buffer; the reward terms (evaluation.rewards) come
from J(s) computed as episode_metrics computes J, so the dJ of an episode add
up to its final J.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, replace
from typing import Any, Callable, Protocol, Sequence

import numpy as np

from packing_msgs_py.plan import EpisodeMetrics, PackingPlan, PlannedPlacement
from packing_planner.settings import PackingConfig
from packing_sim.object_model import MeshError, ObjectInstance
from packing_sim.simulator import PlacementOutcome, SimulationError

from packing_planner.evaluation.metrics import objective_terms
from packing_planner.evaluation.rewards import StepReward, step_reward
from packing_planner.geometry.box_heightmap import validate_heightmap
from packing_planner.geometry.landing import over_lid, placement_pose
from packing_planner.geometry.object_heightmaps import OrientedHeightmaps, instance_heightmaps
from packing_planner.policies.base import (
    PlacementAction,
    PlacementPolicy,
    PlacementTrials,
    SequencePolicy,
    SequencePolicyError,
    TrialPlacementPolicy,
    TrialSequencePolicy,
)
from packing_planner.policies.state import ObjectViewCache, PackingState


ENGINE_ERRORS: tuple[type[Exception], ...] = (MeshError, SimulationError)  # one object fails; the plan goes on


class EpisodeInterrupted(RuntimeError):
    """Ends an episode early, keeping what was placed: a node that stopped answering, a cancel, a deadline.

    `failed` says whether the plan counts as failed (a dead node, a cancel) or
    only as cut short (the time budget ran out).
    """

    def __init__(self, reason: str, failed: bool = True) -> None:
        super().__init__(reason)
        self.failed = failed


@dataclass(frozen=True)
class PlacementDecision:
    """A decided pose (box frame, canonical origin) for one object."""

    position: np.ndarray
    quaternion: tuple[float, float, float, float]
    orientation_index: int
    score: float
    top_height: float  # m above the box floor of the object's planned top
    action: PlacementAction | None = None  # heightmap terms and candidates; None over ROS (the message has none)
    object_geometry: str | None = None  # the object shape it was planned on ("visual", "collision"); None: config's


@dataclass(frozen=True)
class StepAction:
    """What one step did: the sequence policy's object and the placement policy's decision for it."""

    instance: ObjectInstance
    decision: PlacementDecision


Observer = Callable[[PackingState, StepAction, StepReward, PackingState], None]  # (state, action, reward, next)


class Placer(Protocol):
    """Decides where one object goes on the current box heightmap (None: nowhere legal).

    A placer that holds the case's per-orientation heightmaps (PolicyPlacer's
    `heightmaps`) shares them with the sequence policy through the state.
    """

    def decide(self, box_heightmap: np.ndarray, instance: ObjectInstance) -> PlacementDecision | None: ...


class EpisodeSimulator(Protocol):
    """The simulator side of an episode (PackingSimulator, or a ROS client of sim_node)."""

    def place(self, instance: ObjectInstance, position: np.ndarray, quaternion) -> PlacementOutcome: ...

    def scan_heightmap(self) -> np.ndarray: ...


class PolicyPlacer:
    """A placement policy over precomputed per-orientation heightmaps.

    A policy that checks its candidates in physics (a TrialPlacementPolicy, the
    teachers) needs `trials`, the episode's own simulator.
    """

    def __init__(
        self,
        policy: PlacementPolicy | TrialPlacementPolicy,
        heightmaps: dict[int, list[OrientedHeightmaps]],
        pixel_size: float,
        trials: PlacementTrials | None = None,
    ) -> None:
        if hasattr(policy, "choose_with_trials") and trials is None:
            raise ValueError(f"placement policy {policy.name!r} checks candidates in physics: give it the simulator")
        self.policy = policy
        self.heightmaps = heightmaps
        self.pixel_size = pixel_size
        self.trials = trials

    def decide(self, box_heightmap: np.ndarray, instance: ObjectInstance) -> PlacementDecision | None:
        maps = self.heightmaps[instance.instance_id]
        if self.trials is not None and hasattr(self.policy, "choose_with_trials"):
            choice = self.policy.choose_with_trials(box_heightmap, maps, instance, self.trials)
        else:
            choice = self.policy.choose(box_heightmap, maps)
        if choice is None:
            return None
        position, quaternion = placement_pose(choice.heightmaps, choice.row, choice.col, choice.z, self.pixel_size)
        return PlacementDecision(
            position, quaternion, choice.heightmaps.orientation.index, float(choice.score),
            float(choice.z + choice.heightmaps.height), choice.action, getattr(self.policy, "object_geometry", None),
        )


class StepDecisions:
    """A placer's decisions within one step: each object decided once on the step's box heightmap.

    A sequence policy that tries objects in physics (bestfit-check, sp-check)
    asks for their placements first; the one then packed is not decided
    again (over ROS: not asked of worker_node again), so what was tried is
    what is placed, whatever the placement policy.
    """

    def __init__(self, placer: Placer, box_heightmap: np.ndarray) -> None:
        self._placer, self._box = placer, box_heightmap
        self._made: dict[int, PlacementDecision | None] = {}

    def decide(self, box_heightmap: np.ndarray, instance: ObjectInstance) -> PlacementDecision | None:
        if box_heightmap is not self._box:
            return self._placer.decide(box_heightmap, instance)
        if instance.instance_id not in self._made:
            self._made[instance.instance_id] = self._placer.decide(box_heightmap, instance)
        return self._made[instance.instance_id]


LOG = logging.getLogger(__name__)


def policy_geometry(policy: object, config: PackingConfig) -> str:
    """The object geometry a placement policy plans with: its own where it has one (a learned worker
    keeps the one it was trained on), else heightmaps.object_geometry."""
    return getattr(policy, "object_geometry", None) or config.heightmaps.object_geometry


def case_heightmaps(
    case: Sequence[ObjectInstance], config: PackingConfig, geometry: str | None = None
) -> tuple[dict[int, list[OrientedHeightmaps]], float]:
    """Top/bottom heightmaps of every orientation of every case object (of `geometry`, default the
    config's), and the seconds it took."""
    start = time.perf_counter()
    maps = {instance.instance_id: instance_heightmaps(instance, config, geometry) for instance in case}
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
    observer: Observer | None = None,
) -> tuple[PackingPlan, np.ndarray]:
    """Pack `case` into the (freshly reset) simulator's box, filling `plan`.

    Returns the plan (placements, skipped objects, metrics) and the final box
    heightmap. `deadline` is a time.monotonic() value after which no new object
    is started. `observer(state, action, reward, next_state)` is called after
    every step (a decided placement, made or not). ENGINE_ERRORS of a
    placement leave that object out. EpisodeInterrupted (raised by the placer
    or the simulator: a node that stopped answering, a cancel) ends the
    episode with what was placed: the plan's `interrupted` holds the reason and
    every object not placed is skipped with it. Any other error propagates.
    """
    box = config.box
    box_heightmap = validate_heightmap(simulator.scan_heightmap(), box.shape, box.height)
    state = PackingState(box_heightmap, tuple(case), 0.0, (), config.top_k, ObjectViewCache(box.pixel_size),
                         heightmaps=getattr(placer, "heightmaps", None), top_k_irregular=config.top_k_irregular)
    try:
        while state.remaining:
            if deadline is not None and time.monotonic() > deadline:
                raise EpisodeInterrupted("time budget exhausted", failed=False)
            state = _step(state, sequence, placer, simulator, config, plan, on_placement, observer)
    except EpisodeInterrupted as err:  # state: the last one reached
        if err.failed:
            plan.interrupted = str(err)
        already = {skip["object_id"] for skip in plan.skipped}
        plan.skipped.extend(_skip(o, str(err)) for o in state.remaining if o.instance_id not in already)
    placed_ids = {p.object_id for p in plan.placements if p.inside_box}
    plan.unpacked = sorted(o.instance_id for o in case if o.instance_id not in placed_ids)
    plan.metrics = episode_metrics(plan, state.packed_volume, state.box_heightmap, config)
    return plan, state.box_heightmap


def _step(
    state: PackingState,
    sequence: SequencePolicy,
    placer: Placer,
    simulator: EpisodeSimulator,
    config: PackingConfig,
    plan: PackingPlan,
    on_placement: Callable[[PlannedPlacement], None] | None,
    observer: Observer | None,
) -> PackingState:
    """One decision of the episode (a placement made, or the ranked objects left out); the next state."""
    box = config.box
    start = time.perf_counter()
    remaining = list(state.remaining)
    decisions = StepDecisions(placer, state.box_heightmap)
    ranked = _rank(sequence, state, simulator, decisions)
    if not ranked:
        raise SequencePolicyError(
            f"sequence policy {sequence.name!r} ranked none of the {len(remaining)} remaining objects; "
            "rank at least one"
        )
    chosen = None
    for instance in ranked:
        decision = decisions.decide(state.box_heightmap, instance)
        if decision is not None:
            chosen = (instance, decision)
            break
        remaining.remove(instance)
        plan.skipped.append(_skip(instance, "no legal placement"))
    if chosen is None:  # every ranked object was left out: rank the rest
        return replace(state, remaining=tuple(remaining))
    instance, decision = chosen
    planning_time = time.perf_counter() - start
    remaining.remove(instance)
    next_state = replace(state, remaining=tuple(remaining))
    outcome = _execute(instance, decision, simulator, box.height, plan)
    if outcome is not None:
        placed = _planned_placement(len(plan.placements), instance, decision, outcome, planning_time)
        plan.placements.append(placed)
        if on_placement is not None:
            on_placement(placed)
        box_heightmap = validate_heightmap(simulator.scan_heightmap(), box.shape, box.height)
        packed_volume = state.packed_volume + (instance.volume if outcome.inside_box else 0.0)
        next_state = replace(
            next_state, box_heightmap=box_heightmap, packed_volume=packed_volume,
            stable_flags=state.stable_flags + (bool(outcome.stable),),
        )
    if observer is not None:
        observer(state, StepAction(instance, decision), step_reward(state, next_state, config), next_state)
    return next_state


def _rank(sequence: SequencePolicy | TrialSequencePolicy, state: PackingState, simulator: EpisodeSimulator,
          decisions: StepDecisions) -> list[ObjectInstance]:
    """The sequence policy's ranking; one that checks objects in physics tries their placements in the simulator,
    one that judges their placements (sp-critic) gets the step's placements."""
    if hasattr(sequence, "rank_with_placements"):
        return sequence.rank_with_placements(state, decisions)
    if not hasattr(sequence, "rank_with_trials"):
        return sequence.rank(state)
    if not hasattr(simulator, "try_place"):
        raise ValueError(f"sequence policy {sequence.name!r} checks objects in physics: it needs the in-process "
                         "simulator (packing plan or benchmark) or sim_node's packing/try_placement")
    return sequence.rank_with_trials(state, simulator, decisions)


def _execute(
    instance: ObjectInstance, decision: PlacementDecision, simulator: EpisodeSimulator, box_height: float,
    plan: PackingPlan,
) -> PlacementOutcome | None:
    """Simulate a decided placement; None (and a skipped entry) when it is over the lid or fails in the engine."""
    if over_lid(decision.top_height, box_height):
        plan.skipped.append(_skip(instance, "placement over the lid"))
        return None
    try:
        return simulator.place(instance, decision.position, decision.quaternion)
    except ENGINE_ERRORS as err:  # a broken object must not lose the rest of the plan
        LOG.error("placing object %d (%s) failed: %s", instance.instance_id, instance.model.name, err)
        plan.skipped.append(_skip(instance, f"simulation failed: {err}"))
        return None


def _skip(instance: ObjectInstance, reason: str) -> dict[str, Any]:
    """A plan's skipped entry."""
    return {"object_id": instance.instance_id, "name": instance.model.name, "reason": reason}


def _planned_placement(
    step: int, instance: ObjectInstance, decision: PlacementDecision, outcome: PlacementOutcome, planning_time: float
) -> PlannedPlacement:
    return PlannedPlacement(
        step=step,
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


def episode_metrics(
    plan: PackingPlan, packed_volume: float, box_heightmap: np.ndarray, config: PackingConfig
) -> EpisodeMetrics:
    """C, P, S, objects packed, latency per object and J of a finished episode."""
    terms = objective_terms(packed_volume, box_heightmap, [placement.stable for placement in plan.placements], config)
    latency = float(np.mean([x.planning_time_s for x in plan.placements])) if plan.placements else 0.0
    packed = sum(1 for x in plan.placements if x.inside_box)
    return EpisodeMetrics(terms.compactness, terms.pyramidality, terms.stability, packed, latency, terms.objective)
