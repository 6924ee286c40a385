"""ROS service clients behind the episode's Placer and EpisodeSimulator protocols.

The manager runs the same `run_episode` loop as `packing plan`, with placement
decided by worker_node (packing/plan_placement) and physics done by sim_node
(packing/apply_placement; packing/try_placement for sequence teachers that
check objects in physics). Every call has a timeout; a node that does not
answer raises RemoteCallError naming it, an EpisodeInterrupted: the episode
ends with the placements made so far instead of waiting on a dead node. A
call also ends early when its Cancellation is set (a cancelled goal, the node
shutting down) or the plan's deadline passes. sim_node refusing one placement
(RemoteSimulationError) only leaves that object out, as a failed simulation does
in-process.
Poses are box-frame poses (origin at the inner bottom corner, z up) of an
object's canonical origin; heightmaps are float32 metres.
"""
from __future__ import annotations

import math
import threading
import time
from typing import Any, Callable

import numpy as np
from packing_msgs.msg import ObjectViews, Placement
from packing_msgs.srv import ApplyPlacement, PlanPlacement

from packing_msgs_py import (MessageValidationError, checked_difficulty, heightmap_to_image, image_to_heightmap,
                             msg_to_pose, pose_to_msg)
from packing_sim.object_model import ObjectInstance, ObjectModel
from packing_sim.pose_math import rotation_angle_between
from packing_sim.simulator import PlacementOutcome, SimulationError

from packing_planner.evaluation.episode import EpisodeInterrupted, PlacementDecision

POLL_S = 0.05  # how often a waiting call looks at its cancellation and deadline
RESEND_S = 1.0  # after a failed call, an idempotent request without an answer by then is sent again
DISCOVERY_S = 5.0  # the least a first call waits for its service to be discovered (DDS can be slow on busy cores)


class RemoteCallError(EpisodeInterrupted):
    """A node did not answer a service call in time (not running, crashed or stuck)."""


class Cancellation:
    """Why the calls of one plan must stop now ("" while they may go on), and its deadline.

    `cancel(reason)` is thread-safe: a cancelled goal or a shutting-down node sets
    it, and every call waiting for an answer ends within POLL_S.
    """

    def __init__(self, deadline: float | None = None) -> None:
        self.deadline = deadline  # time.monotonic() after which calls stop (the plan's time budget)
        self._reason = ""
        self._lock = threading.Lock()
        self._watched: list[Callable[[], str]] = []

    def cancel(self, reason: str) -> None:
        with self._lock:
            self._reason = self._reason or reason

    def watch(self, reason_now: Callable[[], str]) -> None:
        """Also cancel when `reason_now()` returns a reason (polled by check; e.g. a goal's cancel request)."""
        self._watched.append(reason_now)

    def check(self) -> None:
        """EpisodeInterrupted when cancelled (failed) or past the deadline (cut short)."""
        for reason_now in self._watched:
            reason = reason_now()
            if reason:
                self.cancel(reason)
        if self._reason:
            raise EpisodeInterrupted(self._reason)
        if self.deadline is not None and time.monotonic() > self.deadline:
            raise EpisodeInterrupted("time budget exhausted", failed=False)


class RemoteRequestError(EpisodeInterrupted):
    """A node answered a service call with success=false; the text is its message."""


class RemoteSimulationError(SimulationError):
    """sim_node answered one placement with success=false; the episode leaves that object out."""


class ServiceCaller:
    """One service client with a timeout; call() from an executor thread while the node spins.

    After a call that got no answer (the node died or hung), the next call
    starts from a new client, and an `idempotent` service's request is sent
    once more when the first copy gets no answer within RESEND_S: DDS may still
    match the dead server and lose a request to a restarted node. Until its
    service has been seen once, a call waits at least DISCOVERY_S for it, so a
    short timeout (a physics trial's) does not mistake slow discovery for a
    node that is not running.
    """

    def __init__(self, node: Any, service_type: Any, service_name: str, node_name: str, timeout: float,
                 callback_group: Any = None, idempotent: bool = False, timeout_parameter: str = "call_timeout") -> None:
        self._node, self._type, self._group = node, service_type, callback_group
        self.client = node.create_client(service_type, service_name, callback_group=callback_group)
        self.idempotent = idempotent
        self.suspect = False  # the last call got no answer
        self.service_name = service_name
        self.node_name = node_name
        self.timeout = timeout
        self.timeout_parameter = timeout_parameter  # the node parameter that sets `timeout` (for messages)
        self.calls = 0  # answered calls, and the wall seconds they took (see time_report)
        self.seconds = 0.0
        self.discovered = False  # the service has been ready once

    def call(self, request: Any, timeout: float | None = None, cancellation: Cancellation | None = None) -> Any:
        """The response, or RemoteCallError when the service is missing or silent for `timeout` s.

        With a `cancellation`, EpisodeInterrupted as soon as it is cancelled or its deadline passes.
        """
        timeout = self.timeout if timeout is None else timeout
        cancellation = cancellation or Cancellation()
        cancellation.check()
        resend = self.suspect and self.idempotent
        if self.suspect:
            self._node.destroy_client(self.client)
            self.client = self._node.create_client(self._type, self.service_name, callback_group=self._group)
        start = time.monotonic()
        available_within = timeout if self.discovered else max(timeout, DISCOVERY_S)
        while not self.client.service_is_ready():
            if time.monotonic() - start > available_within:
                raise RemoteCallError(f"{self.node_name} is not running: {self.service_name} was not available "
                                      f"within {available_within:g} s")
            self.client.wait_for_service(timeout_sec=POLL_S)
            cancellation.check()
        self.discovered = True
        answered = threading.Event()
        start = time.perf_counter()
        future = self.client.call_async(request)
        future.add_done_callback(lambda _: answered.set())
        while not answered.wait(POLL_S):
            try:
                cancellation.check()
                if resend and time.perf_counter() - start > RESEND_S:
                    resend = False
                    self.client.remove_pending_request(future)
                    future = self.client.call_async(request)
                    future.add_done_callback(lambda _: answered.set())
                if time.perf_counter() - start > timeout:
                    self.suspect = True
                    raise RemoteCallError(
                        f"{self.node_name} did not answer {self.service_name} within {timeout:g} s "
                        f"({self.timeout_parameter}); it may have crashed or be stuck"
                    )
            except EpisodeInterrupted:
                self.client.remove_pending_request(future)
                raise
        self.suspect = False
        if future.exception() is not None:
            raise RemoteCallError(f"{self.service_name} call to {self.node_name} failed: {future.exception()}")
        self.calls += 1
        self.seconds += time.perf_counter() - start
        return future.result()

    def reset_statistics(self) -> None:
        self.calls, self.seconds = 0, 0.0

    def time_report(self) -> str:
        """E.g. "/packing/plan_placement 3.10 s over 25 calls" (since reset_statistics)."""
        return f"{self.service_name} {self.seconds:.2f} s over {self.calls} calls"


def catalog_instance(msg: ObjectViews) -> ObjectInstance:
    """The ObjectInstance an ObjectViews message describes (no collision file: sim_node owns physics).

    The catalog's difficulty (the pool's shape rule, which the manager's K reads)
    is kept, "unknown" where it is ""; the convexity it does not carry is NaN
    (no policy reads it).
    """
    scale = _positive(msg.scale, "scale")
    volume = _positive(msg.volume, "volume")
    size = np.array([_positive(v, f"size.{axis}") for axis, v in zip("xyz", (msg.size.x, msg.size.y, msg.size.z))])
    com = np.array([msg.center_of_mass.x, msg.center_of_mass.y, msg.center_of_mass.z], dtype=float)
    if not np.all(np.isfinite(com)):
        raise MessageValidationError(f"object {msg.object_id}: center_of_mass must be finite, got {com.tolist()}")
    if not msg.mesh_path:
        raise MessageValidationError(f"object {msg.object_id}: mesh_path is empty")
    extents = size / scale
    model = ObjectModel(
        name=msg.name or msg.mesh_path,
        source_path="",
        mesh_path=msg.mesh_path,
        collision_path="",
        volume=volume / scale**3,
        extents=tuple(float(v) for v in extents),
        center_of_mass=tuple(float(v) for v in com / scale),
        bbox_fill=float(volume / np.prod(size)),
        convexity=math.nan,
        thinness=float(extents.min() / extents.max()),
        watertight=False,
        difficulty=checked_difficulty(msg.difficulty, msg.object_id) or "unknown",
    )
    return ObjectInstance(int(msg.object_id), model, scale)


def without_views(msg: ObjectViews) -> ObjectViews:
    """A copy of a catalog entry without its views (the worker reads the mesh, not the views)."""
    return ObjectViews(
        object_id=msg.object_id, name=msg.name, mesh_path=msg.mesh_path, scale=msg.scale, volume=msg.volume,
        size=msg.size, center_of_mass=msg.center_of_mass, difficulty=msg.difficulty,
    )


def _positive(value: float, what: str) -> float:
    number = float(value)
    if not (math.isfinite(number) and number > 0):
        raise MessageValidationError(f"{what} must be a positive number, got {value!r}")
    return number


class RemotePlacer:
    """Placer: asks worker_node for each decision, sending the object's catalog entry."""

    def __init__(self, worker: ServiceCaller, objects: dict[int, ObjectViews], placement_policy: str, seed: int,
                 episode_id: str, cancellation: Cancellation, scene_id: str = "") -> None:
        self.worker = worker
        self.scene_id = scene_id  # sim_node's scene, where a physics teacher tries its candidates
        self.objects = objects
        self.placement_policy = placement_policy
        self.seed = seed
        self.episode_id = episode_id
        self.cancellation = cancellation

    def decide(self, box_heightmap: np.ndarray, instance: ObjectInstance) -> PlacementDecision | None:
        """The worker's decision (its action is None: the message carries the pose and orientation only)."""
        request = PlanPlacement.Request()
        request.box_heightmap = heightmap_to_image(box_heightmap)
        request.object = without_views(self.objects[instance.instance_id])
        request.placement_policy = self.placement_policy
        request.seed = self.seed
        request.episode_id = self.episode_id
        request.scene_id = self.scene_id
        response = self.worker.call(request, cancellation=self.cancellation)
        if not response.success:
            raise RemoteRequestError(f"worker_node: {response.message}")
        if not response.found:
            return None
        placement = response.placement
        position, quaternion = msg_to_pose(placement.pose)
        return PlacementDecision(
            position, quaternion, int(placement.orientation_index), float(placement.score), float(response.top_height),
            object_geometry=response.object_geometry or None,
        )


def _simulate(caller: ServiceCaller, entry: ObjectViews, scene_id: str, cancellation: Cancellation,
              position: np.ndarray, quaternion) -> tuple[PlacementOutcome, np.ndarray]:
    """sim_node's answer to one placement (packing/apply_placement or packing/try_placement) and the box after it."""
    request = ApplyPlacement.Request()
    request.placement = Placement(
        object_id=entry.object_id, object_name=entry.name, mesh_path=entry.mesh_path, scale=entry.scale,
        pose=pose_to_msg(position, quaternion),
    )
    request.scene_id = scene_id
    response = caller.call(request, cancellation=cancellation)
    if not response.success:
        raise RemoteSimulationError(f"sim_node: {response.message}")
    settled_position, settled_quaternion = msg_to_pose(response.result.settled_pose)
    planned_position, planned_quaternion = msg_to_pose(request.placement.pose)
    outcome = PlacementOutcome(
        settled_position=settled_position,
        settled_quaternion=np.asarray(settled_quaternion),
        position_error=float(np.linalg.norm(settled_position - planned_position)),
        angle_error=rotation_angle_between(planned_quaternion, settled_quaternion),
        stable=bool(response.result.stable),
        inside_box=bool(response.result.inside_box),
        settle_time=float(response.settle_time),
    )
    return outcome, image_to_heightmap(response.box_heightmap)


class RemoteTrials:
    """PlacementTrials by sim_node's packing/try_placement: a placement's outcome, the scene left as it was."""

    def __init__(self, caller: ServiceCaller, objects: dict[int, ObjectViews], scene_id: str,
                 cancellation: Cancellation) -> None:
        self.caller = caller
        self.objects = objects
        self.scene_id = scene_id
        self.cancellation = cancellation

    def try_place(self, instance: ObjectInstance, position: np.ndarray,
                  quaternion) -> tuple[PlacementOutcome, np.ndarray]:
        entry = self.objects[instance.instance_id]
        return _simulate(self.caller, entry, self.scene_id, self.cancellation, position, quaternion)


class RemoteSimulator:
    """EpisodeSimulator: physics by sim_node; scan_heightmap gives the heightmap of its last answer.

    With `trials` (packing/try_placement) it is also the PlacementTrials of a
    sequence teacher that checks objects in physics (bestfit-check, sp-check).
    """

    def __init__(self, sim: ServiceCaller, box_heightmap: np.ndarray, objects: dict[int, ObjectViews],
                 scene_id: str, cancellation: Cancellation, trials: RemoteTrials | None = None) -> None:
        self.sim = sim
        self.trials = trials
        self.objects = objects
        self.scene_id = scene_id  # the held scene these placements are for
        self.cancellation = cancellation
        self._box_heightmap = box_heightmap

    def place(self, instance: ObjectInstance, position: np.ndarray, quaternion) -> PlacementOutcome:
        entry = self.objects[instance.instance_id]
        outcome, self._box_heightmap = _simulate(self.sim, entry, self.scene_id, self.cancellation, position,
                                                 quaternion)
        return outcome

    def try_place(self, instance: ObjectInstance, position: np.ndarray,
                  quaternion) -> tuple[PlacementOutcome, np.ndarray]:
        """sim_node's outcome of the placement and the box after it, the scene left as it was."""
        if self.trials is None:
            raise ValueError("this RemoteSimulator has no packing/try_placement caller: give it `trials`")
        return self.trials.try_place(instance, position, quaternion)

    def scan_heightmap(self) -> np.ndarray:
        return self._box_heightmap
