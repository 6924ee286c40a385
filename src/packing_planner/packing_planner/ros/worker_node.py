"""worker_node: the placement policy behind a ROS service.

Service
  packing/plan_placement   packing_msgs/srv/PlanPlacement: the box heightmap and one
                           object (its catalog entry) in, a box-frame pose of the
                           object's canonical origin out (origin at the inner bottom
                           corner of the box, z up), or found=false when it fits nowhere
                           (an object larger than the box in every axis-aligned
                           orientation is answered so at once); a scale outside
                           limits.min_scale..max_scale is refused. The physics teachers
                           (hm-check, hm-settled) try their candidates in the request's
                           scene (scene_id) through sim_node's packing/try_placement
Parameters
  config_file and the fields of the config sections it reads (box, orientations, heightmaps,
  heuristics, objective, limits; see packing_sim.ros_config);
  placement_policy (hm | stable-hm | packit | random | random-legal | hm-j | hm-contact, or the learned pp): used
  when a request names none; trial_timeout (s, per physics trial, 10: keep it under the manager's
  call_timeout, so that a silent sim_node is the one named); heightmap_cache_mb: megabytes of
  per-orientation object heightmaps kept (LRU); worker_checkpoint: the checkpoint of a learned
  placement_policy, read once at start (empty: a heuristic, or for pp the shipped
  packing_planner/checkpoints/worker.pt).
"""
from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import replace

import numpy as np
from packing_msgs.msg import Placement
from packing_msgs.srv import ApplyPlacement, PlanPlacement
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from packing_msgs_py import MessageValidationError, image_to_heightmap, pose_to_msg
from packing_sim.node_runner import run_node, service_callback
from packing_sim.config import BoxSpec, ConfigError
from packing_planner.settings import PackingConfig
from packing_sim.object_model import MeshError, ObjectInstance
from packing_sim.object_sets import instance_with_collision
from packing_sim.object_views import ObjectHeightmapError
from packing_sim.ros_config import declare_config_parameters, declare_node_parameter

from packing_planner.evaluation.episode import PlacementDecision, PolicyPlacer, policy_geometry
from packing_planner.geometry.box_heightmap import HeightmapError, validate_heightmap
from packing_planner.geometry.object_heightmaps import OrientedHeightmaps, oriented_heightmaps
from packing_planner.geometry.orientations import orientation_set
from packing_planner.policies.base import PlacementPolicy, PlacementTrials
from packing_planner.policies.methods import (
    PLACEMENTS,
    CheckpointError,
    NodePolicies,
    UnknownMethodError,
    node_placements,
)
from packing_planner.ros.remote import (
    Cancellation,
    RemoteCallError,
    RemoteTrials,
    ServiceCaller,
    catalog_instance,
    without_views,
)

WORKER_SECTIONS = ("box", "orientations", "heightmaps", "heuristics", "objective", "limits")  # what it reads
EPISODE_POLICIES = 16  # (episode, policy, seed) instances kept, so random draws continue per episode
EXECUTOR_THREADS = 2  # a placement request, and the physics trials it waits for


class PlacementRequestError(ValueError):
    """A placement request is malformed (heightmap, object or policy name)."""


class PlacementWorker:
    """The ROS-free work of worker_node: cached object heightmaps and policy instances.

    The default policy's checkpoint (a learned one's) is read here, once; every
    episode's policy instance shares the loaded model.
    """

    def __init__(
        self, config: PackingConfig, default_policy: str, cache_mb: float = 256.0, checkpoint: str | None = None
    ) -> None:
        self.config = config
        if default_policy in PLACEMENTS and default_policy not in node_placements():
            raise UnknownMethodError(
                f"placement_policy {default_policy!r} checks candidates in physics, which a request without a "
                f"scene cannot give it: use one of {', '.join(node_placements())} (a request may still name it)"
            )
        self.policies = NodePolicies("placement", PLACEMENTS, default_policy, checkpoint)
        self.cache_bytes = max(0.0, cache_mb) * 1e6
        self._orientations = orientation_set(config.orientations)
        self._heightmaps: OrderedDict[tuple[str, float, str], list[OrientedHeightmaps]] = OrderedDict()
        self._policies: OrderedDict[tuple[str, str, int], PlacementPolicy] = OrderedDict()

    def decide(
        self, box_heightmap: np.ndarray, instance: ObjectInstance, center_of_mass: np.ndarray, policy_name: str,
        seed: int, episode_id: str, trials: PlacementTrials | None = None,
    ) -> PlacementDecision | None:
        """The policy's placement of `instance` on a validated box heightmap (None: nowhere legal).

        center_of_mass: of the scaled instance, canonical frame, as the catalog gives it.
        `trials`: where a physics teacher tries its candidates (the request's scene).
        """
        name = policy_name or self.policies.default
        policy = self.policy(name, seed, episode_id)
        if hasattr(policy, "choose_with_trials") and trials is None:
            raise PlacementRequestError(
                f"placement policy {name!r} checks its candidates in physics: name sim_node's scene in scene_id "
                "(ResetScene's answer; plan_packing sends it)"
            )
        self.check_size(instance)
        if not fits_the_box(instance.extents, self.config.box):
            return None
        geometry = policy_geometry(policy, self.config)
        maps = {instance.instance_id: self.heightmaps(instance, center_of_mass, geometry)}
        decision = PolicyPlacer(policy, maps, self.config.box.pixel_size, trials).decide(box_heightmap, instance)
        return None if decision is None else replace(decision, object_geometry=geometry)

    def box_heightmap(self, image) -> np.ndarray:
        """The request's box heightmap, checked against the configured box (shape, NaN, range)."""
        box = self.config.box
        try:
            heightmap = image_to_heightmap(image, expected_shape=box.shape)
            return validate_heightmap(heightmap, box.shape, box.height)
        except (MessageValidationError, HeightmapError) as err:
            raise PlacementRequestError(f"box_heightmap: {err}") from err

    def check_size(self, instance: ObjectInstance) -> None:
        """PlacementRequestError when the instance's scale is outside limits.min_scale..max_scale."""
        limits = self.config.limits
        if not limits.min_scale <= instance.scale <= limits.max_scale:
            raise PlacementRequestError(
                f"object {instance.instance_id}: scale {instance.scale:g} is outside {limits.min_scale:g}.."
                f"{limits.max_scale:g} (limits.min_scale, limits.max_scale)"
            )

    def cached_bytes(self) -> int:
        """Bytes of the cached object heightmaps."""
        return sum(_maps_bytes(maps) for maps in self._heightmaps.values())

    def heightmaps(
        self, instance: ObjectInstance, center_of_mass: np.ndarray, geometry: str = "visual"
    ) -> list[OrientedHeightmaps]:
        """Per-orientation heightmaps of an instance's visual mesh or collision shape ("collision": its
        convex decomposition, computed or loaded from the mesh cache), computed once per (mesh_path,
        scale, geometry), kept within cache_mb."""
        key = (instance.model.mesh_path, instance.scale, geometry)
        if key in self._heightmaps:
            self._heightmaps.move_to_end(key)
            return self._heightmaps[key]
        try:
            if geometry == "collision":
                instance = instance_with_collision(instance, self.config)
            mesh = instance.scaled_mesh(geometry)
        except (OSError, ValueError, MeshError) as err:
            raise PlacementRequestError(f"cannot load the {geometry} shape of mesh_path "
                                        f"{instance.model.mesh_path!r}: {err}") from err
        maps = oriented_heightmaps(
            mesh, self._orientations, self.config.box.pixel_size, self.config.heightmaps.height_quantum,
            center_of_mass,
        )
        self._heightmaps[key] = maps
        while len(self._heightmaps) > 1 and self.cached_bytes() > self.cache_bytes:
            self._heightmaps.popitem(last=False)
        if self.cached_bytes() > self.cache_bytes:  # this one alone is over the budget: not kept
            self._heightmaps.pop(key)
        return maps

    def policy(self, name: str, seed: int, episode_id: str) -> PlacementPolicy:
        """The policy instance of (episode_id, name, seed); episode_id "" is the long-lived one."""
        try:
            factory = self.policies.factory(name)
        except (UnknownMethodError, CheckpointError) as err:
            raise PlacementRequestError(str(err)) from err
        key = (episode_id, name, seed)
        if key in self._policies:
            self._policies.move_to_end(key)
        else:
            self._policies[key] = factory(self.config, seed)
            if len(self._policies) > EPISODE_POLICIES:
                self._policies.popitem(last=False)
        return self._policies[key]


def fits_the_box(extents, box: BoxSpec) -> bool:
    """Whether a box of these extents fits the box in some axis-aligned orientation (sides sorted)."""
    return all(side <= limit for side, limit in zip(sorted(extents), sorted((box.length, box.width, box.height))))


def _maps_bytes(maps: list[OrientedHeightmaps]) -> int:
    return sum(array.nbytes for oriented in maps for array in (oriented.top, oriented.bottom))


class WorkerNode(Node):
    """ROS front of PlacementWorker (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__("worker_node")
        config = declare_config_parameters(self, PackingConfig, sections=WORKER_SECTIONS)
        policy = declare_node_parameter(
            self, "placement_policy", "hm",
            f"placement policy when a request names none: {', '.join(node_placements())}",
        )
        cache_mb = declare_node_parameter(
            self, "heightmap_cache_mb", 256.0, "megabytes of per-orientation object heightmaps cached (LRU)"
        )
        checkpoint = declare_node_parameter(
            self, "worker_checkpoint", "", "checkpoint of a learned placement_policy (read once at start)"
        )
        trial_timeout = float(declare_node_parameter(
            self, "trial_timeout", 10.0, "s, per physics trial; under the manager's call_timeout"
        ))
        self.worker = PlacementWorker(config, policy, cache_mb, checkpoint)
        self.try_caller = ServiceCaller(self, ApplyPlacement, "packing/try_placement", "sim_node", trial_timeout,
                                        ReentrantCallbackGroup(), idempotent=True, timeout_parameter="trial_timeout")
        self.create_service(PlanPlacement, "packing/plan_placement", self.on_plan_placement)
        self.get_logger().info(f"ready: packing/plan_placement (default policy {policy})")

    @service_callback("plan_placement",
                      (PlacementRequestError, MessageValidationError, ObjectHeightmapError, RemoteCallError))
    def on_plan_placement(
        self, request: PlanPlacement.Request, response: PlanPlacement.Response
    ) -> PlanPlacement.Response:
        start = time.perf_counter()
        box_heightmap = self.worker.box_heightmap(request.box_heightmap)
        instance = catalog_instance(request.object)
        com = request.object.center_of_mass
        trials = None
        if request.scene_id:
            trials = RemoteTrials(self.try_caller, {instance.instance_id: without_views(request.object)},
                                  request.scene_id, Cancellation())
        decision = self.worker.decide(
            box_heightmap, instance, np.array([com.x, com.y, com.z]), request.placement_policy,
            int(request.seed), request.episode_id, trials,
        )
        response.success = True
        response.found = decision is not None
        if decision is None:
            response.message = f"object {instance.instance_id} fits nowhere legal"
            return response
        response.placement = Placement(
            object_id=instance.instance_id, object_name=request.object.name, mesh_path=instance.model.mesh_path,
            scale=instance.scale, pose=pose_to_msg(decision.position, decision.quaternion),
            orientation_index=decision.orientation_index, score=decision.score,
            planning_time=time.perf_counter() - start,
        )
        response.top_height = decision.top_height
        response.object_geometry = decision.object_geometry
        response.message = "placed"
        return response



def main(args: list[str] | None = None) -> None:
    """Run worker_node until SIGINT/SIGTERM."""
    run_node("worker_node", WorkerNode, (ConfigError, UnknownMethodError, CheckpointError), args,
             threads=EXECUTOR_THREADS)


if __name__ == "__main__":
    main()
