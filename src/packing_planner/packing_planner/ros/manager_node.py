"""manager_node: the sequence policy and whole-episode planning behind ROS services.

Services
  plan_packing             packing_msgs/srv/PlanPacking: reset sim_node's scene with the
                           named objects (holding it for this plan), then run the same
                           episode loop as `packing plan` (sequence policy here, placement
                           by worker_node, physics by sim_node); answers placements, metrics,
                           unpacked ids and every object not planned with its reason. A
                           physics teacher (sequence: bestfit-check, sp-check; placement:
                           hm-check, hm-settled) tries its choices in the plan's scene
                           through sim_node's packing/try_placement
  packing/select_object    packing_msgs/srv/SelectObject: the next object among candidates
                           (parameter sequence_policy, among the top_k largest bounding boxes)
Action
  pack                     packing_msgs/action/Pack: the same plan as plan_packing, with
                           feedback per placement and cancellation (the result keeps the
                           placements made before the cancel)
One plan runs at a time (a second is answered "busy"). A plan whose worker or sim node
stops answering ends with success=false naming the node, within call_timeout, and keeps
the placements made so far; on SIGINT/SIGTERM a running plan is answered "cancelled" first.
Topics
  packing/planned_placements   packing_msgs/Placement, each placement as it is decided
  packing/plan                 packing_msgs/PlacementArray, the last plan (transient local)
  packing/markers              visualization_msgs/MarkerArray, box and packed objects (transient local)
All names are relative: `-r __ns:=/robot2` moves the whole suite.
Parameters
  config_file and the fields of the config sections it reads (box, orientations, objective,
  heightmaps, heuristics, top_k, top_k_irregular, limits; see packing_sim.ros_config); sequence_policy
  (select_object's: bbox | volume | random | bestfit, or the learned sp); method (used when a request
  names none); call_timeout (s, per placement or physics call); reset_timeout (s, scene reset:
  preprocesses meshes on a cold cache); manager_checkpoint (the checkpoint of a learned
  sequence_policy, read once at start; empty: a heuristic, or for sp the shipped
  packing_planner/checkpoints/manager.pt).
Poses are box-frame poses (origin at the inner bottom corner, z up) of each object's
canonical origin.
"""
from __future__ import annotations

import math
import os
import threading
import time
import uuid
from typing import Callable, Mapping, Sequence

import numpy as np
from geometry_msgs.msg import Point
from packing_msgs.action import Pack
from packing_msgs.msg import Placement, PlacementArray
from packing_msgs.srv import ApplyPlacement, PlanPacking, PlanPlacement, ReleaseScene, ResetScene, SelectObject
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import Marker, MarkerArray

from packing_msgs_py import (
    MessageValidationError,
    image_to_heightmap,
    msg_to_object_views,
    placement_to_msg,
    placements_to_array,
    plan_to_response,
    pose_to_msg,
)
from packing_msgs_py.plan import PackingPlan, PlannedPlacement
from packing_msgs_py.scene_hold import plan_holder
from packing_sim.case_spec import CaseSpec, CaseSpecError, case_spec_from_request, check_case_spec
from packing_sim.node_runner import action_callback, failed_response, run_node, service_callback
from packing_sim.config import BoxSpec, ConfigError
from packing_planner.settings import PackingConfig
from packing_sim.object_model import ObjectInstance
from packing_sim.ros_config import declare_config_parameters, declare_node_parameter

from packing_planner.evaluation.episode import run_episode
from packing_planner.geometry.box_heightmap import HeightmapError, validate_heightmap
from packing_planner.policies.base import SequencePolicy
from packing_planner.policies.methods import (
    DEFAULT_METHOD,
    CheckpointError,
    SEQUENCES,
    NodePolicies,
    UnknownMethodError,
    method_parts,
    node_sequences,
)
from packing_planner.policies.state import ObjectViewCache, PackingState, candidate_count, top_k_by_bbox
from packing_planner.ros.remote import (
    Cancellation,
    RemoteCallError,
    RemotePlacer,
    RemoteRequestError,
    RemoteSimulator,
    RemoteTrials,
    ServiceCaller,
    catalog_instance,
)

BOX_FRAME = "box"

EXECUTOR_THREADS = 6  # one plan at a time, the service responses it waits for, action bookkeeping
# what it reads: the episode loop, its metrics and the sequence policies (sim_node owns physics and objects)
MANAGER_SECTIONS = ("box", "orientations", "objective", "heightmaps", "heuristics", "top_k", "top_k_irregular",
                    "limits")
RELEASE_TIMEOUT = 2.0  # s for sim_node to answer a release (a hold lapses by itself anyway)
MIN_HOLD_S = 60.0  # a plan's hold on the scene lapses after this long (or 3 call_timeouts) without a call
LATCHED_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)
SEQUENCE_SCORES: dict[str, Callable[[ObjectInstance], float]] = {
    "bbox": lambda instance: instance.bbox_volume,
    "volume": lambda instance: instance.volume,
    "random": lambda instance: 0.0,
}


PlacementCallback = Callable[[PlannedPlacement, PackingPlan], None]  # (placement just made, the plan so far)


class PlanRequestError(ValueError):
    """A PlanPacking or SelectObject request is malformed; the text says what to fix."""


PLAN_ERRORS = (PlanRequestError, RemoteCallError, RemoteRequestError, MessageValidationError, HeightmapError)


def checked_plan_request(request, default_method: str, config: PackingConfig) -> tuple[str, CaseSpec]:
    """(method, case spec) of a PlanPacking request or Pack goal, or PlanRequestError naming the problem."""
    method = request.method or default_method
    try:
        sequence, placement = method_parts(method)
        spec = case_spec_from_request(request)
        check_case_spec(spec, config.limits)
    except (UnknownMethodError, CaseSpecError) as err:
        raise PlanRequestError(str(err)) from err
    if not (math.isfinite(request.time_budget) and request.time_budget >= 0):
        raise PlanRequestError(
            f"time_budget must be 0 (none) or a positive number of seconds, got {request.time_budget}")
    return method, spec


def set_name_of(spec: CaseSpec) -> str:
    """How a plan names its object source: the set, "named" objects or "meshes"."""
    if spec.object_names:
        return "named"
    return "meshes" if spec.mesh_paths else spec.object_set


def considered_candidates(candidates: Sequence[ObjectInstance], config: PackingConfig) -> list[ObjectInstance]:
    """The candidates a select_object request chooses among: the episode's top-K by bounding box."""
    return top_k_by_bbox(candidates, candidate_count(candidates, config.top_k, config.top_k_irregular))


def select_object(
    policy: SequencePolicy, policy_name: str, box_heightmap: np.ndarray, candidates: Sequence[ObjectInstance],
    config: PackingConfig, views: Mapping[int, np.ndarray] | None = None,
) -> tuple[ObjectInstance, float]:
    """The policy's first choice among the episode's top-K candidates, and its score (m^3; 0 if it has none).

    `views` (by instance id) are the candidates' principal views as the request sent them; a learned
    policy computes those of the others from their meshes.
    """
    largest = considered_candidates(candidates, config)
    sent = {o.instance_id: (o, views[o.instance_id]) for o in largest if o.instance_id in (views or {})}
    try:
        cache = ObjectViewCache(config.box.pixel_size, sent)
    except ValueError as err:
        raise PlanRequestError(str(err)) from err
    state = PackingState(box_heightmap, tuple(largest), 0.0, (), len(largest), cache)
    chosen = policy.rank(state)[0]
    score = SEQUENCE_SCORES.get(policy_name)
    return chosen, float(score(chosen)) if score else 0.0


def plan_markers(placements: Sequence[PlannedPlacement], box: BoxSpec, stamp) -> MarkerArray:
    """RViz markers in frame "box": the box edges and each packed object's mesh at its settled pose."""
    markers = [Marker(action=Marker.DELETEALL)]
    edges = Marker(type=Marker.LINE_LIST, ns="box", id=0, action=Marker.ADD)
    corners = [Point(x=x, y=y, z=z) for x in (0.0, box.length) for y in (0.0, box.width) for z in (0.0, box.height)]
    for index, first in enumerate(corners):
        for second in corners[index + 1:]:
            if [first.x == second.x, first.y == second.y, first.z == second.z].count(False) == 1:  # an edge
                edges.points += [first, second]
    edges.pose.orientation.w = 1.0
    edges.scale.x = 0.003
    edges.color.r = edges.color.g = edges.color.b = 0.3
    edges.color.a = 1.0
    markers.append(edges)
    for placement in placements:
        if not placement.inside_box:
            continue
        mesh = Marker(type=Marker.MESH_RESOURCE, ns="objects", id=placement.object_id, action=Marker.ADD)
        mesh.mesh_resource = f"file://{placement.mesh_path}"
        mesh.pose = pose_to_msg(placement.settled_position, placement.settled_quaternion)
        mesh.scale.x = mesh.scale.y = mesh.scale.z = placement.scale
        hue = (placement.object_id * 0.618034) % 1.0
        mesh.color.r, mesh.color.g, mesh.color.b = 0.3 + 0.6 * hue, 0.8 - 0.5 * hue, 0.5
        mesh.color.a = 1.0
        markers.append(mesh)
    for marker in markers:
        marker.header.frame_id = BOX_FRAME
        marker.header.stamp = stamp
    return MarkerArray(markers=markers)


class ManagerNode(Node):
    """ROS front of the episode loop and the sequence policy (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__("manager_node")
        self.config: PackingConfig = declare_config_parameters(self, PackingConfig, sections=MANAGER_SECTIONS)
        self.sequence_name = declare_node_parameter(
            self, "sequence_policy", "bbox", f"select_object's sequence policy: {', '.join(node_sequences())}"
        )
        checkpoint = declare_node_parameter(
            self, "manager_checkpoint", "", "checkpoint of a learned sequence_policy (read once at start)"
        )
        if self.sequence_name in SEQUENCES and self.sequence_name not in node_sequences():
            raise UnknownMethodError(
                f"sequence_policy {self.sequence_name!r} checks the placements of its objects (in physics or with "
                f"the stability critic), which select_object has none of: use one of {', '.join(node_sequences())} "
                "(a plan may still name it)"
            )
        self.sequences = NodePolicies("sequence", SEQUENCES, self.sequence_name, checkpoint)
        self.sequence_policy = self.sequences.factory(self.sequence_name)(self.config, 0)
        self.default_method = declare_node_parameter(self, "method", DEFAULT_METHOD, "method when a request names none")
        self.call_timeout = float(declare_node_parameter(
            self, "call_timeout", 30.0, "s, per placement or physics call"
        ))
        reset_timeout = float(declare_node_parameter(
            self, "reset_timeout", 300.0, "s, per scene reset (preprocesses meshes on a cold cache)"
        ))
        group = ReentrantCallbackGroup()
        self.reset_caller = ServiceCaller(self, ResetScene, "packing/reset_scene", "sim_node", reset_timeout, group)
        self.apply_caller = ServiceCaller(
            self, ApplyPlacement, "packing/apply_placement", "sim_node", self.call_timeout, group
        )
        self.try_caller = ServiceCaller(
            self, ApplyPlacement, "packing/try_placement", "sim_node", self.call_timeout, group, idempotent=True
        )
        self.release_caller = ServiceCaller(
            self, ReleaseScene, "packing/release_scene", "sim_node", RELEASE_TIMEOUT, group
        )
        self.worker_caller = ServiceCaller(
            self, PlanPlacement, "packing/plan_placement", "worker_node", self.call_timeout, group, idempotent=True
        )
        self.placement_publisher = self.create_publisher(Placement, "packing/planned_placements", 100)
        self.plan_publisher = self.create_publisher(PlacementArray, "packing/plan", LATCHED_QOS)
        self.marker_publisher = self.create_publisher(MarkerArray, "packing/markers", LATCHED_QOS)
        self.planning = threading.Lock()
        self.cancellation: Cancellation | None = None  # the running plan's
        self.shutting_down = False
        self.owner = f"{self.get_fully_qualified_name()}[{os.getpid()}]"  # names this process's holds
        self.create_service(PlanPacking, "plan_packing", self.on_plan_packing, callback_group=group)
        self.create_service(SelectObject, "packing/select_object", self.on_select_object, callback_group=group)
        self.pack_server = ActionServer(
            self, Pack, "pack", execute_callback=self.on_pack, goal_callback=lambda goal: GoalResponse.ACCEPT,
            cancel_callback=lambda goal_handle: CancelResponse.ACCEPT, callback_group=group,
        )
        self.get_logger().info("ready: plan_packing, pack (action), packing/select_object")

    def cancel_work(self, reason: str) -> None:
        """Stop the running plan at its next call (run_node calls this on SIGINT/SIGTERM)."""
        self.shutting_down = True
        if self.cancellation is not None:
            self.cancellation.cancel(reason)

    @service_callback("select_object", (MessageValidationError, HeightmapError, PlanRequestError))
    def on_select_object(self, request: SelectObject.Request, response: SelectObject.Response) -> SelectObject.Response:
        box = self.config.box
        heightmap = image_to_heightmap(request.box_heightmap, box.shape)
        box_heightmap = validate_heightmap(heightmap, box.shape, box.height)
        candidates = [catalog_instance(views) for views in request.candidates]
        if not candidates:
            raise PlanRequestError("no candidates: send the objects still waiting to be packed")
        if len(candidates) > self.config.limits.max_items:
            raise PlanRequestError(
                f"{len(candidates)} candidates; the limit is {self.config.limits.max_items} (limits.max_items)"
            )
        ids = [c.instance_id for c in candidates]
        if len(set(ids)) != len(ids):
            raise PlanRequestError(f"candidate object ids must be unique, got {ids}")
        considered = {o.instance_id for o in considered_candidates(candidates, self.config)}
        views = {c.instance_id: msg_to_object_views(msg)["views"] for c, msg in zip(candidates, request.candidates)
                 if msg.views and c.instance_id in considered}  # the others' views are never read
        chosen, score = select_object(self.sequence_policy, self.sequence_name, box_heightmap, candidates,
                                      self.config, views)
        response.success = True
        response.object_id = chosen.instance_id
        response.score = score
        response.message = f"{self.sequence_name}: object {chosen.instance_id} ({chosen.model.name})"
        return response

    @service_callback("plan_packing", PLAN_ERRORS)
    def on_plan_packing(self, request: PlanPacking.Request, response: PlanPacking.Response) -> PlanPacking.Response:
        plan = self.run_plan(request, Cancellation())
        if plan is None:
            return failed_response(self, response, "plan_packing: busy with another plan; call again when it is answered")
        plan_to_response(plan, response)
        return response

    @action_callback("pack", PLAN_ERRORS, Pack.Result)
    def on_pack(self, goal_handle, result: Pack.Result) -> None:
        """The pack action: plan_packing's plan with feedback per placement; a cancel ends it early."""
        cancellation = Cancellation()
        cancellation.watch(lambda: "cancelled by the client" if goal_handle.is_cancel_requested else "")

        def feedback(placed: PlannedPlacement, plan: PackingPlan) -> None:
            goal_handle.publish_feedback(Pack.Feedback(
                placement=placement_to_msg(placed), placed=len(plan.placements), total=plan.items,
            ))

        plan = self.run_plan(goal_handle.request, cancellation, feedback)
        if plan is None:
            result.success, result.message = False, "pack: busy with another plan; send the goal again later"
        else:
            plan_to_response(plan, result)

    def run_plan(
        self, request, cancellation: Cancellation, on_placement: PlacementCallback | None = None
    ) -> PackingPlan | None:
        """Check and plan a PlanPacking request or Pack goal, publish it; None when another plan runs."""
        if not self.planning.acquire(blocking=False):
            return None
        callers = (self.reset_caller, self.worker_caller, self.apply_caller, self.try_caller)
        for caller in callers:
            caller.reset_statistics()
        try:
            method, spec = checked_plan_request(request, self.default_method, self.config)
            if request.time_budget > 0:
                cancellation.deadline = time.monotonic() + request.time_budget
            self.cancellation = cancellation
            plan = self.plan(method, spec, cancellation, on_placement, bool(request.execute))
        finally:
            self.cancellation = None
            self.planning.release()
        stamp = self.get_clock().now().to_msg()
        self.plan_publisher.publish(placements_to_array(plan.placements, BOX_FRAME, stamp))
        self.marker_publisher.publish(plan_markers(plan.placements, self.config.box, stamp))
        self.get_logger().info(
            f"{plan.interrupted or 'planned'}: {len(plan.placements)} placements; "
            f"{', '.join(caller.time_report() for caller in callers)}"
        )
        return plan

    def plan(
        self, method: str, spec: CaseSpec, cancellation: Cancellation, on_placement: PlacementCallback | None = None,
        with_arm: bool = False,
    ) -> PackingPlan:
        """Reset (and hold) sim_node's scene to the spec's case and run the episode over the services.

        `with_arm`: closed loop, sim_node's UR5 carries out each placement.
        """
        plan_id = plan_holder(self.owner)
        reset = ResetScene.Request(
            object_names=list(spec.object_names), object_set=spec.object_set, items=spec.items, seed=spec.seed,
            mesh_paths=list(spec.mesh_paths), mesh_scale=spec.mesh_scale, skip_views=True,  # heuristics need no views
            holder=plan_id, hold_timeout=max(MIN_HOLD_S, 3 * self.call_timeout), with_arm=with_arm,
        )
        scene = self.reset_caller.call(reset, cancellation=cancellation)
        if not scene.success:
            raise RemoteRequestError(f"sim_node: {scene.message}")
        try:
            objects = {views.object_id: views for views in scene.catalog.objects}
            case = [catalog_instance(views) for views in scene.catalog.objects]
            sequence_name, placement_name = method_parts(method)
            try:
                sequence = self.sequences.factory(sequence_name)(self.config, spec.seed)
            except CheckpointError as err:
                raise PlanRequestError(str(err)) from err
            simulator = RemoteSimulator(
                self.apply_caller, image_to_heightmap(scene.box_heightmap), objects, scene.scene_id, cancellation,
                trials=RemoteTrials(self.try_caller, objects, scene.scene_id, cancellation),
            )
            placer = RemotePlacer(self.worker_caller, objects, placement_name, spec.seed, uuid.uuid4().hex,
                                  cancellation, scene_id=scene.scene_id)
            plan = PackingPlan(method=method, set_name=set_name_of(spec), seed=spec.seed,
                               items=len(case) + len(scene.skipped))
            plan.skipped = [{"object_id": -1, "name": item.name, "reason": item.reason} for item in scene.skipped]

            def placed(placement: PlannedPlacement) -> None:
                self.placement_publisher.publish(placement_to_msg(placement))
                if on_placement is not None:
                    on_placement(placement, plan)

            plan, _ = run_episode(
                case, sequence, placer, simulator, self.config, plan, on_placement=placed,
                deadline=cancellation.deadline,
            )
            return plan
        finally:
            self._release(scene.scene_id)

    def _release(self, scene_id: str) -> None:
        """End this plan's hold on the scene (best effort: a hold also lapses, and this manager's next
        plan takes it over). Not while shutting down: sim_node may be stopping too."""
        if self.shutting_down:
            return
        try:
            answer = self.release_caller.call(ReleaseScene.Request(scene_id=scene_id))
            if not answer.success:
                self.get_logger().warning(f"release_scene: {answer.message}")
        except RemoteCallError as err:
            self.get_logger().warning(f"release_scene: {err}")


def main(args: list[str] | None = None) -> None:
    """Run manager_node until SIGINT/SIGTERM."""
    run_node(
        "manager_node", ManagerNode, (ConfigError, UnknownMethodError, CheckpointError), args, threads=EXECUTOR_THREADS
    )


if __name__ == "__main__":
    main()
