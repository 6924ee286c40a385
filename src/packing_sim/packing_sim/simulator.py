"""PyBullet simulation of placing objects into the box, one at a time.

Poses given to and returned by PackingSimulator are box-frame poses of an
instance's canonical origin (see packing_sim.object_model); PyBullet's own base
pose is the centre-of-mass frame, and the conversion happens only here.

After settling, an object counts as inside the box when its visual mesh
(mesh_path at the instance's scale, in the settled pose) lies in the inner box
volume [0, length] x [0, width] x [0, height] within SimConfig.inside_tolerance.
An object whose bounding-box centre ended beside the box or below its floor
fell out and is removed; one that rests in or on the box but sticks out (over
the lid or a wall) stays in the scene, frozen like the others and seen by the
scan, but is not inside (so not stable either).
The box heightmap is ray cast from the visual meshes (packing_sim.box_scan).
"""
from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from packing_sim.box_scan import BodyPose, BoxScanner
from packing_sim.box_scene import build_box, render_oblique
from packing_sim.config import BoxSpec, SimConfig
from packing_sim.object_model import MeshError, ObjectInstance
from packing_sim.pose_math import normalized_quaternion, quaternion_to_matrix, rotation_angle_between

GRAVITY = 9.81  # m/s^2, along -z
CALM_DURATION = 0.05  # s: speeds must stay under the thresholds this long to count as settled
FALLEN_DEPTH = 0.05  # m: an object this far below the floor has left the box; stop stepping
# PyBullet pads mesh hulls by 1 mm, which lifts every resting contact by 1-2 mm and
# stacks up; 0.5 mm halves that and still settles cleanly (measured, 5-object stack).
COLLISION_MARGIN = 0.0005
OBJECT_PALETTE = (
    (0.12, 0.47, 0.71), (1.00, 0.50, 0.05), (0.17, 0.63, 0.17), (0.84, 0.15, 0.16),
    (0.58, 0.40, 0.74), (0.55, 0.34, 0.29), (0.89, 0.47, 0.76), (0.50, 0.50, 0.50),
    (0.74, 0.74, 0.13), (0.09, 0.75, 0.81),
)  # fmt: skip


class SimulationError(RuntimeError):
    """The physics simulation cannot carry out a request (closed simulator, engine failure)."""


@dataclass(frozen=True)
class PlacementOutcome:
    """What physics made of one planned placement (box frame, canonical-origin pose)."""

    settled_position: np.ndarray  # (3,) after settling
    settled_quaternion: np.ndarray  # (4,) x, y, z, w
    position_error: float  # |settled - planned|, metres
    angle_error: float  # rotation angle between planned and settled orientation, radians
    stable: bool  # inside_box and both errors within the SimConfig tolerances
    inside_box: bool  # settled mesh inside the box volume within SimConfig.inside_tolerance
    settle_time: float  # simulated seconds stepped


@dataclass(frozen=True, eq=False)
class _SceneBody:
    """An object left in the scene, with its scaled visual mesh and its scanned mesh in the canonical frame."""

    instance: ObjectInstance
    vertices: np.ndarray  # (n, 3) metres, visual mesh (the inside-box test)
    faces: np.ndarray  # (m, 3)
    scanned: tuple[np.ndarray, np.ndarray]  # (vertices, faces) the box scan ray casts (sim.scan_geometry)


def points_inside_box(points: np.ndarray, box: BoxSpec, tolerance: float) -> bool:
    """Whether all (n, 3) points (box frame, metres) lie in the inner box volume, up to the lid, within tolerance."""
    points = np.asarray(points, dtype=float)
    upper = np.array([box.length, box.width, box.height]) + tolerance
    return bool(np.all(points >= -tolerance) and np.all(points <= upper))


class PackingSimulator:
    """A PyBullet DIRECT world holding the box and the objects placed so far."""

    def __init__(self, box: BoxSpec, sim: SimConfig) -> None:
        self._box = box
        self._sim = sim
        self._scanner = BoxScanner(box)
        self._bodies: dict[int, _SceneBody] = {}  # objects left in the scene, by body id
        client = pb.connect(pb.DIRECT)
        if client < 0:
            raise SimulationError("could not start a PyBullet DIRECT physics client")
        self._client: int | None = client
        self.reset()

    @property
    def placed_count(self) -> int:
        """Objects left in the scene: those inside the box and those sticking out of it."""
        return len(self._bodies)

    def reset(self) -> None:
        """Empty the box (all bodies and shapes are discarded)."""
        client = self._require_client()
        pb.resetSimulation(physicsClientId=client)
        pb.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=client)
        pb.setTimeStep(self._sim.time_step, physicsClientId=client)
        self._walls = build_box(client, self._box, self._sim.lateral_friction)
        self._bodies = {}
        self._scanner.clear()

    def place(
        self, instance: ObjectInstance, position: np.ndarray, quaternion: Sequence[float]
    ) -> PlacementOutcome:
        """Release the instance just above its planned pose, let it settle, and report how it ended.

        The object stays in the scene unless it fell out of the box (see the
        module docstring for that and for when it counts as inside).
        """
        planned_position = np.asarray(position, dtype=float)
        if planned_position.shape != (3,):
            raise ValueError(f"position must be (x, y, z) in metres, got shape {planned_position.shape}")
        planned_quaternion = normalized_quaternion(quaternion)
        release_position = planned_position + np.array([0.0, 0.0, self._sim.release_clearance])
        body_id = self.spawn(instance, release_position, planned_quaternion)
        return self.settle_released(body_id, instance, planned_position, planned_quaternion)

    @property
    def client(self) -> int:
        """The PyBullet client id (for collaborators that add to this world, such as the arm)."""
        return self._require_client()

    def scene_bodies(self) -> dict[int, str]:
        """Body id -> name of the box's floor and walls and of every object left in the scene."""
        names = {body: name for body, name in zip(self._walls, ("box floor", *(f"box wall {i}" for i in range(4))))}
        names.update({body: f"object {b.instance.instance_id} ({b.instance.model.name})"
                      for body, b in self._bodies.items()})
        return names

    def spawn(self, instance: ObjectInstance, position: np.ndarray, quaternion: Sequence[float]) -> int:
        """A dynamic body of the instance with its canonical origin at a box-frame pose (not in the scene yet)."""
        return self._create_body(instance, np.asarray(position, dtype=float), normalized_quaternion(quaternion))

    def settle_released(
        self, body_id: int, instance: ObjectInstance, planned_position: np.ndarray, planned_quaternion: Sequence[float]
    ) -> PlacementOutcome:
        """Let a released body (from spawn) settle and judge it against its planned pose; it joins the scene
        unless it fell out of the box."""
        client = self._require_client()
        planned_position = np.asarray(planned_position, dtype=float)
        planned_quaternion = normalized_quaternion(planned_quaternion)
        settle_time = self._settle(body_id)

        settled_position, settled_quaternion, rotation = self._canonical_pose(body_id, instance)
        bbox_centre = settled_position + rotation @ np.array([0.0, 0.0, instance.extents[2] / 2])
        mesh = instance.scaled_mesh()
        scanned = mesh if self._sim.scan_geometry == "visual" else instance.scaled_mesh("collision")
        body = _SceneBody(instance, np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces),
                          (np.asarray(scanned.vertices, dtype=float), np.asarray(scanned.faces)))
        in_scene = not self._fell_out(bbox_centre)
        inside_box = in_scene and points_inside_box(
            body.vertices @ rotation.T + settled_position, self._box, self._sim.inside_tolerance
        )
        position_error = float(np.linalg.norm(settled_position - planned_position))
        angle_error = rotation_angle_between(planned_quaternion, settled_quaternion)

        if in_scene:
            self._bodies[body_id] = body
            if self._sim.freeze_settled:
                self._freeze(body_id)
        else:
            pb.removeBody(body_id, physicsClientId=client)
        return PlacementOutcome(
            settled_position=settled_position,
            settled_quaternion=settled_quaternion,
            position_error=position_error,
            angle_error=angle_error,
            stable=inside_box
            and position_error <= self._sim.position_tolerance
            and angle_error <= self._sim.angle_tolerance,
            inside_box=inside_box,
            settle_time=settle_time,
        )

    def try_place(
        self, instance: ObjectInstance, position: np.ndarray, quaternion: Sequence[float]
    ) -> tuple[PlacementOutcome, np.ndarray]:
        """What place() would give and the box heightmap after it; the scene is left as it was.

        For teachers that check candidate placements in physics (about one
        settle and one body scan per call).
        """
        client = self._require_client()
        state = pb.saveState(physicsClientId=client)
        before = set(self._bodies)
        try:
            outcome = self.place(instance, position, quaternion)
            heightmap = self.scan_heightmap()
        finally:
            for body_id in set(self._bodies) - before:
                del self._bodies[body_id]
                pb.removeBody(body_id, physicsClientId=client)
            pb.restoreState(stateId=state, physicsClientId=client)
            pb.removeState(state, physicsClientId=client)
        return outcome, heightmap

    def scan_heightmap(self) -> np.ndarray:
        """Top-down scan of the box: float32 box.shape, rows along x, height above the floor.

        Heights at the pixel centres, ray cast from every object's visual mesh
        (or its collision parts, sim.scan_geometry) in its current pose, clipped
        to [0, box.height].
        """
        self._require_client()
        poses = {}
        for body_id, body in self._bodies.items():
            position, _quaternion, rotation = self._canonical_pose(body_id, body.instance)
            poses[body_id] = BodyPose(*body.scanned, position, rotation)
        return self._scanner.scan(poses)

    def render_image(self, width: int = 640, height: int = 480) -> np.ndarray:
        """uint8 RGB (height, width, 3) oblique view of the box and its objects."""
        return render_oblique(self._require_client(), self._box, width, height)

    def close(self) -> None:
        """Disconnect the physics client (safe to call twice)."""
        if self._client is not None:
            pb.disconnect(physicsClientId=self._client)
            self._client = None
            self._bodies = {}

    def __enter__(self) -> PackingSimulator:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _require_client(self) -> int:
        if self._client is None:
            raise SimulationError("this PackingSimulator is closed; create a new one")
        return self._client

    def _create_body(self, instance: ObjectInstance, position: np.ndarray, quaternion: np.ndarray) -> int:
        """A dynamic body whose link frame is the instance's canonical frame, at the given pose."""
        client = self._require_client()
        model = instance.model
        mass = self._sim.object_density * instance.volume
        if not mass > 0:
            raise MeshError(model.mesh_path, f"volume {instance.volume} m^3 gives no mass; fix the object model")
        mesh_scale = [instance.scale] * 3
        collision = pb.createCollisionShape(
            pb.GEOM_MESH, fileName=_existing_file(model.collision_path), meshScale=mesh_scale, physicsClientId=client
        )
        if collision < 0:
            raise MeshError(model.collision_path, "PyBullet cannot build a collision shape from this OBJ")
        colour = OBJECT_PALETTE[instance.instance_id % len(OBJECT_PALETTE)]
        visual = pb.createVisualShape(
            pb.GEOM_MESH,
            fileName=_existing_file(model.mesh_path),
            meshScale=mesh_scale,
            rgbaColor=[*colour, 1.0],
            physicsClientId=client,
        )
        if visual < 0:
            raise MeshError(model.mesh_path, "PyBullet cannot build a visual shape from this mesh")
        body_id = pb.createMultiBody(
            baseMass=mass,
            baseCollisionShapeIndex=collision,
            baseVisualShapeIndex=visual,
            basePosition=position.tolist(),  # link (canonical) frame
            baseOrientation=quaternion.tolist(),
            baseInertialFramePosition=instance.center_of_mass.tolist(),
            physicsClientId=client,
        )
        if body_id < 0:
            raise SimulationError(f"PyBullet refused to create a body for {model.name}")
        pb.changeDynamics(
            body_id,
            -1,
            lateralFriction=self._sim.lateral_friction,
            collisionMargin=COLLISION_MARGIN,
            physicsClientId=client,
        )
        return body_id

    def _canonical_pose(
        self, body_id: int, instance: ObjectInstance
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Box-frame position, quaternion (x, y, z, w) and rotation matrix of the body's canonical origin."""
        com_position, com_quaternion = pb.getBasePositionAndOrientation(body_id, physicsClientId=self._require_client())
        quaternion = normalized_quaternion(com_quaternion)
        rotation = quaternion_to_matrix(quaternion)
        return np.asarray(com_position) - rotation @ instance.center_of_mass, quaternion, rotation

    def _fell_out(self, bbox_centre: np.ndarray) -> bool:
        """Whether a settled bounding-box centre lies beside the box or below its floor."""
        x, y, z = bbox_centre
        return not (0.0 <= x <= self._box.length and 0.0 <= y <= self._box.width and z >= 0.0)

    def _settle(self, body_id: int) -> float:
        """Step until the body is calm for CALM_DURATION (after min_settle_time) or time runs out."""
        client = self._require_client()
        sim = self._sim
        max_steps = max(1, math.ceil(sim.max_settle_time / sim.time_step - 1e-9))
        min_steps = math.ceil(sim.min_settle_time / sim.time_step - 1e-9)
        calm_steps_needed = max(1, math.ceil(CALM_DURATION / sim.time_step - 1e-9))
        calm_steps = 0
        for step in range(1, max_steps + 1):
            pb.stepSimulation(physicsClientId=client)
            linear, angular = pb.getBaseVelocity(body_id, physicsClientId=client)
            if (
                math.hypot(*linear) < sim.linear_speed_threshold
                and math.hypot(*angular) < sim.angular_speed_threshold
            ):
                calm_steps += 1
            else:
                calm_steps = 0
            if step >= min_steps and calm_steps >= calm_steps_needed:
                break
            if pb.getBasePositionAndOrientation(body_id, physicsClientId=client)[0][2] < -FALLEN_DEPTH:
                break
        return step * sim.time_step

    def _freeze(self, body_id: int) -> None:
        """Make a settled body static so that it costs nothing in later steps."""
        client = self._require_client()
        pb.resetBaseVelocity(body_id, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=client)
        pb.changeDynamics(body_id, -1, mass=0.0, physicsClientId=client)


def _existing_file(path: str) -> str:
    if not os.path.isfile(path):
        raise MeshError(path, "file not found; preprocess the object library again")
    return path
