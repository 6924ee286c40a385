"""`packing call`, `send-goal`, `echo` and `bench-ros`: the suite's stand-ins for the ros2 CLI.

PyPI has no `ros2` command, so these talk to the nodes with rclpy directly:
`call` sends one service request and prints the response as YAML (images
summarised), `send-goal` sends a `pack` action goal and prints its feedback as
it comes and then the result, `echo` prints a topic's messages as YAML
separated by `---`, and `bench-ros` plans one case in-process and over ROS and
prints both wall times. Names are relative to `namespace` (the suite's
`packing bringup --namespace`).
"""
from __future__ import annotations

import math
import sys
import threading
import time
from typing import Any, Callable, Sequence, TextIO

import yaml

from packing_sim.case_spec import CaseSpec

CALLABLE_SERVICES = {  # `packing call` name -> (relative service name, packing_msgs/srv type)
    "plan_packing": ("plan_packing", "PlanPacking"),
    "reset_scene": ("packing/reset_scene", "ResetScene"),
}
PACK_ACTION = "pack"
# relative topic name -> (message module, message type, transient local)
TOPICS = {
    "packing/planned_placements": ("packing_msgs.msg", "Placement", False),
    "packing/plan": ("packing_msgs.msg", "PlacementArray", True),
    "packing/markers": ("visualization_msgs.msg", "MarkerArray", True),
    "packing/box_heightmap": ("sensor_msgs.msg", "Image", True),
    "packing/object_catalog": ("packing_msgs.msg", "ObjectCatalog", True),
}


class RosCliError(RuntimeError):
    """A call or echo could not be done (unknown topic, no answer in time)."""


class ClientSession:
    """An rclpy context, node and executor spinning in a background thread, for client tools.

    A private context leaves the process's default context and signal handlers alone.
    """

    def __init__(self, name: str = "packing_cli", domain_id: int | None = None) -> None:
        """domain_id: the ROS domain (None: $ROS_DOMAIN_ID, else 0)."""
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._clients: dict[str, Any] = {}
        self._spinner = threading.Thread(target=self._spin, daemon=True)
        self._spinner.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        try:
            self.executor.spin()
        except ExternalShutdownException:
            pass

    def in_spin_thread(self, function: Callable[[], Any]) -> Any:
        """Run `function` in the executor's thread (an rclpy task, its Future returned).

        rclpy 7's ActionClient.send_goal_async, called from another thread while
        the executor spins, can lose a goal response that arrives before it has
        recorded the request, and the goal then never completes (ros2/rclpy#1123);
        sent from the spinning thread, no response can overtake it.
        """
        return self.executor.create_task(function)

    def client(self, service_type: Any, service_name: str) -> Any:
        """The session's client of a service (created once, so discovery happens once)."""
        if service_name not in self._clients:
            self._clients[service_name] = self.node.create_client(service_type, service_name)
        return self._clients[service_name]

    def drop_client(self, service_name: str) -> None:
        """Destroy the session's client of a service (the next call makes and discovers a new one); in the
        spin thread, which may be waiting on the client's handle."""
        client = self._clients.pop(service_name, None)
        if client is not None:
            self.in_spin_thread(lambda: self.node.destroy_client(client))

    def wait_for_service(self, service_type: Any, service_name: str, timeout: float) -> float:
        """Seconds until the service was discovered; RosCliError after `timeout` s."""
        client = self.client(service_type, service_name)
        start = time.monotonic()
        while not client.service_is_ready():
            if time.monotonic() - start > timeout:
                raise RosCliError(f"service {service_name} is not available (waited {timeout:g} s); "
                                  "is `packing bringup` running with the same ROS_DOMAIN_ID?")
            time.sleep(0.02)
        return time.monotonic() - start

    def call(self, service_type: Any, service_name: str, request: Any, timeout: float) -> Any:
        """The response of one call; RosCliError when the service is missing or silent for `timeout` s."""
        waited = self.wait_for_service(service_type, service_name, timeout)
        client = self.client(service_type, service_name)
        answered = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _: answered.set())
        if not answered.wait(max(0.0, timeout - waited)):
            client.remove_pending_request(future)
            raise RosCliError(f"service {service_name} did not answer within {timeout:g} s")
        return future.result()

    def subscribe(self, topic: str, callback: Callable[[Any], None]) -> Any:
        """Subscribe to one of the suite's TOPICS with its QoS (transient local where it is latched)."""
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        message_type, latched = topic_type(topic)
        qos = QoSProfile(
            depth=100 if not latched else 1,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
            reliability=ReliabilityPolicy.RELIABLE,
        )
        return self.node.create_subscription(message_type, topic, callback, qos)

    def close(self) -> None:
        """Stop spinning, then destroy the node: destroyed while the spin thread builds its wait set,
        its handles raise InvalidHandle in that thread."""
        self.executor.shutdown()
        self._spinner.join(timeout=5.0)
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> ClientSession:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


def topic_type(topic: str) -> tuple[Any, bool]:
    """(message class, transient local) of one of the suite's topics, in any namespace; RosCliError for another."""
    import importlib

    relative = next((name for name in TOPICS if topic.strip("/") == name or topic.endswith("/" + name)), None)
    if relative is None:
        raise RosCliError(f"unknown topic {topic!r}; the suite's topics are: "
                          f"{', '.join('/' + name for name in TOPICS)} (in the suite's namespace)")
    module, name, latched = TOPICS[relative]
    return getattr(importlib.import_module(module), name), latched


def message_yaml(msg: Any) -> str:
    """A message as YAML, images summarised (like `ros2 topic echo` / `ros2 service call`)."""
    from packing_msgs_py import message_to_dict

    return yaml.safe_dump(message_to_dict(msg, summarize_images=True), sort_keys=False, width=120)


def spec_request(request_type: Any, spec: CaseSpec) -> Any:
    """A PlanPacking or ResetScene request (or a Pack goal) naming the spec's objects."""
    request = request_type.Goal() if hasattr(request_type, "Goal") else request_type.Request()
    request.object_names = list(spec.object_names)
    request.object_set = spec.object_set
    request.items = spec.items
    request.seed = spec.seed
    request.mesh_paths = list(spec.mesh_paths)
    request.mesh_scale = spec.mesh_scale
    return request


def call_service(service: str, spec: CaseSpec, method: str, time_budget: float, timeout: float,
                 out: TextIO = sys.stdout, namespace: str = "", execute: bool = False) -> int:
    """`packing call SERVICE ...`: send the request, print the response as YAML; 0 if success."""
    from packing_msgs import srv

    from packing_planner.ros.bringup import qualified

    if service not in CALLABLE_SERVICES:
        raise RosCliError(f"unknown service {service!r}; use one of {', '.join(CALLABLE_SERVICES)}")
    name, type_name = CALLABLE_SERVICES[service]
    service_type = getattr(srv, type_name)
    request = spec_request(service_type, spec)
    if service == "plan_packing":
        request.method = method
        request.time_budget = time_budget
        request.execute = execute
    with ClientSession() as session:
        response = session.call(service_type, qualified(namespace, name), request, timeout)
    out.write(message_yaml(response))
    return 0 if response.success else 1


FEEDBACK_GRACE_S = 1.0  # s the result waits for feedback still on its way (feedback and result travel apart)


def send_goal(spec: CaseSpec, method: str, time_budget: float, timeout: float, out: TextIO = sys.stdout,
              namespace: str = "", cancel_after: int = 0, execute: bool = False) -> int:
    """`packing send-goal`: a `pack` goal; one line per feedback as it comes, then the result as YAML.

    The feedback of the last placements may reach the client after the result (a topic and a
    service): the result waits up to FEEDBACK_GRACE_S for one feedback line per placement it holds.
    cancel_after > 0 cancels the goal after that many placements. 0 if the result is a success.
    """
    from packing_msgs.action import Pack
    from rclpy.action import ActionClient

    from packing_planner.ros.bringup import qualified

    goal = spec_request(Pack, spec)
    goal.method = method
    goal.time_budget = time_budget
    goal.execute = execute
    name = qualified(namespace, PACK_ACTION)
    done = threading.Event()
    outcome: dict[str, Any] = {}
    with ClientSession("packing_send_goal") as session:
        client = ActionClient(session.node, Pack, name)
        if not client.wait_for_server(timeout_sec=min(timeout, 60.0)):
            raise RosCliError(f"action {name} is not available; is `packing bringup` running with the same "
                              "ROS_DOMAIN_ID and namespace?")

        def feedback(message: Any) -> None:
            fb = message.feedback
            position = fb.placement.pose.position
            out.write(f"feedback: {fb.placed}/{fb.total} placed object {fb.placement.object_id} "
                      f"({fb.placement.object_name}) at ({position.x:.3f}, {position.y:.3f}, {position.z:.3f}) m\n")
            out.flush()
            outcome["feedback"] = outcome.get("feedback", 0) + 1
            if cancel_after and fb.placed >= cancel_after and "handle" in outcome and "cancel" not in outcome:
                outcome["cancel"] = outcome["handle"].cancel_goal_async()

        def result_ready(future: Any) -> None:
            outcome["result"] = future.result()
            done.set()

        def accepted(future: Any) -> None:
            handle = future.result()
            if not handle.accepted:
                outcome["rejected"] = True
                done.set()
                return
            outcome["handle"] = handle
            handle.get_result_async().add_done_callback(result_ready)

        sending = session.in_spin_thread(
            lambda: client.send_goal_async(goal, feedback_callback=feedback).add_done_callback(accepted))
        if not done.wait(timeout):
            failure = sending.exception() if sending.done() else None
            raise RosCliError(f"action {name} gave no result within {timeout:g} s"
                              + (f" (sending the goal failed: {failure})" if failure else ""))
        if "result" in outcome:
            deadline = time.monotonic() + FEEDBACK_GRACE_S
            while outcome.get("feedback", 0) < len(outcome["result"].result.placements) and time.monotonic() < deadline:
                time.sleep(0.01)
        client.destroy()
    if outcome.get("rejected"):
        raise RosCliError(f"action {name} rejected the goal")
    result = outcome["result"]
    out.write(f"status: {_GOAL_STATUS.get(result.status, result.status)}\n" + message_yaml(result.result))
    return 0 if result.result.success else 1


_GOAL_STATUS = {4: "succeeded", 5: "canceled", 6: "aborted"}  # action_msgs/GoalStatus


def echo_topic(topic: str, count: int, timeout: float, out: TextIO = sys.stdout) -> int:
    """`packing echo TOPIC`: print `count` messages (0: until the timeout) as YAML documents."""
    topic_type(topic)
    received = threading.Semaphore(0)
    printed = 0
    lock = threading.Lock()

    def show(msg: Any) -> None:
        nonlocal printed
        with lock:
            if count and printed >= count:
                return
            out.write(message_yaml(msg) + "---\n")
            out.flush()
            printed += 1
        received.release()

    deadline = time.monotonic() + timeout if timeout > 0 else math.inf
    with ClientSession("packing_echo") as session:
        session.subscribe(topic, show)
        while not count or printed < count:
            if not received.acquire(timeout=min(1.0, max(0.0, deadline - time.monotonic()))):
                if time.monotonic() >= deadline:
                    break
    return 0 if printed or not count else 1


def bench_ros(config_file: str | None, spec: CaseSpec, method: str, repeats: int = 1,
              out: TextIO = sys.stdout) -> dict[str, Any]:
    """`packing bench-ros`: wall time of planning in-process and over ROS (nodes started here).

    Run i plans the spec with seed + i, first in-process (build_case + plan_case),
    then as one /plan_packing call (the nodes up and discovered before the clock
    starts); a new seed per run keeps the worker's heightmap cache from helping.
    Both sides read the preprocessing cache, warmed before timing. Overhead =
    (ROS total - in-process total) / in-process total.
    """
    import dataclasses

    from packing_msgs.srv import PlanPacking
    from packing_sim.case_spec import build_case
    from packing_planner.settings import load_config

    from packing_planner.ros.bringup import Bringup
    from packing_planner.evaluation.planning import plan_case

    config = load_config(config_file)
    specs = [dataclasses.replace(spec, seed=spec.seed + run) for run in range(max(1, repeats))]
    for run_spec in specs:
        build_case(config, run_spec)  # fill the preprocessing cache, untimed
    times: dict[str, list[float]] = {"in_process_s": [], "ros_s": []}
    same_placements, packed = [], []
    with Bringup(config_file) as bringup, ClientSession("packing_bench") as session:
        ready = bringup.wait_ready()
        session.wait_for_service(PlanPacking, "/plan_packing", timeout=60.0)  # a root-namespace suite
        for run_spec in specs:
            start = time.perf_counter()
            case, _errors = build_case(config, run_spec)
            result = plan_case(config, case, method, run_spec.seed, run_spec.object_set)
            result.simulator.close()
            times["in_process_s"].append(time.perf_counter() - start)

            request = spec_request(PlanPacking, run_spec)
            request.method = method
            start = time.perf_counter()
            response = session.call(PlanPacking, "/plan_packing", request, timeout=600.0)
            times["ros_s"].append(time.perf_counter() - start)
            if not response.success:
                raise RosCliError(f"/plan_packing failed: {response.message}")
            same_placements.append(_same_placements(result.plan.placements, response.placements))
            packed.append(response.metrics.packed)
    in_process, ros = sum(times["in_process_s"]), sum(times["ros_s"])
    summary = {
        "method": method, "items": len(case), "seeds": [s.seed for s in specs], "in_process_s": in_process,
        "ros_s": ros, "overhead": (ros - in_process) / in_process, "runs": times,
        "same_placements": all(same_placements), "packed": packed, "services_ready_s": max(ready.values()),
    }
    runs = ", ".join(f"seed {s.seed}: {a:.2f} / {b:.2f} s" for s, a, b in zip(specs, *times.values()))
    out.write(
        f"{method}, {len(case)} objects ({spec.object_set}), {len(specs)} run(s) (in-process / ROS: {runs})\n"
        f"  in-process  {in_process:7.2f} s\n  over ROS    {ros:7.2f} s\n"
        f"  ROS overhead {100 * summary['overhead']:+.1f} % ((ROS - in-process) / in-process)\n"
        f"  same placements: {'yes' if summary['same_placements'] else 'NO'}; "
        f"nodes ready in {summary['services_ready_s']:.1f} s\n"
    )
    return summary


def _same_placements(planned: Sequence[Any], received: Sequence[Any]) -> bool:
    """Same object ids in the same order at the same poses (1e-9 m, 1e-9 in quaternion terms)."""
    if [p.object_id for p in planned] != [m.object_id for m in received]:
        return False
    for placement, msg in zip(planned, received):
        pose = msg.pose
        values = (pose.position.x, pose.position.y, pose.position.z,
                  pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w)
        if max(abs(a - b) for a, b in zip((*placement.position, *placement.quaternion), values)) > 1e-9:
            return False
    return True
