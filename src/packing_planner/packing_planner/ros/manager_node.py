"""manager_node: the sequence policy and whole-episode planning behind ROS services.

Services
  /plan_packing            packing_msgs/srv/PlanPacking: reset sim_node's scene with the
                           named objects, then run the same episode loop as `packing
                           plan` (sequence policy here, placement by worker_node, physics
                           by sim_node); answers placements, metrics, unpacked ids
  /packing/select_object   packing_msgs/srv/SelectObject: the next object among candidates
                           (parameter sequence_policy, among the top_k largest bounding boxes)
Topics
  /packing/planned_placements  packing_msgs/Placement, each placement as it is decided
  /packing/plan                packing_msgs/PlacementArray, the last plan (transient local)
  /packing/markers             visualization_msgs/MarkerArray, box and packed objects (transient local)
Parameters
  config_file and every PackingConfig field (see packing_sim.ros_config); sequence_policy
  (bbox | volume | random | bestfit, or the learned sp); method (used when a request names none);
  call_timeout (s, per placement or physics call); reset_timeout (s, scene reset: preprocesses
  meshes on a cold cache); manager_checkpoint (the checkpoint of a learned sequence_policy, read
  once at start; empty: a heuristic, or for sp the shipped packing_planner/checkpoints/manager.pt).
Poses are box-frame poses (origin at the inner bottom corner, z up) of each object's
canonical origin.
"""
from __future__ import annotations

import math
import threading
import time
import uuid
from typing import Callable, Sequence

import numpy as np
from geometry_msgs.msg import Point
from packing_msgs.msg import Placement, PlacementArray
from packing_msgs.srv import ApplyPlacement, PlanPacking, PlanPlacement, ResetScene, SelectObject
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import Marker, MarkerArray

from packing_msgs_py import (
    MessageValidationError,
    image_to_heightmap,
    placement_to_msg,
    placements_to_array,
    plan_to_response,
    pose_to_msg,
)
from packing_msgs_py.plan import PackingPlan, PlannedPlacement
from packing_sim.case_spec import CaseSpec, CaseSpecError, case_spec_from_request, check_case_spec
from packing_sim.node_runner import failed_response, run_node, service_callback
from packing_sim.config import BoxSpec, ConfigError
from packing_planner.settings import PackingConfig
from packing_sim.object_model import ObjectInstance
from packing_sim.ros_config import declare_config_parameters, declare_node_parameter

from packing_planner.evaluation.episode import run_episode
from packing_planner.geometry.box_heightmap import HeightmapError, validate_heightmap
from packing_planner.policies.base import SequencePolicy
from packing_planner.policies.methods import (
    BEST_HEURISTIC,
    SEQUENCES,
    CheckpointError,
    NodePolicies,
    UnknownMethodError,
    method_parts,
)
from packing_planner.policies.state import ObjectViewCache, PackingState, top_k_by_bbox
from packing_planner.ros.remote import (
    RemoteCallError,
    RemotePlacer,
    RemoteRequestError,
    RemoteSimulator,
    ServiceCaller,
    catalog_instance,
)

BOX_FRAME = "box"

EXECUTOR_THREADS = 4  # one plan at a time, plus the service responses it waits for
LATCHED_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)
SEQUENCE_SCORES: dict[str, Callable[[ObjectInstance], float]] = {
    "bbox": lambda instance: instance.bbox_volume,
    "volume": lambda instance: instance.volume,
    "random": lambda instance: 0.0,
}


class PlanRequestError(ValueError):
    """A PlanPacking or SelectObject request is malformed; the text says what to fix."""


PLAN_ERRORS = (PlanRequestError, RemoteCallError, RemoteRequestError, MessageValidationError, HeightmapError)


def checked_plan_request(request: PlanPacking.Request, default_method: str) -> tuple[str, CaseSpec]:
    """(method, case spec) of a PlanPacking request, or PlanRequestError naming the problem."""
    method = request.method or default_method
    try:
        method_parts(method)
        spec = case_spec_from_request(request)
        check_case_spec(spec)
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


def select_object(
    policy: SequencePolicy, policy_name: str, box_heightmap: np.ndarray, candidates: Sequence[ObjectInstance],
    config: PackingConfig,
) -> tuple[ObjectInstance, float]:
    """The policy's first choice among the episode's top-K candidates, and its score (m^3; 0 if it has none)."""
    largest = top_k_by_bbox(candidates, config.top_k)
    state = PackingState(box_heightmap, tuple(largest), 0.0, (), config.top_k, ObjectViewCache(config.box.pixel_size))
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
        self.config: PackingConfig = declare_config_parameters(self, PackingConfig)
        self.sequence_name = declare_node_parameter(
            self, "sequence_policy", "bbox", f"select_object's sequence policy: {', '.join(SEQUENCES)}"
        )
        checkpoint = declare_node_parameter(
            self, "manager_checkpoint", "", "checkpoint of a learned sequence_policy (read once at start)"
        )
        self.sequences = NodePolicies("sequence", SEQUENCES, self.sequence_name, checkpoint)
        self.sequence_policy = self.sequences.factory(self.sequence_name)(self.config, 0)
        self.default_method = declare_node_parameter(self, "method", BEST_HEURISTIC, "method when a request names none")
        call_timeout = float(declare_node_parameter(self, "call_timeout", 30.0, "s, per placement or physics call"))
        reset_timeout = float(declare_node_parameter(
            self, "reset_timeout", 300.0, "s, per scene reset (preprocesses meshes on a cold cache)"
        ))
        group = ReentrantCallbackGroup()
        self.reset_caller = ServiceCaller(self, ResetScene, "/packing/reset_scene", "sim_node", reset_timeout, group)
        self.apply_caller = ServiceCaller(
            self, ApplyPlacement, "/packing/apply_placement", "sim_node", call_timeout, group
        )
        self.worker_caller = ServiceCaller(
            self, PlanPlacement, "/packing/plan_placement", "worker_node", call_timeout, group
        )
        self.placement_publisher = self.create_publisher(Placement, "/packing/planned_placements", 100)
        self.plan_publisher = self.create_publisher(PlacementArray, "/packing/plan", LATCHED_QOS)
        self.marker_publisher = self.create_publisher(MarkerArray, "/packing/markers", LATCHED_QOS)
        self.planning = threading.Lock()
        self.create_service(PlanPacking, "/plan_packing", self.on_plan_packing, callback_group=group)
        self.create_service(SelectObject, "/packing/select_object", self.on_select_object, callback_group=group)
        self.get_logger().info("ready: /plan_packing, /packing/select_object")

    @service_callback("select_object", (MessageValidationError, HeightmapError, PlanRequestError))
    def on_select_object(self, request: SelectObject.Request, response: SelectObject.Response) -> SelectObject.Response:
        box = self.config.box
        heightmap = image_to_heightmap(request.box_heightmap, box.shape)
        box_heightmap = validate_heightmap(heightmap, box.shape, box.height)
        candidates = [catalog_instance(views) for views in request.candidates]
        if not candidates:
            raise PlanRequestError("no candidates: send the objects still waiting to be packed")
        ids = [c.instance_id for c in candidates]
        if len(set(ids)) != len(ids):
            raise PlanRequestError(f"candidate object ids must be unique, got {ids}")
        chosen, score = select_object(self.sequence_policy, self.sequence_name, box_heightmap, candidates, self.config)
        response.success = True
        response.object_id = chosen.instance_id
        response.score = score
        response.message = f"{self.sequence_name}: object {chosen.instance_id} ({chosen.model.name})"
        return response

    @service_callback("plan_packing", PLAN_ERRORS)
    def on_plan_packing(self, request: PlanPacking.Request, response: PlanPacking.Response) -> PlanPacking.Response:
        if not self.planning.acquire(blocking=False):
            return failed_response(self, response, "plan_packing: busy with another plan; call again when it is answered")
        callers = (self.reset_caller, self.worker_caller, self.apply_caller)
        for caller in callers:
            caller.reset_statistics()
        try:
            method, spec = checked_plan_request(request, self.default_method)
            plan = self.plan(method, spec, request)
            plan_to_response(plan, response)
        finally:
            self.planning.release()
        stamp = self.get_clock().now().to_msg()
        self.plan_publisher.publish(placements_to_array(plan.placements, BOX_FRAME, stamp))
        self.marker_publisher.publish(plan_markers(plan.placements, self.config.box, stamp))
        self.get_logger().info(f"{response.message}; {', '.join(caller.time_report() for caller in callers)}")
        return response

    def plan(self, method: str, spec: CaseSpec, request: PlanPacking.Request) -> PackingPlan:
        """Reset sim_node's scene to the spec's case and run the episode over the services."""
        reset = ResetScene.Request(
            object_names=list(spec.object_names), object_set=spec.object_set, items=spec.items, seed=spec.seed,
            mesh_paths=list(spec.mesh_paths), mesh_scale=spec.mesh_scale, skip_views=True,  # heuristics need no views
        )
        scene = self.reset_caller.call(reset)
        if not scene.success:
            raise RemoteRequestError(f"sim_node: {scene.message}")
        objects = {views.object_id: views for views in scene.catalog.objects}
        case = [catalog_instance(views) for views in scene.catalog.objects]
        sequence_name, placement_name = method_parts(method)
        try:
            sequence = self.sequences.factory(sequence_name)(self.config, spec.seed)
        except CheckpointError as err:
            raise PlanRequestError(str(err)) from err
        simulator = RemoteSimulator(self.apply_caller, image_to_heightmap(scene.box_heightmap), objects)
        placer = RemotePlacer(self.worker_caller, objects, placement_name, spec.seed, uuid.uuid4().hex)
        plan = PackingPlan(method=method, set_name=set_name_of(spec), seed=spec.seed, items=len(case))
        deadline = time.monotonic() + request.time_budget if request.time_budget > 0 else None
        plan, _ = run_episode(
            case, sequence, placer, simulator, self.config, plan,
            on_placement=lambda placed: self.placement_publisher.publish(placement_to_msg(placed)),
            deadline=deadline,
        )
        return plan



def main(args: list[str] | None = None) -> None:
    """Run manager_node until SIGINT/SIGTERM."""
    run_node(
        "manager_node", ManagerNode, (ConfigError, UnknownMethodError, CheckpointError), args, threads=EXECUTOR_THREADS
    )


if __name__ == "__main__":
    main()
