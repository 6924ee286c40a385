"""A running node suite for the ROS tests: its own ROS domain, small meshes, a client session.

The nodes run this working tree (`python -m`, PYTHONPATH). Needs the generated
packing_msgs package: run `scripts/build_interfaces.sh .venv` first.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

import trimesh

from packing_msgs.msg import Placement
from packing_msgs.srv import PlanPacking, ResetScene

from packing_planner.ros.bringup import Bringup
from packing_planner.ros.client_tools import ClientSession, spec_request
from packing_planner.settings import PackingConfig
from packing_sim.case_spec import CaseSpec
from packing_sim.ros_config import flatten_config, unflatten_config

ROOT = Path(__file__).resolve().parents[1]
SOURCE_PATH = os.pathsep.join(str(ROOT / "src" / package) for package in ("packing_sim", "packing_planner",
                                                                           "packing_msgs_py"))
# A small pool (8 pybullet objects, none "easy") so that set requests stay cheap on a cold cache.
NODE_PARAMETERS = {
    "pool.sources": "[pybullet]",
    "pool.pybullet_random_urdfs": "0",
    "pool.easy_min_bbox_fill": "2.0",
    "call_timeout": "30.0",
}
IN_PROCESS_CONFIG = unflatten_config(
    {**flatten_config(PackingConfig()), "pool.sources": ["pybullet"], "pool.pybullet_random_urdfs": 0,
     "pool.easy_min_bbox_fill": 2.0}, PackingConfig)
SHAPES = {  # name -> mesh, sizes in metres
    "brick.stl": trimesh.creation.box(extents=(0.12, 0.08, 0.05)),
    "slab.stl": trimesh.creation.box(extents=(0.16, 0.10, 0.03)),
    "cube.obj": trimesh.creation.box(extents=(0.07, 0.07, 0.07)),
    "can.obj": trimesh.creation.cylinder(radius=0.035, height=0.11, sections=24),
    "puck.stl": trimesh.creation.cylinder(radius=0.05, height=0.04, sections=24),
    "bar.ply": trimesh.creation.box(extents=(0.18, 0.04, 0.04)),
}
BOX_SHAPE = PackingConfig().box.shape


def domain_id(offset: int) -> int:
    """A ROS domain of this test process (1..232 are valid on Linux)."""
    return 1 + (os.getpid() * 2 + offset) % 232


def node_env(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [SOURCE_PATH, env.get("PYTHONPATH")]))
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


class Suite:
    """A running bringup with a client session on its domain."""

    def __init__(self, bringup: Bringup, session: ClientSession, domain: int, mesh_paths: list[str]) -> None:
        self.bringup = bringup
        self.session = session
        self.domain = domain
        self.mesh_paths = mesh_paths

    def call(self, service_type, name: str, request, timeout: float = 120.0):
        return self.session.call(service_type, name, request, timeout)

    def reset(self, mesh_paths) -> ResetScene.Response:
        response = self.call(ResetScene, "/packing/reset_scene", ResetScene.Request(mesh_paths=list(mesh_paths)))
        assert response.success, response.message
        return response

    def logs(self) -> str:
        return "\n".join(f"[{name}] {line}" for name, running in self.bringup.processes.items()
                         for line in running.stderr_tail)


def write_meshes(folder: Path) -> list[str]:
    """The SHAPES as mesh files in `folder`; their paths."""
    for name, mesh in SHAPES.items():
        mesh.export(folder / name)
    return [str(folder / name) for name in SHAPES]


def stop_suite(running: Suite) -> dict[str, int | None]:
    """Close the session and stop the nodes; their exit codes."""
    running.session.close()
    return running.bringup.stop()


def start_suite(domain: int, mesh_paths: list[str], parameters: dict[str, str], **bringup_options) -> Suite:
    bringup = Bringup(parameters=parameters, env=node_env(domain), **bringup_options)
    bringup.start()
    try:
        bringup.wait_ready(timeout=120.0)
    except BaseException:
        bringup.stop()
        raise
    return Suite(bringup, ClientSession(f"test_client_{os.getpid()}_{domain}", domain_id=domain), domain, mesh_paths)




# --- helpers ----------------------------------------------------------------------------------------


def tiny_plan(suite: Suite) -> PlanPacking.Response:
    request = spec_request(PlanPacking, CaseSpec(mesh_paths=tuple(suite.mesh_paths[2:4])))
    request.method = "bbox-hm"
    return suite.call(PlanPacking, "/plan_packing", request)


def placement(object_id: int, position, quaternion=(0.0, 0.0, 0.0, 1.0)) -> Placement:
    msg = Placement(object_id=object_id)
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = position
    msg.pose.orientation.x, msg.pose.orientation.y, msg.pose.orientation.z, msg.pose.orientation.w = quaternion
    return msg


def pose_values(pose) -> tuple[float, ...]:
    return (pose.position.x, pose.position.y, pose.position.z,
            pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w)


def wait_until(condition, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.05)


class env_domain:
    """Set ROS_DOMAIN_ID for the CLI helpers that open their own session."""

    def __init__(self, domain: int) -> None:
        self.domain = domain

    def __enter__(self) -> None:
        self.previous = os.environ.get("ROS_DOMAIN_ID")
        os.environ["ROS_DOMAIN_ID"] = str(self.domain)

    def __exit__(self, *exc_info) -> None:
        if self.previous is None:
            os.environ.pop("ROS_DOMAIN_ID", None)
        else:
            os.environ["ROS_DOMAIN_ID"] = self.previous


