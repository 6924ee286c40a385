"""executor_node: planned top-down placements carried out by the simulated UR5 (packing_sim.execution).

Action
  execute_plan              packing_msgs/action/ExecutePlan: the case (named as in PlanPacking)
                            and the placements (empty: the latest on packing/plan), carried out
                            one by one in a fresh box; feedback per placement; a cancel stops
                            before the next one, keeping what was done
Topics
  joint_states              sensor_msgs/JointState, the UR5's joints while it moves
  packing/execution         packing_msgs/PlacementExecution, each placement as carried out
  packing/observed_heightmap  sensor_msgs/Image 32FC1 (m), the box scanned after each release
Subscribes
  packing/plan              packing_msgs/PlacementArray (transient local), manager_node's last plan
Parameters
  config_file and the fields of the scene's config sections (box, sim, pool, cases, limits);
  joint_state_every: physics steps between two joint_states messages (8: 30 Hz at 240 Hz).
All names are relative. One goal at a time; a second is aborted as "busy".
"""
from __future__ import annotations

import math
import threading

from packing_msgs.action import ExecutePlan
from packing_msgs.msg import PlacementArray, PlacementExecution
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Image, JointState

from packing_msgs_py import heightmap_to_image, msg_to_pose
from packing_sim.arm import ArmError
from packing_sim.case_spec import CaseSpecError, build_case, case_spec_from_request
from packing_sim.config import ConfigError, SceneConfig
from packing_sim.execution import PlacementExecution as Execution
from packing_sim.execution import PlanExecutor
from packing_sim.node_runner import action_callback, run_node
from packing_sim.object_model import MeshError
from packing_sim.ros_config import declare_config_parameters, declare_node_parameter
from packing_sim.simulator import PackingSimulator

BOX_FRAME = "box"
LATCHED_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)
GOAL_ERRORS = (CaseSpecError, MeshError, ArmError, ValueError)


def execution_to_msg(done: Execution) -> PlacementExecution:
    """A PlacementExecution message of one carried-out placement (NaN errors when not carried out)."""
    return PlacementExecution(
        step=done.step, object_id=done.object_id, reachable=done.reachable, unreachable=done.unreachable,
        skipped=done.skipped,
        collisions=list(done.collisions),
        position_error=math.nan if done.position_error_m is None else done.position_error_m,
        angle_error=math.nan if done.angle_error_rad is None else done.angle_error_rad,
        stable=done.stable, inside_box=done.inside_box, within_tolerance=done.within_tolerance, time=done.time_s,
    )


class ExecutorNode(Node):
    """ROS front of PlanExecutor (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__("executor_node")
        self.config = declare_config_parameters(self, SceneConfig, partial=True)
        self.joint_state_every = int(declare_node_parameter(
            self, "joint_state_every", 8, "physics steps between two joint_states messages"))
        group = ReentrantCallbackGroup()
        self.latest_plan: PlacementArray | None = None
        self.create_subscription(PlacementArray, "packing/plan", self._on_plan, LATCHED_QOS, callback_group=group)
        self.joint_publisher = self.create_publisher(JointState, "joint_states", 10)
        self.execution_publisher = self.create_publisher(PlacementExecution, "packing/execution", 100)
        self.heightmap_publisher = self.create_publisher(Image, "packing/observed_heightmap", LATCHED_QOS)
        self.busy = threading.Lock()
        self.stopping = False
        self.server = ActionServer(
            self, ExecutePlan, "execute_plan", execute_callback=self.on_execute,
            goal_callback=lambda goal: GoalResponse.ACCEPT, cancel_callback=lambda handle: CancelResponse.ACCEPT,
            callback_group=group,
        )
        self.get_logger().info("ready: execute_plan (action)")

    def _on_plan(self, msg: PlacementArray) -> None:
        self.latest_plan = msg

    def cancel_work(self, reason: str) -> None:
        """Stop a running goal before its next placement (run_node calls this on SIGINT/SIGTERM)."""
        self.stopping = True

    @action_callback("execute_plan", GOAL_ERRORS, ExecutePlan.Result)
    def on_execute(self, goal_handle, result: ExecutePlan.Result) -> None:
        if not self.busy.acquire(blocking=False):
            result.message = "execute_plan: busy with another plan; send the goal again later"
            return
        try:
            self._execute(goal_handle, result)
        finally:
            self.busy.release()

    def _execute(self, goal_handle, result: ExecutePlan.Result) -> None:
        goal = goal_handle.request
        placements = list(goal.placements) or (list(self.latest_plan.placements) if self.latest_plan else [])
        if not placements:
            raise ValueError("no placements: put them in the goal, or plan first (packing/plan is empty)")
        instances = {i.instance_id: i for i in build_case(self.config, case_spec_from_request(goal))[0]}
        for placement in placements:
            instance = instances.get(placement.object_id)
            if instance is None or (placement.object_name and instance.model.name != placement.object_name):
                raise ValueError(f"object {placement.object_id} ({placement.object_name}) is not in the case the goal "
                                 "names: give the case the plan was made with")
        with PackingSimulator(self.config.box, self.config.sim) as simulator:
            executor = PlanExecutor(simulator, self.config.box, self.config.sim)
            executor.on_step = self._joint_state_publisher(executor)
            for index, placement in enumerate(placements):
                if goal_handle.is_cancel_requested or self.stopping:
                    result.message = "cancelled: "
                    break
                position, quaternion = msg_to_pose(placement.pose)
                done = execution_to_msg(executor.execute(index, instances[placement.object_id], position, quaternion))
                result.executions.append(done)
                self.execution_publisher.publish(done)
                self.heightmap_publisher.publish(
                    heightmap_to_image(simulator.scan_heightmap(), BOX_FRAME, self.get_clock().now()))
                goal_handle.publish_feedback(ExecutePlan.Feedback(execution=done, done=index + 1,
                                                                  total=len(placements)))
        executions = result.executions
        result.reachable = sum(e.reachable for e in executions)
        result.within_tolerance = sum(e.within_tolerance for e in executions)
        result.collisions = sum(bool(e.collisions) for e in executions)
        result.time = sum(e.time for e in executions)
        result.success = not result.message and len(executions) == len(placements)
        result.message += (f"{len(executions)} of {len(placements)} placements carried out: {result.reachable} "
                           f"reachable, {result.within_tolerance} within tolerance, {result.collisions} with collisions")

    def _joint_state_publisher(self, executor: PlanExecutor):
        names = [f"joint_{index}" for index in range(6)]
        try:
            import pybullet as pb

            names = [pb.getJointInfo(executor.arm.robot, j, physicsClientId=executor.arm.client)[1].decode()
                     for j in executor.arm.joints]
        except Exception:  # noqa: BLE001 - names are cosmetic
            pass
        steps = 0

        def publish() -> None:
            nonlocal steps
            steps += 1
            if steps % self.joint_state_every:
                return
            message = JointState(name=names, position=[float(q) for q in executor.arm.joint_positions()])
            message.header.stamp = self.get_clock().now().to_msg()
            self.joint_publisher.publish(message)

        return publish


def main(args: list[str] | None = None) -> None:
    """Run executor_node until SIGINT/SIGTERM."""
    run_node("executor_node", ExecutorNode, (ConfigError, ArmError), args, threads=4)


if __name__ == "__main__":
    main()
