"""A simulated UR5 with a suction cup beside the packing box, in a PackingSimulator's PyBullet world.

The robot is `ur5_robot.urdf` of the PyPI package example-robot-data, loaded
unchanged, its base at ArmCell.base_position (box frame: beside the wall at y = 0,
on the floor, facing the box); from there every box cell is reachable with the
tool pointing down. The gripper is a suction cup at the end of a rod of
CUP_LENGTH on `tool0`: top-down packing grasps an object from above, a cup needs
no room beside the object in a full box (fingers would), and the rod keeps the
UR5's wrist, whose links stand 0.1 m to the side of tool0, above the box rim
(with a short cup the wrist hit a wall for 38 of 50 low targets, with the rod
for none). The rod is not a body: a ray along it each step reports what it
touches. Once grasped the object is held rigidly (a fixed constraint from tool0).

Motions are straight lines of the cup's tip (tool pointing down, fixed yaw),
solved by iterative inverse kinematics every PATH_STEP (each point accepted
when the tool ends within IK_POSITION_TOLERANCE and IK_ANGLE_TOLERANCE of
it), and the joints are interpolated between those points and tracked with
position control at the physics rate. Contacts
of the arm or the held object with the box or the packed objects on the way
are collected by name.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pybullet as pb

from packing_sim.pose_math import quaternion_to_matrix, rotation_angle_between

URDF_IN_PACKAGE = "cmeel.prefix/share/example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"
TOOL_LINK = "tool0"
HOME = (math.pi / 2, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0)  # elbow up, tool down, over the box
TOOL_DOWN = (1.0, 0.0, 0.0, 0.0)  # x, y, z, w: tool z axis along world -z
IK_POSITION_TOLERANCE = 0.005  # m
IK_ANGLE_TOLERANCE = 0.05  # rad
IK_ROUNDS = 20  # calculateInverseKinematics calls, each from the joints the last one reached
PATH_IK_ROUNDS = 4  # the same along a path, from the previous point's solution
PATH_STEP = 0.02  # m between the solved points of a straight-line motion
CUP_LENGTH = 0.30  # m from tool0 to the cup's tip: a suction rod, so the wrist stays above the rim
COLLISION_DEPTH = 0.004  # m of penetration that counts as a collision: placements touch their neighbours and
# walls, and a plan made on 2 mm pixels may overlap them by a pixel plus the collision margins
JOINT_SPEED = 1.2  # rad/s of the fastest joint along a motion
MOTOR_FORCE = 500.0  # N m


class ArmError(RuntimeError):
    """The robot model cannot be found or loaded."""


def ur5_urdf() -> Path:
    """Path of the UR5 URDF shipped by example-robot-data (ArmError when it is not installed)."""
    try:
        path = Path(metadata.distribution("example-robot-data").locate_file(URDF_IN_PACKAGE))
    except metadata.PackageNotFoundError as err:
        raise ArmError("the UR5 model comes from the PyPI package example-robot-data; pip install "
                       "example-robot-data==6.0.0 (make venv does)") from err
    if not path.is_file():
        raise ArmError(f"example-robot-data is installed but {path} is missing; reinstall it")
    return path


@dataclass
class MotionReport:
    """What one motion met: names of the bodies the arm or the held object touched."""

    collisions: set[str] = field(default_factory=set)
    steps: int = 0


class ArmCell:
    """The UR5 and its suction cup in an existing PyBullet client (the box's world)."""

    def __init__(self, client: int, base_position: Sequence[float], time_step: float) -> None:
        self.client = client
        self.time_step = time_step
        self.base_position = np.asarray(base_position, dtype=float)
        try:
            self.robot = pb.loadURDF(str(ur5_urdf()), basePosition=self.base_position.tolist(),
                                     useFixedBase=True, physicsClientId=client)
        except pb.error as err:
            raise ArmError(f"PyBullet cannot load {ur5_urdf()}: {err}") from err
        self.joints, self.tool = [], -1
        for index in range(pb.getNumJoints(self.robot, physicsClientId=client)):
            info = pb.getJointInfo(self.robot, index, physicsClientId=client)
            if info[2] == pb.JOINT_REVOLUTE:
                self.joints.append(index)
            if info[12].decode() == TOOL_LINK:
                self.tool = index
        if len(self.joints) != 6 or self.tool < 0:
            raise ArmError(f"{ur5_urdf()}: expected 6 revolute joints and a {TOOL_LINK} link")
        self.lower = [pb.getJointInfo(self.robot, j, physicsClientId=client)[8] for j in self.joints]
        self.upper = [pb.getJointInfo(self.robot, j, physicsClientId=client)[9] for j in self.joints]
        self.held: tuple[int, int] | None = None  # (body, constraint)
        visual = pb.createVisualShape(pb.GEOM_CYLINDER, radius=0.012, length=CUP_LENGTH,
                                      rgbaColor=[0.2, 0.2, 0.2, 1.0], physicsClientId=client)
        self.rod = pb.createMultiBody(baseMass=0.0, baseVisualShapeIndex=visual, physicsClientId=client)  # drawn only
        self.set_joints(HOME)

    # --- state --------------------------------------------------------------------------------------

    def joint_positions(self) -> np.ndarray:
        states = pb.getJointStates(self.robot, self.joints, physicsClientId=self.client)
        return np.array([state[0] for state in states])

    def set_joints(self, positions: Sequence[float]) -> None:
        """Teleport the arm to joint positions, at rest."""
        for joint, value in zip(self.joints, positions):
            pb.resetJointState(self.robot, joint, float(value), physicsClientId=self.client)
        self._draw_rod()

    def _draw_rod(self) -> None:
        position, orientation = self.tool_pose()
        centre = position + quaternion_to_matrix(orientation) @ [0.0, 0.0, CUP_LENGTH / 2]
        pb.resetBasePositionAndOrientation(self.rod, centre.tolist(), orientation, physicsClientId=self.client)

    def tool_pose(self) -> tuple[np.ndarray, tuple[float, ...]]:
        state = pb.getLinkState(self.robot, self.tool, computeForwardKinematics=True, physicsClientId=self.client)
        return np.asarray(state[4]), tuple(state[5])

    def cup_tip(self) -> np.ndarray:
        position, orientation = self.tool_pose()
        return position + quaternion_to_matrix(orientation) @ [0.0, 0.0, CUP_LENGTH]

    # --- kinematics ---------------------------------------------------------------------------------

    def solve(self, tip: Sequence[float], rounds: int = IK_ROUNDS) -> np.ndarray | None:
        """Joint positions that put the cup's tip at `tip` with the tool pointing down, or None.

        Iterative IK from the current joints; the solution is checked by forward
        kinematics (IK_POSITION_TOLERANCE, IK_ANGLE_TOLERANCE). The arm is left where it was.
        """
        start = self.joint_positions()
        target = np.asarray(tip, dtype=float) + np.array([0.0, 0.0, CUP_LENGTH])  # tool0 above the tip
        ranges = [u - l for u, l in zip(self.upper, self.lower)]
        try:
            for _ in range(rounds):
                solution = pb.calculateInverseKinematics(
                    self.robot, self.tool, target.tolist(), TOOL_DOWN, lowerLimits=self.lower,
                    upperLimits=self.upper, jointRanges=ranges, restPoses=list(HOME), maxNumIterations=200,
                    residualThreshold=1e-5, physicsClientId=self.client,
                )
                for joint, value in zip(self.joints, solution[:6]):
                    pb.resetJointState(self.robot, joint, value, physicsClientId=self.client)
            position, orientation = self.tool_pose()
            reached = (np.linalg.norm(position - target) <= IK_POSITION_TOLERANCE
                       and rotation_angle_between(orientation, TOOL_DOWN) <= IK_ANGLE_TOLERANCE)
            return np.array(solution[:6]) if reached else None
        finally:
            self.set_joints(start)

    def solve_path(self, tips: Sequence[Sequence[float]]) -> list[np.ndarray] | None:
        """Joint waypoints along straight lines through `tips` (every PATH_STEP metres), or None.

        Each point is solved from the one before, so the arm keeps its configuration
        (no elbow or wrist flips between waypoints). The arm is left where it was.
        """
        start = self.joint_positions()
        solutions = []
        try:
            current = self.cup_tip()
            for tip in tips:
                tip = np.asarray(tip, dtype=float)
                pieces = max(1, math.ceil(float(np.linalg.norm(tip - current)) / PATH_STEP))
                for piece in range(1, pieces + 1):
                    point = current + (tip - current) * piece / pieces
                    solution = self.solve(point, rounds=PATH_IK_ROUNDS) if solutions else None
                    if solution is None:  # the first point, or a few rounds were not enough
                        solution = self.solve(point)
                    if solution is None:
                        return None
                    solutions.append(solution)
                    self.set_joints(solution)
                current = tip
            return solutions
        finally:
            self.set_joints(start)

    # --- motion -------------------------------------------------------------------------------------

    def follow(self, waypoints: Sequence[Sequence[float]], watched: dict[int, str],
               on_step: Callable[[], None] | None = None, settle_steps: int = 24) -> MotionReport:
        """Track joint waypoints (from solve_path) with position control at the physics rate.

        Between waypoints the joints move linearly, the fastest at JOINT_SPEED;
        then `settle_steps` steps hold the last one. `watched`: body id -> name of
        the bodies whose contacts with the arm or the held object are reported.
        """
        report = MotionReport()
        previous = self.joint_positions()
        targets = []
        for waypoint in waypoints:
            waypoint = np.asarray(waypoint, dtype=float)
            steps = max(1, math.ceil(float(np.max(np.abs(waypoint - previous))) / JOINT_SPEED / self.time_step))
            targets += [previous + (waypoint - previous) * (k / steps) for k in range(1, steps + 1)]
            previous = waypoint
        targets += [previous] * settle_steps
        for target in targets:
            pb.setJointMotorControlArray(
                self.robot, self.joints, pb.POSITION_CONTROL, targetPositions=list(target),
                forces=[MOTOR_FORCE] * 6, physicsClientId=self.client,
            )
            pb.stepSimulation(physicsClientId=self.client)
            report.collisions |= self._contacts(watched)
            if on_step is not None:
                self._draw_rod()
                on_step()
        report.steps = len(targets)
        return report

    def path_collisions(self, waypoints: Sequence[Sequence[float]], watched: dict[int, str],
                        carried: tuple[int, tuple, tuple] | None = None) -> set[str]:
        """What the arm, the rod and a carried body would hit at the joint waypoints, without stepping.

        `carried`: (body, position, orientation) of a body in the tool frame that
        moves with the tool. Everything is put back where it was.
        """
        start = self.joint_positions()
        if carried is not None:
            body, local_position, local_orientation = carried
            home = pb.getBasePositionAndOrientation(body, physicsClientId=self.client)
        found: set[str] = set()
        try:
            for waypoint in waypoints:
                self.set_joints(waypoint)
                movers = {self.robot: "arm"}
                if carried is not None:
                    tool_position, tool_orientation = self.tool_pose()
                    pose = pb.multiplyTransforms(tool_position.tolist(), tool_orientation, local_position,
                                                 local_orientation)
                    pb.resetBasePositionAndOrientation(body, *pose, physicsClientId=self.client)
                    movers[body] = "held object"
                found |= self._touching(movers, watched, closest=True)
        finally:
            self.set_joints(start)
            if carried is not None:
                pb.resetBasePositionAndOrientation(body, *home, physicsClientId=self.client)
        return found

    def carried_pose(self, body: int) -> tuple[int, tuple, tuple]:
        """(body, position, orientation) of `body` in the tool frame now (for path_collisions)."""
        tool_position, tool_orientation = self.tool_pose()
        body_position, body_orientation = pb.getBasePositionAndOrientation(body, physicsClientId=self.client)
        inverse = pb.invertTransform(tool_position.tolist(), tool_orientation)
        return (body, *pb.multiplyTransforms(*inverse, body_position, body_orientation))

    def _contacts(self, watched: dict[int, str]) -> set[str]:
        """'arm - NAME' / 'held object - NAME' / 'suction rod - NAME' for each watched body touched now."""
        movers = {self.robot: "arm"}
        if self.held is not None:
            movers[self.held[0]] = "held object"
        return self._touching(movers, watched)

    def _touching(self, movers: dict[int, str], watched: dict[int, str], closest: bool = False) -> set[str]:
        """Watched bodies the movers (or the rod) penetrate deeper than COLLISION_DEPTH: from the last
        step's contacts, or (closest) from a distance query in the current poses."""
        found = set()
        for body, name in watched.items():
            for mover, what in movers.items():
                if body == mover:
                    continue
                points = (pb.getClosestPoints(mover, body, 0.0, physicsClientId=self.client) if closest
                          else pb.getContactPoints(mover, body, physicsClientId=self.client))
                if any(point[8] < -COLLISION_DEPTH for point in points):
                    found.add(f"{what} - {name}")
        held = next((mover for mover, what in movers.items() if what == "held object"), None)
        tool, _ = self.tool_pose()
        hit = pb.rayTest(tool.tolist(), (self.cup_tip() + [0.0, 0.0, 0.002]).tolist(), physicsClientId=self.client)[0]
        if hit[0] in watched and hit[0] != held:
            found.add(f"suction rod - {watched[hit[0]]}")
        return found

    # --- gripper ------------------------------------------------------------------------------------

    def grasp(self, body: int) -> None:
        """Hold `body` rigidly from tool0, in its current pose relative to the tool (the cup is on it)."""
        tool_position, tool_orientation = self.tool_pose()
        body_position, body_orientation = pb.getBasePositionAndOrientation(body, physicsClientId=self.client)
        inverse = pb.invertTransform(tool_position.tolist(), tool_orientation)
        local_position, local_orientation = pb.multiplyTransforms(*inverse, body_position, body_orientation)
        constraint = pb.createConstraint(
            self.robot, self.tool, body, -1, pb.JOINT_FIXED, [0, 0, 0], local_position, [0, 0, 0],
            parentFrameOrientation=local_orientation, physicsClientId=self.client,
        )
        pb.changeConstraint(constraint, maxForce=1e4, physicsClientId=self.client)
        for link in range(-1, pb.getNumJoints(self.robot, physicsClientId=self.client)):
            pb.setCollisionFilterPair(self.robot, body, link, -1, 0, physicsClientId=self.client)
        self.held = (body, constraint)

    def release(self) -> int | None:
        """Let go of the held body; its id."""
        if self.held is None:
            return None
        body, constraint = self.held
        pb.removeConstraint(constraint, physicsClientId=self.client)
        self.held = None
        return body
