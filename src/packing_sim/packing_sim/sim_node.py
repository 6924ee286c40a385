"""sim_node: the PyBullet packing scene behind two ROS services.

Services
  /packing/reset_scene      packing_msgs/srv/ResetScene: build the named case, empty the
                            box (a fresh PyBullet world), answer the object catalog (with
                            skip_views, without views: they are computed afterwards, while
                            the episode runs, and published with the catalog)
  /packing/apply_placement  packing_msgs/srv/ApplyPlacement: drop one object of the
                            scene at a planned pose, let it settle, answer the settled
                            pose and the new box heightmap
Topics (transient local, depth 1: a late subscriber gets the latest message)
  /packing/box_heightmap    sensor_msgs/Image 32FC1, metres, after every reset and placement
  /packing/object_catalog   packing_msgs/ObjectCatalog with the views, after every reset
Parameters
  config_file and every SceneConfig field (see packing_sim.ros_config);
  workers: processes for mesh preprocessing on a cold cache.
Poses are box-frame poses (origin at the inner bottom corner, z up) of each
object's canonical origin.
"""
from __future__ import annotations

import os
import threading
import traceback
from dataclasses import dataclass, field

import numpy as np
from packing_msgs.msg import ObjectCatalog, ObjectViews
from packing_msgs.srv import ApplyPlacement, ResetScene
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from packing_msgs_py import (
    MessageValidationError,
    catalog_to_msg,
    heightmap_to_image,
    msg_to_pose,
    object_views_to_msg,
    pose_to_msg,
)
from packing_sim.case_spec import CaseSpec, CaseSpecError, build_case, case_spec_from_request
from packing_sim.node_runner import run_node, service_callback
from packing_sim.config import ConfigError, SceneConfig
from packing_sim.mesh_sources import ObjectSourceError
from packing_sim.object_model import MeshError, ObjectInstance
from packing_sim.object_views import ObjectHeightmapError, square_principal_views
from packing_sim.ros_config import declare_config_parameters, declare_node_parameter
from packing_sim.simulator import PackingSimulator, PlacementOutcome, SimulationError

BOX_FRAME = "box"
LATCHED_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)


class SceneError(ValueError):
    """A request does not fit the current scene (no scene, unknown or repeated object id)."""


RESET_ERRORS = (CaseSpecError, MeshError, ObjectSourceError, ObjectHeightmapError)  # answered, not logged
APPLY_ERRORS = (SceneError, MessageValidationError, MeshError)


@dataclass
class Scene:
    """The current case in a simulator, and which of its objects were applied already."""

    simulator: PackingSimulator
    instances: dict[int, ObjectInstance]
    applied: set[int] = field(default_factory=set)


def object_views_message(instance: ObjectInstance, pixel_size: float, with_views: bool = True) -> ObjectViews:
    """The catalog entry of an instance: sizes, centre of mass and (with_views) its six principal
    views (front, rear, left, right, top, bottom) on a square canvas just big enough for it, at the
    box heightmap's pixel size."""
    views = square_principal_views(instance.scaled_mesh(), pixel_size) if with_views else None
    return object_views_to_msg(
        instance.instance_id, instance.model.name, instance.model.mesh_path, instance.scale, instance.volume,
        instance.extents, views, center_of_mass=instance.center_of_mass,
    )


class PackingScene:
    """The ROS-free work of sim_node: build cases, reset the world, apply placements."""

    def __init__(self, config: SceneConfig, workers: int = 1) -> None:
        self.config = config
        self.workers = workers
        self.scene: Scene | None = None

    def reset(self, spec: CaseSpec) -> tuple[list[ObjectInstance], list[str], np.ndarray]:
        """Build the case in a fresh simulator; (instances, skipped-mesh messages, box heightmap)."""
        instances, errors = build_case(self.config, spec, workers=self.workers)
        self.close()
        simulator = PackingSimulator(self.config.box, self.config.sim)
        self.scene = Scene(simulator, {instance.instance_id: instance for instance in instances})
        return instances, errors, simulator.scan_heightmap()

    def apply(self, object_id: int, position: np.ndarray, quaternion: tuple) -> tuple[PlacementOutcome, np.ndarray]:
        """Place one object of the scene; its outcome and the box heightmap after settling."""
        scene = self.scene
        if scene is None:
            raise SceneError("no scene yet: call /packing/reset_scene first")
        if object_id not in scene.instances:
            raise SceneError(
                f"object id {object_id} is not in the current scene (ids 0..{len(scene.instances) - 1})"
            )
        if object_id in scene.applied:
            raise SceneError(f"object {object_id} was placed already; reset the scene to place it again")
        scene.applied.add(object_id)
        outcome = scene.simulator.place(scene.instances[object_id], position, quaternion)
        return outcome, scene.simulator.scan_heightmap()

    def box_heightmap(self) -> np.ndarray:
        """The current box heightmap (an empty box before the first reset)."""
        if self.scene is None:
            return np.zeros(self.config.box.shape, dtype=np.float32)
        return self.scene.simulator.scan_heightmap()

    def close(self) -> None:
        if self.scene is not None:
            self.scene.simulator.close()
            self.scene = None


class SimNode(Node):
    """ROS front of PackingScene (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__("sim_node")
        self.config = declare_config_parameters(self, SceneConfig, partial=True)
        workers = declare_node_parameter(self, "workers", 1, "processes for mesh preprocessing on a cold cache")
        self.scene = PackingScene(self.config, workers)
        self.scene_generation = 0  # counts resets, so a late catalog of an old scene is not published
        self.generation_lock = threading.Lock()
        self.heightmap_publisher = self.create_publisher(Image, "/packing/box_heightmap", LATCHED_QOS)
        self.catalog_publisher = self.create_publisher(ObjectCatalog, "/packing/object_catalog", LATCHED_QOS)
        self.create_service(ResetScene, "/packing/reset_scene", self.on_reset_scene)
        self.create_service(ApplyPlacement, "/packing/apply_placement", self.on_apply_placement)
        self.heightmap_publisher.publish(heightmap_to_image(self.scene.box_heightmap(), BOX_FRAME))
        self.get_logger().info("ready: /packing/reset_scene, /packing/apply_placement")

    @service_callback("reset_scene", RESET_ERRORS)
    def on_reset_scene(self, request: ResetScene.Request, response: ResetScene.Response) -> ResetScene.Response:
        spec = case_spec_from_request(request)
        with self.generation_lock:
            self.scene_generation += 1
            generation = self.scene_generation
        instances, errors, heightmap = self.scene.reset(spec)
        catalog = self._catalog(instances, with_views=not request.skip_views)
        response.catalog = catalog
        response.box_heightmap = heightmap_to_image(heightmap, BOX_FRAME, self.get_clock().now())
        response.success = True
        response.message = f"scene with {len(instances)} objects"
        if errors:
            response.message += f"; skipped {len(errors)} meshes: {'; '.join(errors)}"
            self.get_logger().warning(response.message)
        self.heightmap_publisher.publish(response.box_heightmap)
        if request.skip_views:
            threading.Thread(target=self._publish_full_catalog, args=(generation, instances), daemon=True).start()
        else:
            self.catalog_publisher.publish(catalog)
        return response

    def _catalog(self, instances: list[ObjectInstance], with_views: bool) -> ObjectCatalog:
        pixel_size = self.config.box.pixel_size
        entries = [object_views_message(instance, pixel_size, with_views) for instance in instances]
        return catalog_to_msg(entries, BOX_FRAME, self.get_clock().now())

    def _publish_full_catalog(self, generation: int, instances: list[ObjectInstance]) -> None:
        """Background thread after a skip_views reset: the catalog with views, unless a newer reset came.

        The thread runs at the lowest CPU priority, so the placements being planned go first.
        """
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), 19)  # Linux: per-thread nice
            catalog = self._catalog(instances, with_views=True)
            with self.generation_lock:
                if generation == self.scene_generation:
                    self.catalog_publisher.publish(catalog)
        except Exception:  # noqa: BLE001 - a background thread must not die silently
            self.get_logger().error(f"catalog views failed:\n{traceback.format_exc()}")

    @service_callback("apply_placement", APPLY_ERRORS)
    def on_apply_placement(
        self, request: ApplyPlacement.Request, response: ApplyPlacement.Response
    ) -> ApplyPlacement.Response:
        placement = request.placement
        position, quaternion = msg_to_pose(placement.pose)
        outcome, heightmap = self.scene.apply(placement.object_id, position, quaternion)
        result = placement
        result.settled_pose = pose_to_msg(outcome.settled_position, outcome.settled_quaternion)
        result.stable = bool(outcome.stable)
        result.inside_box = bool(outcome.inside_box)
        response.result = result
        response.box_heightmap = heightmap_to_image(heightmap, BOX_FRAME, self.get_clock().now())
        response.settle_time = float(outcome.settle_time)
        response.success = True
        response.message = "stable" if outcome.stable else ("unstable" if outcome.inside_box else "not inside the box")
        self.heightmap_publisher.publish(response.box_heightmap)
        return response


    def destroy_node(self) -> None:
        self.scene.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Run sim_node until SIGINT/SIGTERM."""
    run_node("sim_node", SimNode, (ConfigError, SimulationError), args)


if __name__ == "__main__":
    main()
