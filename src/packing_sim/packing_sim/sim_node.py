"""sim_node: the PyBullet packing scene behind ROS services.

Services
  packing/reset_scene       packing_msgs/srv/ResetScene: build the named case, empty the
                            box (a fresh PyBullet world), answer the object catalog (with
                            skip_views, without views: they are computed afterwards, while
                            the episode runs, and published with the catalog)
  packing/apply_placement   packing_msgs/srv/ApplyPlacement: drop one object of the
                            scene at a planned pose, let it settle, answer the settled
                            pose and the new box heightmap
  packing/try_placement     packing_msgs/srv/ApplyPlacement: what apply_placement would answer
                            for an object not placed yet, with the scene left as it was
                            (the physics teachers' trials: sp-check, hm-check, ...)
  packing/release_scene     packing_msgs/srv/ReleaseScene: end a plan's hold on the scene
A reset `with_arm` (plan_packing's closed loop) has every placement carried out by the
simulated UR5 (packing_sim.execution); one out of its reach is refused. A reset with a
`holder` (manager_node's plans) holds the scene: until it is released, or
lapses after `hold_timeout` s without a call, other resets are refused and placements must
name the held scene's id, so no second client can disturb a running plan.
Topics (transient local, depth 1: a late subscriber gets the latest message)
  packing/box_heightmap     sensor_msgs/Image 32FC1, metres, after every reset and placement
  packing/object_catalog    packing_msgs/ObjectCatalog with the views, after every reset
All names are relative: `-r __ns:=/robot2` moves the whole suite.
Parameters
  config_file and every SceneConfig field (see packing_sim.ros_config);
  workers: processes for mesh preprocessing on a cold cache.
Poses are box-frame poses (origin at the inner bottom corner, z up) of each
object's canonical origin.
"""
from __future__ import annotations

import os
import threading
import time
import traceback
import uuid
from dataclasses import dataclass, field

import numpy as np
from packing_msgs.msg import ObjectCatalog, ObjectViews, SkippedObject
from packing_msgs.srv import ApplyPlacement, ReleaseScene, ResetScene
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image

from packing_msgs_py import (
    DIFFICULTIES,
    MessageValidationError,
    catalog_to_msg,
    heightmap_to_image,
    msg_to_pose,
    object_views_to_msg,
    pose_to_msg,
)
from packing_msgs_py.scene_hold import holder_owner
from packing_sim.case_spec import CaseSpec, CaseSpecError, UnusableObject, build_case, case_spec_from_request
from packing_sim.node_runner import run_node, service_callback
from packing_sim.config import ConfigError, SceneConfig
from packing_sim.mesh_sources import ObjectSourceError
from packing_sim.object_model import MeshError, ObjectInstance
from packing_sim.object_views import ObjectHeightmapError, square_principal_views
from packing_sim.ros_config import declare_config_parameters, declare_node_parameter
from packing_sim.execution import ArmInTheLoop, PlanExecutor
from packing_sim.simulator import PackingSimulator, PlacementOutcome, SimulationError

BOX_FRAME = "box"
LATCHED_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)


DEFAULT_HOLD_TIMEOUT = 60.0  # s without a call after which a plan's hold on the scene lapses


class SceneError(ValueError):
    """A request does not fit the current scene (no scene, unknown or repeated object id, held by a plan)."""


RESET_ERRORS = (CaseSpecError, MeshError, ObjectSourceError, ObjectHeightmapError, SceneError)  # answered
APPLY_ERRORS = (SceneError, MessageValidationError, MeshError, SimulationError)


@dataclass
class Scene:
    """The current case in a simulator, which of its objects were applied, and who holds it."""

    simulator: PackingSimulator
    instances: dict[int, ObjectInstance]
    scene_id: str = field(default_factory=lambda: uuid.uuid4().hex)
    applied: set[int] = field(default_factory=set)
    holder: str = ""  # the plan holding the scene ("" : nobody)
    hold_timeout: float = DEFAULT_HOLD_TIMEOUT
    last_call: float = field(default_factory=time.monotonic)
    arm: ArmInTheLoop | None = None  # placements carried out by the simulated UR5 (closed loop)

    def held_against(self, scene_id: str, holder: str = "") -> bool:
        """Whether a call naming `scene_id` (or a reset by `holder`) must be refused: a live hold
        it does not belong to. The owner of a hold may reset over it (its next plan)."""
        if not self.holder or time.monotonic() - self.last_call > self.hold_timeout:
            return False
        if holder and holder_owner(holder) == holder_owner(self.holder):
            return False
        return scene_id != self.scene_id


def object_views_message(
    instance: ObjectInstance, pixel_size: float, with_views: bool = True, stamp=None
) -> ObjectViews:
    """The catalog entry of an instance: sizes, centre of mass and (with_views) its six principal
    views (front, rear, left, right, top, bottom) on a square canvas just big enough for it, at the
    box heightmap's pixel size, stamped `stamp`."""
    views = square_principal_views(instance.scaled_mesh(), pixel_size) if with_views else None
    return object_views_to_msg(
        instance.instance_id, instance.model.name, instance.model.mesh_path, instance.scale, instance.volume,
        instance.extents, views, center_of_mass=instance.center_of_mass, stamp=stamp,
        difficulty=instance.model.difficulty if instance.model.difficulty in DIFFICULTIES else "",
    )


def skipped_messages(unusable: list[UnusableObject]) -> list[SkippedObject]:
    """The objects a request named that could not be loaded (object id -1), with the reason."""
    return [SkippedObject(object_id=-1, name=item.name, reason=item.reason) for item in unusable if item.name]


class PackingScene:
    """The ROS-free work of sim_node: build cases, reset the world, apply placements."""

    def __init__(self, config: SceneConfig, workers: int = 1) -> None:
        self.config = config
        self.workers = workers
        self.scene: Scene | None = None

    def reset(
        self, spec: CaseSpec, holder: str = "", hold_timeout: float = 0.0, with_arm: bool = False
    ) -> tuple[list[ObjectInstance], list[UnusableObject], np.ndarray]:
        """Build the case in a fresh simulator; (instances, skipped meshes, box heightmap).

        A non-empty `holder` holds the new scene (see the module docstring);
        SceneError while another holder's hold is live. `with_arm`: the scene's
        placements are carried out by the simulated UR5.
        """
        self.check_not_held("reset the scene", holder=holder)
        if not (hold_timeout >= 0 and np.isfinite(hold_timeout)):
            raise SceneError(f"hold_timeout must be 0 (the default, {DEFAULT_HOLD_TIMEOUT:g} s) or positive seconds, "
                             f"got {hold_timeout}")
        instances, errors = build_case(self.config, spec, workers=self.workers)
        self.check_not_held("reset the scene", holder=holder)  # a plan may have taken it while the meshes loaded
        self.close()
        simulator = PackingSimulator(self.config.box, self.config.sim)
        arm = ArmInTheLoop(PlanExecutor(simulator, self.config.box, self.config.sim)) if with_arm else None
        self.scene = Scene(simulator, {instance.instance_id: instance for instance in instances}, holder=holder,
                           hold_timeout=hold_timeout or DEFAULT_HOLD_TIMEOUT, arm=arm)
        return instances, errors, simulator.scan_heightmap()

    def check_not_held(self, action: str, scene_id: str = "", holder: str = "") -> None:
        """SceneError when a plan holds the scene and neither `scene_id` nor `holder` belongs to it."""
        scene = self.scene
        if scene is not None and scene.held_against(scene_id, holder):
            idle = time.monotonic() - scene.last_call
            raise SceneError(
                f"cannot {action}: a plan ({scene.holder}) holds the scene; try again when it has ended "
                f"(its hold lapses {scene.hold_timeout - idle:.0f} s after its last call)"
            )

    def release(self, scene_id: str) -> str:
        """End the hold on scene `scene_id`; what happened, for the answer."""
        scene = self.scene
        if scene is None or scene.scene_id != scene_id:
            raise SceneError(f"scene {scene_id!r} is not the current scene; nothing to release")
        holder, scene.holder = scene.holder, ""
        return f"released the hold of {holder}" if holder else "the scene was not held"

    def apply(
        self, object_id: int, position: np.ndarray, quaternion: tuple, scene_id: str = ""
    ) -> tuple[PlacementOutcome, np.ndarray]:
        """Place one object of the scene; its outcome and the box heightmap after settling.

        `scene_id` (ResetScene's answer) must name the current scene when given,
        and while a plan holds the scene.
        """
        scene = self._unplaced_object_scene("place an object", object_id, scene_id)
        scene.applied.add(object_id)
        placer = scene.arm or scene.simulator  # the arm raises SimulationError for a placement out of its reach
        outcome = placer.place(scene.instances[object_id], position, quaternion)
        return outcome, scene.simulator.scan_heightmap()

    def try_place(
        self, object_id: int, position: np.ndarray, quaternion: tuple, scene_id: str = ""
    ) -> tuple[PlacementOutcome, np.ndarray]:
        """What apply() would give (the object dropped by itself, no arm), with the scene left unchanged."""
        scene = self._unplaced_object_scene("try a placement", object_id, scene_id)
        return scene.simulator.try_place(scene.instances[object_id], position, quaternion)

    def _unplaced_object_scene(self, action: str, object_id: int, scene_id: str) -> Scene:
        """The current scene, checked for a call about `object_id` naming `scene_id`; SceneError saying what is off."""
        scene = self.scene
        if scene is None:
            raise SceneError("no scene yet: call packing/reset_scene first")
        if scene_id and scene_id != scene.scene_id:
            raise SceneError(f"scene {scene_id!r} was replaced by a reset; this placement is for a scene gone")
        self.check_not_held(action, scene_id)
        if scene_id:
            scene.last_call = time.monotonic()
        if object_id not in scene.instances:
            raise SceneError(
                f"object id {object_id} is not in the current scene (ids 0..{len(scene.instances) - 1})"
            )
        if object_id in scene.applied:
            raise SceneError(f"object {object_id} was placed already; reset the scene to place it again")
        return scene

    def arm_collisions(self) -> list[str]:
        """The collisions of the arm's last placement (closed loop), else none."""
        scene = self.scene
        if scene is None or scene.arm is None or not scene.arm.report.placements:
            return []
        return scene.arm.report.placements[-1].collisions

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
        self.scene_lock = threading.Lock()  # one reset / placement / release at a time
        self.heightmap_publisher = self.create_publisher(Image, "packing/box_heightmap", LATCHED_QOS)
        self.catalog_publisher = self.create_publisher(ObjectCatalog, "packing/object_catalog", LATCHED_QOS)
        self.create_service(ResetScene, "packing/reset_scene", self.on_reset_scene)
        self.create_service(ApplyPlacement, "packing/apply_placement", self.on_apply_placement)
        self.create_service(ApplyPlacement, "packing/try_placement", self.on_try_placement)
        self.create_service(ReleaseScene, "packing/release_scene", self.on_release_scene)
        self.heightmap_publisher.publish(self._heightmap_image(self.scene.box_heightmap()))
        self.get_logger().info(
            "ready: packing/reset_scene, packing/apply_placement, packing/try_placement, packing/release_scene"
        )

    def _heightmap_image(self, heightmap: np.ndarray) -> Image:
        return heightmap_to_image(heightmap, BOX_FRAME, self.get_clock().now())

    @service_callback("reset_scene", RESET_ERRORS)
    def on_reset_scene(self, request: ResetScene.Request, response: ResetScene.Response) -> ResetScene.Response:
        spec = case_spec_from_request(request)
        with self.scene_lock:
            with self.generation_lock:
                self.scene_generation += 1
                generation = self.scene_generation
            instances, unusable, heightmap = self.scene.reset(spec, request.holder, float(request.hold_timeout),
                                                              bool(request.with_arm))
            response.scene_id = self.scene.scene.scene_id
        catalog = self._catalog(instances, with_views=not request.skip_views)
        response.catalog = catalog
        response.box_heightmap = self._heightmap_image(heightmap)
        response.skipped = skipped_messages(unusable)
        response.success = True
        response.message = f"scene with {len(instances)} objects"
        if unusable:
            response.message += f"; skipped {len(unusable)} meshes: {'; '.join(map(str, unusable))}"
            self.get_logger().warning(response.message)
        self.heightmap_publisher.publish(response.box_heightmap)
        if request.skip_views:
            threading.Thread(target=self._publish_full_catalog, args=(generation, instances), daemon=True).start()
        else:
            self.catalog_publisher.publish(catalog)
        return response

    def _catalog(self, instances: list[ObjectInstance], with_views: bool) -> ObjectCatalog:
        pixel_size = self.config.box.pixel_size
        stamp = self.get_clock().now()
        entries = [object_views_message(instance, pixel_size, with_views, stamp) for instance in instances]
        return catalog_to_msg(entries, BOX_FRAME, stamp)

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
        self._simulated(self.scene.apply, request, response)
        collisions = self.scene.arm_collisions()
        if collisions:
            response.message += f"; arm collisions: {'; '.join(collisions)}"
        self.heightmap_publisher.publish(response.box_heightmap)
        return response

    @service_callback("try_placement", APPLY_ERRORS)
    def on_try_placement(
        self, request: ApplyPlacement.Request, response: ApplyPlacement.Response
    ) -> ApplyPlacement.Response:
        self._simulated(self.scene.try_place, request, response)
        response.message += " (tried; the scene is unchanged)"
        return response

    def _simulated(self, simulate, request: ApplyPlacement.Request, response: ApplyPlacement.Response) -> None:
        """Fill an ApplyPlacement answer from `simulate` (scene.apply or scene.try_place) of the request's placement."""
        placement = request.placement
        position, quaternion = msg_to_pose(placement.pose)
        with self.scene_lock:
            outcome, heightmap = simulate(placement.object_id, position, quaternion, request.scene_id)
        placement.settled_pose = pose_to_msg(outcome.settled_position, outcome.settled_quaternion)
        placement.stable = bool(outcome.stable)
        placement.inside_box = bool(outcome.inside_box)
        response.result = placement
        response.box_heightmap = self._heightmap_image(heightmap)
        response.settle_time = float(outcome.settle_time)
        response.success = True
        response.message = "stable" if outcome.stable else ("unstable" if outcome.inside_box else "not inside the box")

    @service_callback("release_scene", (SceneError,))
    def on_release_scene(
        self, request: ReleaseScene.Request, response: ReleaseScene.Response
    ) -> ReleaseScene.Response:
        with self.scene_lock:
            response.message = self.scene.release(request.scene_id)
        response.success = True
        return response

    def destroy_node(self) -> None:
        self.scene.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Run sim_node until SIGINT/SIGTERM."""
    run_node("sim_node", SimNode, (ConfigError, SimulationError), args)


if __name__ == "__main__":
    main()
