"""executor_node over real DDS: the execute_plan action carries a plan out with feedback per
placement, publishes joint_states and the observed heightmap, and can be cancelled."""
from __future__ import annotations

import threading
import time

import pytest

pytest.importorskip("packing_msgs", reason="packing_msgs is not built; run scripts/build_interfaces.sh .venv")

from packing_msgs.action import ExecutePlan  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from sensor_msgs.msg import Image, JointState  # noqa: E402

from packing_msgs_py import placement_to_msg  # noqa: E402
from packing_planner.evaluation.planning import plan_case  # noqa: E402
from packing_planner.ros.bringup import EXECUTOR_NODE, Bringup  # noqa: E402
from packing_planner.ros.client_tools import ClientSession  # noqa: E402
from packing_planner.settings import PackingConfig  # noqa: E402
from packing_sim.case_spec import CaseSpec, build_case  # noqa: E402

from ros_suite import domain_id, node_env, write_meshes  # noqa: E402


@pytest.fixture(scope="module")
def executor(tmp_path_factory):
    domain = domain_id(7)
    bringup = Bringup(env=node_env(domain), nodes=(EXECUTOR_NODE,))
    bringup.start()
    try:
        bringup.wait_ready(timeout=120.0)
        with ClientSession(f"executor_test_{domain}", domain_id=domain) as session:
            yield bringup, session
    finally:
        codes = bringup.stop()
    assert codes == {"executor_node": 0}


def planned_placements(meshes, count: int):
    """A bbox-hm plan of the first `count` meshes, made in-process."""
    config = PackingConfig()
    case, _ = build_case(config, CaseSpec(mesh_paths=tuple(meshes[:count])))
    planned = plan_case(config, case, "bbox-hm", 0, "meshes")
    planned.simulator.close()
    return planned.plan.placements


def send(session, goal, cancel_after: int = 0, timeout: float = 300.0):
    client = ActionClient(session.node, ExecutePlan, "/execute_plan")
    assert client.wait_for_server(timeout_sec=30.0)
    feedback, done, outcome = [], threading.Event(), {}

    def on_feedback(message) -> None:
        feedback.append(message.feedback)
        if cancel_after and len(feedback) == cancel_after:
            outcome["handle"].cancel_goal_async()

    def accepted(future) -> None:
        outcome["handle"] = future.result()
        outcome["handle"].get_result_async().add_done_callback(lambda f: (outcome.update(result=f.result()),
                                                                          done.set()))

    session.in_spin_thread(lambda: client.send_goal_async(goal, feedback_callback=on_feedback)
                           .add_done_callback(accepted))
    assert done.wait(timeout), "no result"
    client.destroy()
    return feedback, outcome["result"]


def test_execute_plan_carries_a_plan_out_with_feedback_joint_states_and_heightmaps(executor, tmp_path):
    _bringup, session = executor
    meshes = write_meshes(tmp_path)
    spec = CaseSpec(mesh_paths=tuple(meshes[:4]))
    config = PackingConfig()
    case, _ = build_case(config, spec)
    planned = plan_case(config, case, "bbox-hm", 0, "meshes")
    planned.simulator.close()
    joint_states, heightmaps = [], []
    session.node.create_subscription(JointState, "/joint_states", joint_states.append, 100)
    session.node.create_subscription(Image, "/packing/observed_heightmap", heightmaps.append, 10)
    goal = ExecutePlan.Goal(mesh_paths=list(spec.mesh_paths),
                            placements=[placement_to_msg(p) for p in planned.plan.placements])
    feedback, answer = send(session, goal)
    result = answer.result
    assert answer.status == 4 and result.success, result.message  # succeeded
    assert len(result.executions) == len(planned.plan.placements) == len(feedback) >= 3
    assert [f.done for f in feedback] == list(range(1, len(feedback) + 1))
    assert result.reachable == len(result.executions) and result.within_tolerance >= len(result.executions) - 1
    assert [e.object_id for e in result.executions] == [p.object_id for p in planned.plan.placements]
    assert joint_states and len(joint_states[-1].name) == 6 and "shoulder_pan_joint" in joint_states[-1].name
    assert heightmaps and heightmaps[-1].header.frame_id == "box"

    feedback, answer = send(session, goal, cancel_after=1)
    assert answer.status == 5, answer.result.message  # canceled
    assert 1 <= len(answer.result.executions) < len(goal.placements)
    assert answer.result.message.startswith("cancelled")


def test_a_goal_without_placements_carries_out_the_latest_plan_on_the_plan_topic(executor, tmp_path):
    from packing_msgs.msg import PlacementArray
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    _bringup, session = executor
    meshes = write_meshes(tmp_path)
    placements = planned_placements(meshes, 3)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)
    publisher = session.node.create_publisher(PlacementArray, "/packing/plan", latched)
    publisher.publish(PlacementArray(placements=[placement_to_msg(p) for p in placements]))
    time.sleep(1.0)  # discovery: the executor's subscription matches the new publisher
    feedback, answer = send(session, ExecutePlan.Goal(mesh_paths=list(meshes[:3])))
    assert answer.status == 4, answer.result.message
    assert [e.object_id for e in answer.result.executions] == [p.object_id for p in placements]
    session.node.destroy_publisher(publisher)


def test_a_goal_naming_another_case_fails_with_a_message(executor, tmp_path):
    _bringup, session = executor
    meshes = write_meshes(tmp_path)
    goal = ExecutePlan.Goal(mesh_paths=list(meshes[3:4]),
                            placements=[placement_to_msg(p) for p in planned_placements(meshes, 2)])
    _feedback, answer = send(session, goal)
    assert answer.status == 6 and "is not in the case the goal names" in answer.result.message  # aborted


def test_plan_packing_with_execute_plans_in_closed_loop_like_packing_plan_execute(suite):
    from packing_msgs.srv import PlanPacking

    from packing_planner.ros.client_tools import spec_request
    from ros_suite import IN_PROCESS_CONFIG, pose_values

    spec = CaseSpec(mesh_paths=tuple(suite.mesh_paths[:4]))
    request = spec_request(PlanPacking, spec)
    request.method, request.execute = "bbox-hm", True
    response = suite.call(PlanPacking, "/plan_packing", request, timeout=300.0)
    assert response.success, response.message
    case, _ = build_case(IN_PROCESS_CONFIG, spec)
    expected = plan_case(IN_PROCESS_CONFIG, case, "bbox-hm", 0, "meshes", execute=True)
    expected.simulator.close()
    assert [m.object_id for m in response.placements] == [p.object_id for p in expected.plan.placements]
    for made, msg in zip(expected.plan.placements, response.placements):
        assert pose_values(msg.settled_pose) == pytest.approx(
            (*made.settled_position, *made.settled_quaternion), abs=1e-6)
    assert expected.execution.summary()["reachable"] == len(response.placements) >= 3
