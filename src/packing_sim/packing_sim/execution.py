"""Carrying out planned top-down placements with the simulated UR5 (packing_sim.arm).

Each object appears at the pick station beside the box already in its planned
orientation (the planner's resting pose turned by the planned rotation), held
by a fixture, so the arm only translates: pre-grasp above the object's top,
grasp (suction), lift above the box rim, move above the target, descend
vertically to the planned pose plus the release clearance, release, let it
settle, retreat. All waypoints are solved by inverse kinematics before the arm
moves, and the paths are checked for collisions (arm, rod and carried object
against the box, the pick table and the packed objects) in the same way: a
placement with a waypoint out of reach, or whose path would collide, is
reported and skipped (its object is not placed), and the rest of the plan goes
on. Contacts that still happen while moving (objects pushed) are reported too.

Per placement the report gives reachability, the contacts of the arm or the
held object with the box or the packed objects on the way, the settled pose's
error from the planned one, whether it is stable (as PackingSimulator judges a
placement) and the wall time it took.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
import pybullet as pb

from packing_sim.arm import HOME, ArmCell
from packing_sim.config import BoxSpec, SimConfig
from packing_sim.object_model import ObjectInstance
from packing_sim.pose_math import normalized_quaternion, quaternion_to_matrix
from packing_sim.simulator import PackingSimulator, PlacementOutcome, SimulationError


@dataclass(frozen=True)
class CellLayout:
    """Where the robot and the pick station stand (box frame, metres)."""

    base_position: tuple[float, float, float] = (0.20, -0.26, 0.30)  # on a pedestal beside the wall y = 0
    pick_xy: tuple[float, float] = (-0.22, -0.26)  # the pick station's fixture, left of the robot
    pick_height: float = 0.30  # the station's table top, at the box rim
    clearance: float = 0.03  # m between the carried object's lowest point and the box rim
    approach: float = 0.04  # m above a grasp or release point before the vertical approach


@dataclass
class PlacementExecution:
    """What carrying out one planned placement gave."""

    step: int
    object_id: int
    reachable: bool
    collisions: list[str] = field(default_factory=list)
    position_error_m: float | None = None  # settled vs planned; None when not carried out
    angle_error_rad: float | None = None
    stable: bool = False
    inside_box: bool = False  # the settled object lies inside the box (packed)
    within_tolerance: bool = False  # position and angle errors within the simulator's tolerances
    time_s: float = 0.0
    unreachable: str = ""  # the first waypoint with no IK solution, when not reachable
    skipped: str = ""  # why a reachable placement was not carried out (its path would collide)


@dataclass
class ExecutionReport:
    """Every placement of a plan as carried out, and the summary."""

    placements: list[PlacementExecution] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        done = self.placements
        return {
            "placements": len(done),
            "reachable": sum(p.reachable for p in done),
            "packed": sum(p.inside_box for p in done),
            "stable": sum(p.stable for p in done),
            "within_tolerance": sum(p.within_tolerance for p in done),
            "skipped_for_collisions": sum(bool(p.skipped) for p in done),
            "collisions": sum(bool(p.collisions) for p in done),
            "time_s": round(sum(p.time_s for p in done), 3),
        }

    def to_dict(self) -> dict[str, Any]:
        return {"placements": [asdict(p) for p in self.placements], "summary": self.summary()}


class PlanExecutor:
    """The UR5 cell in a PackingSimulator's world, carrying out placements one at a time."""

    def __init__(self, simulator: PackingSimulator, box: BoxSpec, sim: SimConfig,
                 layout: CellLayout = CellLayout(), on_step: Callable[[], None] | None = None) -> None:
        self.simulator = simulator
        self.box = box
        self.sim = sim
        self.layout = layout
        self.on_step = on_step  # called after every physics step of an arm motion (e.g. a GIF recorder)
        self.arm = ArmCell(simulator.client, layout.base_position, sim.time_step)
        self.last_outcome: PlacementOutcome | None = None  # of the last placement carried out
        x, y, z = layout.base_position
        _static_block(simulator.client, (x, y, z / 2), (0.09, 0.09, z / 2), (0.35, 0.35, 0.38))  # pedestal
        self.pick_table = _static_block(simulator.client, (*layout.pick_xy, layout.pick_height / 2),
                                        (0.12, 0.12, layout.pick_height / 2), (0.55, 0.42, 0.30))

    def execute(self, step: int, instance: ObjectInstance, position: Sequence[float],
                quaternion: Sequence[float]) -> PlacementExecution:
        """Carry out one planned placement (box-frame pose of the canonical origin)."""
        start = time.perf_counter()
        planned_position = np.asarray(position, dtype=float)
        planned_quaternion = normalized_quaternion(quaternion)
        report = PlacementExecution(step=step, object_id=instance.instance_id, reachable=False)
        offset, bottom = _grasp_offset(instance, planned_quaternion)
        pick_origin = np.array([*self.layout.pick_xy, self.layout.pick_height - bottom + 0.001]) - [*offset[:2], 0]
        pick_tip = pick_origin + offset
        place_tip = planned_position + offset + [0.0, 0.0, self.sim.release_clearance]
        below_tip = offset[2] - bottom  # how far the object hangs below the cup's tip
        transfer_z = max(self.box.height, self.layout.pick_height) + self.layout.clearance + below_tip
        up = np.array([0.0, 0.0, self.layout.approach])
        tips = [
            pick_tip + up, pick_tip, [*pick_tip[:2], transfer_z], [*place_tip[:2], transfer_z],
            place_tip + up, place_tip, place_tip + up, [*place_tip[:2], transfer_z],
        ]
        legs = [tips[1:2], tips[2:6], tips[6:]]  # from the pre-grasp to the grasp; lift, carry and lower; retreat
        paths = self._solve_legs(pick_tip + up, legs)
        if isinstance(paths, str):
            report.unreachable = paths
            report.time_s = time.perf_counter() - start
            return report
        report.reachable = True
        body = self.simulator.spawn(instance, pick_origin, planned_quaternion)
        mass = pb.getDynamicsInfo(body, -1, physicsClientId=self.simulator.client)[0]
        pb.changeDynamics(body, -1, mass=0.0, physicsClientId=self.simulator.client)  # the fixture holds it
        watched = {**self.simulator.scene_bodies(), self.pick_table: "pick table"}
        foreseen = self._foreseen_collisions(paths, body, watched)
        if foreseen:
            pb.removeBody(body, physicsClientId=self.simulator.client)
            report.collisions = sorted(foreseen)
            report.skipped = "its path would collide: " + "; ".join(report.collisions)
            report.time_s = time.perf_counter() - start
            return report
        collisions = set(self.arm.follow(paths[0], watched, self.on_step).collisions)
        pb.changeDynamics(body, -1, mass=mass, physicsClientId=self.simulator.client)
        self.arm.grasp(body)
        collisions |= self.arm.follow(paths[1], watched, self.on_step).collisions
        self.arm.release()
        outcome = self.simulator.settle_released(body, instance, planned_position, planned_quaternion)
        collisions |= self.arm.follow(paths[2], watched, self.on_step).collisions
        report.collisions = sorted(collisions)
        report.position_error_m = float(outcome.position_error)
        report.angle_error_rad = float(outcome.angle_error)
        report.stable = bool(outcome.stable)
        report.inside_box = bool(outcome.inside_box)
        self.last_outcome = outcome
        report.within_tolerance = bool(outcome.position_error <= self.sim.position_tolerance
                                       and outcome.angle_error <= self.sim.angle_tolerance)
        report.time_s = time.perf_counter() - start
        return report

    def _foreseen_collisions(self, paths: list, body: int, watched: dict[int, str]) -> set[str]:
        """Collisions along the solved paths, checked kinematically before the arm moves (the carried
        object along the carry, in its pose relative to the tool at the grasp)."""
        start = self.arm.joint_positions()
        found = self.arm.path_collisions(paths[0], watched) | self.arm.path_collisions(paths[2], watched)
        try:
            self.arm.set_joints(paths[0][-1])
            carried = self.arm.carried_pose(body)
        finally:
            self.arm.set_joints(start)
        return found | self.arm.path_collisions(paths[1], watched, carried)

    def _solve_legs(self, first_tip: np.ndarray, legs: Sequence[Sequence[np.ndarray]]) -> list | str:
        """Joint paths of the legs, the first from the arm's home to the pre-grasp; else which point failed."""
        names = ("the pre-grasp at the pick station", "the path to the grasp", "the lift, carry and descent",
                 "the retreat")
        start = self.arm.joint_positions()
        self.arm.set_joints(HOME)  # every placement is solved from the same configuration
        approach = self.arm.solve(first_tip)  # the move to the pre-grasp may be any joint motion
        if approach is None:
            self.arm.set_joints(start)
            return f"no IK solution for {names[0]} {np.round(first_tip, 3).tolist()}"
        paths = []
        try:
            self.arm.set_joints(approach)
            for index, leg in enumerate(legs):
                path = self.arm.solve_path(leg)
                if path is None:
                    return f"no IK solution along {names[index + 1]} (to {np.round(leg[-1], 3).tolist()})"
                paths.append(([approach] if index == 0 else []) + path)
                self.arm.set_joints(path[-1])
            return paths
        finally:
            self.arm.set_joints(start)


class ArmInTheLoop:
    """An episode simulator (evaluation.episode's protocol) that carries out each placement with the arm.

    Closed-loop planning: the planner sees the box as the arm left it. An
    unreachable or colliding placement is a SimulationError, so the episode
    leaves that object out and goes on.
    """

    def __init__(self, executor: PlanExecutor) -> None:
        self.executor = executor
        self.report = ExecutionReport()

    def place(self, instance: ObjectInstance, position: Sequence[float], quaternion: Sequence[float]
              ) -> PlacementOutcome:
        done = self.executor.execute(len(self.report.placements), instance, position, quaternion)
        self.report.placements.append(done)
        if not done.reachable or done.skipped:
            raise SimulationError(f"the arm cannot carry it out: {done.unreachable or done.skipped}")
        return self.executor.last_outcome

    def scan_heightmap(self) -> np.ndarray:
        return self.executor.simulator.scan_heightmap()


def _static_block(client: int, centre, half_extents, rgb) -> int:
    """A static box (the robot's pedestal, the pick table)."""
    collision = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half_extents, physicsClientId=client)
    visual = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half_extents, rgbaColor=[*rgb, 1.0],
                                  physicsClientId=client)
    return pb.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=collision, baseVisualShapeIndex=visual,
                              basePosition=list(centre), physicsClientId=client)


def _grasp_offset(instance: ObjectInstance, quaternion: np.ndarray) -> tuple[np.ndarray, float]:
    """The grasp point (top centre of the object in this orientation) relative to its canonical origin,
    and the object's lowest point relative to the origin (z)."""
    vertices = np.asarray(instance.scaled_mesh().vertices, dtype=float) @ quaternion_to_matrix(quaternion).T
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    centre = (low[:2] + high[:2]) / 2
    return np.array([centre[0], centre[1], high[2]]), float(low[2])


def cell_camera_image(client: int, width: int = 400, height: int = 300) -> np.ndarray:
    """uint8 RGB view of the whole cell: box, arm and pick station."""
    view = pb.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=[0.0, 0.0, 0.40], distance=1.9, yaw=-150.0, pitch=-30.0, roll=0.0, upAxisIndex=2,
    )
    projection = pb.computeProjectionMatrixFOV(50.0, width / height, 0.05, 6.0)
    _, _, rgba, _, _ = pb.getCameraImage(
        width=width, height=height, viewMatrix=view, projectionMatrix=projection, renderer=pb.ER_TINY_RENDERER,
        flags=pb.ER_NO_SEGMENTATION_MASK, physicsClientId=client,
    )
    return np.reshape(np.asarray(rgba, dtype=np.uint8), (height, width, 4))[:, :, :3].copy()


class FrameRecorder:
    """Keeps a camera frame of the cell every `every` physics steps (for a GIF).

    At `max_frames` it drops every other frame and records half as often, so a
    long plan is shown whole, at a coarser pace.
    """

    def __init__(self, client: int, every: int = 12, max_frames: int = 400) -> None:
        self.client, self.every, self.max_frames = client, every, max_frames
        self.frames: list[np.ndarray] = []
        self._steps = 0

    def __call__(self) -> None:
        self._steps += 1
        if self._steps % self.every:
            return
        if len(self.frames) >= self.max_frames:
            self.frames = self.frames[::2]
            self.every *= 2
        self.frames.append(cell_camera_image(self.client))

    def write_gif(self, path, fps: float = 10.0) -> None:
        import imageio.v3 as iio

        if not self.frames:
            raise ValueError("no frames were recorded")
        iio.imwrite(path, np.stack(self.frames), duration=1000.0 / fps, loop=0)
