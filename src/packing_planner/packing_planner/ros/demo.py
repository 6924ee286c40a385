"""The demo over ROS: bring the nodes up, call /plan_packing, echo placements, write JSON and PNG,
then carry the plan out with the simulated UR5 (exec.json, exec.gif, exec.png).

The PNG shows the plan as sim_node settled it: the settled poses from the
response are replayed in a local PackingSimulator, each object frozen where it
came to rest after a single physics step (no new settling), then rendered and
scanned. Every placement is replayed, so the simulator keeps the objects that
stick out of the box (shown) and removes again those that fell out (not shown).
"""
from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from packing_msgs_py.plan import PackingPlan
from packing_sim.case_spec import CaseSpec, build_case
from packing_planner.settings import PackingConfig, load_config

from packing_planner.ros.bringup import Bringup
from packing_planner.policies.methods import DEFAULT_METHOD
from packing_planner.evaluation.planning import write_plan_json
from packing_planner.ros.client_tools import ClientSession, RosCliError, spec_request

PLAN_TIMEOUT = 1800.0  # s: a cold preprocessing cache makes the first scene slow


def run_ros_demo(out_dir: str | Path, items: int = 50, seed: int = 0, method: str = DEFAULT_METHOD,
                 config_file: str | None = None, out: TextIO = sys.stdout) -> dict[str, Path]:
    """Plan `items` easy objects over ROS and execute the plan with the arm; the files written under out_dir."""
    from packing_msgs.srv import PlanPacking

    out_dir = Path(out_dir)
    spec = CaseSpec(object_set="easy", items=items, seed=seed)
    with Bringup(config_file) as bringup:
        print("starting sim_node, worker_node, manager_node ...", file=out, flush=True)
        ready = bringup.wait_ready()
        print(f"nodes ready in {max(ready.values()):.1f} s; calling /plan_packing "
              f"({items} easy objects, seed {seed}, {method})", file=out, flush=True)
        with ClientSession("packing_demo") as session:
            session.subscribe("/packing/planned_placements", lambda msg: _echo_placement(msg, out))
            request = spec_request(PlanPacking, spec)
            request.method = method
            start = time.perf_counter()
            response = session.call(PlanPacking, "/plan_packing", request, PLAN_TIMEOUT)
            elapsed = time.perf_counter() - start
            time.sleep(0.2)  # let the last echoed placement print before the summary
    if not response.success:
        raise RosCliError(f"/plan_packing failed: {response.message}")
    print(f"{response.message} in {elapsed:.1f} s over ROS", file=out, flush=True)
    plan = plan_from_response(response, method, spec)
    config = load_config(config_file)
    paths = {
        "json": write_plan_json(out_dir / "plan.json", plan),
        "png": replay_png(out_dir / "plan.png", plan, spec, config),
    }
    for kind, path in paths.items():
        print(f"{kind} written to {path.resolve()}", file=out, flush=True)
    paths.update(execute_demo_plan(out_dir, plan, spec, config, out))
    return paths


def execute_demo_plan(out_dir: Path, plan: PackingPlan, spec: CaseSpec, config: PackingConfig,
                      out: TextIO) -> dict[str, Path]:
    """The plan carried out by the simulated UR5: exec.json, exec.gif and exec.png under out_dir."""
    from packing_planner.evaluation.plan_execution import execute_plan, write_report

    print(f"carrying out the {len(plan.placements)} placements with the simulated UR5 ...", file=out, flush=True)
    instances = {instance.instance_id: instance for instance in build_case(config, spec)[0]}
    gif, png = out_dir / "exec.gif", out_dir / "exec.png"
    report = execute_plan(plan.to_dict(), instances, config, gif=gif, png=png)
    summary = report.summary()
    print(f"executed: {summary['reachable']} of {summary['placements']} reachable, {summary['within_tolerance']} "
          f"within 2 cm and pi/6 of the plan, {summary['collisions']} with collisions, {summary['time_s']:.1f} s",
          file=out, flush=True)
    paths = {"exec_json": write_report(out_dir / "exec.json", report), "gif": gif, "exec_png": png}
    for kind, path in paths.items():
        print(f"{kind} written to {path.resolve()}", file=out, flush=True)
    return paths


def plan_from_response(response: Any, method: str, spec: CaseSpec) -> PackingPlan:
    """The PackingPlan a PlanPacking response describes (its skipped list is not transmitted)."""
    from packing_msgs_py import msg_to_metrics, msg_to_placement

    placements = [msg_to_placement(msg, step) for step, msg in enumerate(response.placements)]
    return PackingPlan(
        method=method, set_name=spec.object_set, seed=spec.seed, items=spec.items, placements=placements,
        unpacked=[int(object_id) for object_id in response.unpacked], metrics=msg_to_metrics(response.metrics),
    )


def replay_png(path: Path, plan: PackingPlan, spec: CaseSpec, config: PackingConfig) -> Path:
    """Render the plan's settled poses, replayed in a local simulator (see the module docstring)."""
    from packing_sim.simulator import PackingSimulator

    from packing_planner.evaluation.render import save_plan_png

    frozen_in_place = dataclasses.replace(
        config.sim, release_clearance=0.0, min_settle_time=0.0, max_settle_time=config.sim.time_step,
        freeze_settled=True,
    )
    instances = {instance.instance_id: instance for instance in build_case(config, spec)[0]}
    with PackingSimulator(config.box, frozen_in_place) as simulator:
        for placement in plan.placements:
            simulator.place(instances[placement.object_id], placement.settled_position, placement.settled_quaternion)
        return save_plan_png(path, simulator.render_image(), simulator.scan_heightmap(), config.box, plan)


def _echo_placement(msg: Any, out: TextIO) -> None:
    position = msg.pose.position
    state = "stable" if msg.stable else ("unstable" if msg.inside_box else "not inside the box")
    print(f"  placed object {msg.object_id:3d} {msg.object_name:32s} at ({position.x:.3f}, {position.y:.3f}, "
          f"{position.z:.3f}) m, orientation {msg.orientation_index:2d}: {state}", file=out, flush=True)
