"""The node suite under faults and hostile requests, over real DDS: always an answer, bounded
requests, plans nobody can corrupt, relative names, stamps and the `pack` action.

Each bringup gets its own ROS_DOMAIN_ID; the nodes run this working tree.
"""
from __future__ import annotations

import io
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

pytest.importorskip("packing_msgs", reason="packing_msgs is not built; run scripts/build_interfaces.sh .venv")

from packing_msgs.msg import ObjectViews  # noqa: E402
from packing_msgs.srv import ApplyPlacement, PlanPacking, PlanPlacement, ResetScene  # noqa: E402

from packing_msgs_py import heightmap_to_image  # noqa: E402
from packing_planner.ros.bringup import Bringup, BringupError  # noqa: E402
from packing_planner.ros.client_tools import RosCliError, send_goal, spec_request  # noqa: E402
from packing_sim.case_spec import CaseSpec  # noqa: E402

from ros_suite import (  # noqa: E402
    BOX_SHAPE, NODE_PARAMETERS, domain_id, env_domain, node_env, placement, start_suite, stop_suite, wait_until,
)

FAST = 1.0  # s: a refused oversized request is answered within this


def plan_request(mesh_paths, items: int = 0, method: str = "bbox-hm", **fields) -> PlanPacking.Request:
    request = spec_request(PlanPacking, CaseSpec(mesh_paths=tuple(mesh_paths), items=items, seed=0))
    request.method = method
    for name, value in fields.items():
        setattr(request, name, value)
    return request


class PlanInFlight:
    """A plan_packing call sent asynchronously; `first_placement` is set once a placement was echoed."""

    def __init__(self, suite, request: PlanPacking.Request) -> None:
        self.echoed = []
        self.first_placement = threading.Event()
        self.answered = threading.Event()

        def echo(msg) -> None:
            self.echoed.append(msg)
            self.first_placement.set()

        self.subscription = suite.session.subscribe("/packing/planned_placements", echo)
        # placements are volatile: a call sent before discovery matched the publisher loses them
        wait_until(lambda: self.subscription.get_publisher_count() > 0)
        suite.session.wait_for_service(PlanPacking, "/plan_packing", timeout=30.0)
        self.future = suite.session.client(PlanPacking, "/plan_packing").call_async(request)
        self.future.add_done_callback(lambda _: self.answered.set())

    def response(self, timeout: float) -> PlanPacking.Response:
        assert self.answered.wait(timeout), f"plan_packing gave no answer within {timeout} s"
        return self.future.result()


def catalog_entry(suite, scale: float) -> ObjectViews:
    """The brick's catalog entry as if it were drawn at `scale`."""
    entry = suite.reset(suite.mesh_paths[:1]).catalog.objects[0]
    factor = scale / entry.scale
    entry.scale = scale
    entry.volume *= factor**3
    entry.size.x, entry.size.y, entry.size.z = (v * factor for v in (entry.size.x, entry.size.y, entry.size.z))
    return entry


def worker_answers(suite) -> bool:
    """Whether worker_node answers a placement request within 2 s; a try that fails drops the client, so
    the next one discovers the service afresh (once, in a clean-clone CI run, one client kept across the
    restart got no answer for 60 s; four reruns passed)."""
    request = PlanPlacement.Request(box_heightmap=heightmap_to_image(np.zeros(BOX_SHAPE, np.float32)))
    try:
        return not suite.call(PlanPlacement, "/packing/plan_placement", request, timeout=2.0).success
    except RosCliError:
        suite.session.drop_client("/packing/plan_placement")
        return False


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError(f"no VmRSS for pid {pid}")


# --- always an answer ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def faulty(mesh_paths):
    """A suite with a short call_timeout whose nodes the tests kill."""
    running = start_suite(domain_id(3), mesh_paths, {**NODE_PARAMETERS, "call_timeout": "3.0"})
    yield running
    stop_suite(running)


def test_the_first_latched_heightmap_is_stamped(faulty):
    heightmaps = []
    faulty.session.subscribe("/packing/box_heightmap", heightmaps.append)
    wait_until(lambda: heightmaps)
    stamp = heightmaps[0].header.stamp
    assert stamp.sec > 0 and heightmaps[0].header.frame_id == "box"


def killed_mid_plan(suite, node: str, method: str = "bbox-hm") -> PlanPacking.Response:
    """The answer to a 12-object plan (call_timeout 3 s) whose `node` is killed after its first placement.

    Checked: it comes within 5 s of the kill, fails naming the node and keeps the placements echoed.
    """
    plan = PlanInFlight(suite, plan_request(suite.mesh_paths, items=12, method=method))
    assert plan.first_placement.wait(120.0), suite.logs()
    os.kill(suite.bringup.pids()[node], signal.SIGKILL)
    killed_at = time.monotonic()
    response = plan.response(3.0 + 10.0)
    assert time.monotonic() - killed_at < 3.0 + 2.0
    assert not response.success and node in response.message, response.message
    assert len(response.placements) >= 1
    assert [p.object_id for p in response.placements] == [m.object_id for m in plan.echoed]
    return response


def test_a_plan_whose_worker_dies_answers_in_time_with_its_placements_and_the_worker_is_restarted(faulty):
    response = killed_mid_plan(faulty, "worker_node")
    placed = {p.object_id for p in response.placements}
    skipped = {s.object_id: s.reason for s in response.skipped}
    assert placed | set(skipped) == set(range(12))  # every object is placed or skipped with its reason
    assert any("worker_node" in reason for reason in skipped.values())

    wait_until(lambda: [c.node for c in faulty.bringup.crashes] == ["worker_node"])
    assert faulty.bringup.crashes[0].code == -signal.SIGKILL
    wait_until(lambda: faulty.bringup.exited() is None, timeout=30.0)  # restarted after its backoff
    wait_until(lambda: worker_answers(faulty), timeout=60.0)  # up, and discovered again
    again = faulty.call(PlanPacking, "/plan_packing", plan_request(faulty.mesh_paths[:3]), timeout=120.0)
    if not again.success and "did not answer" in again.message:
        # seen about once in six runs: right after the restart DDS can lose one of the manager's requests
        # (the plan fails, naming the worker); the next plan must be served
        again = faulty.call(PlanPacking, "/plan_packing", plan_request(faulty.mesh_paths[:3]), timeout=120.0)
    assert again.success, again.message + faulty.logs()


def test_a_physics_teachers_plan_whose_sim_node_dies_names_it_in_time_and_keeps_its_placements(mesh_paths):
    running = start_suite(domain_id(6), mesh_paths, {**NODE_PARAMETERS, "call_timeout": "3.0", "trial_timeout": "1.0"})
    try:
        response = killed_mid_plan(running, "sim_node", method="bbox+hm-check")
        assert "try_placement" in response.message or "apply_placement" in response.message, response.message
    finally:
        stop_suite(running)


def test_sigint_during_a_plan_answers_cancelled_and_stops_every_node_within_3_s(faulty):
    plan = PlanInFlight(faulty, plan_request(faulty.mesh_paths, items=30))
    assert plan.first_placement.wait(120.0), faulty.logs()
    start = time.monotonic()
    codes = faulty.bringup.stop()
    assert time.monotonic() - start < 3.0, faulty.logs()
    assert codes == {"sim_node": 0, "worker_node": 0, "manager_node": 0}, faulty.logs()
    response = plan.response(1.0)
    assert not response.success and "cancelled" in response.message, response.message
    assert len(response.placements) >= 1


def test_the_suite_starts_and_stops_cleanly_again_and_again_idle_and_with_a_plan_in_flight(mesh_paths):
    for cycle in range(4):
        running = start_suite(domain_id(4), mesh_paths, NODE_PARAMETERS)
        if cycle % 2:
            plan = PlanInFlight(running, plan_request(mesh_paths, items=30))
            assert plan.first_placement.wait(120.0), running.logs()
        start = time.monotonic()
        codes = stop_suite(running)
        assert time.monotonic() - start < 3.0 and set(codes.values()) == {0}, (cycle, codes, running.logs())


def test_packing_bringup_restarts_a_crashed_node_and_exits_1_when_one_crashed(mesh_paths):
    parameters = [arg for name, value in NODE_PARAMETERS.items() for arg in ("-p", f"{name}:={value}")]
    bringup = subprocess.Popen(
        [sys.executable, "-m", "packing_planner.cli", "bringup", *parameters], env=node_env(domain_id(5)),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        ready = bringup.stdout.readline()
        assert "packing bringup: ready" in ready, ready + bringup.stderr.read(2000)
        worker = int(re.search(r"worker_node pid (\d+)", ready).group(1))
        os.kill(worker, signal.SIGKILL)
        for line in bringup.stderr:
            if "restarted worker_node" in line:
                break
        bringup.send_signal(signal.SIGTERM)
        code = bringup.wait(timeout=20.0)
        rest = bringup.stderr.read()
    finally:
        if bringup.poll() is None:
            bringup.kill()
    assert code == 1 and "1 node crash(es) while up: worker_node (code -9)" in rest, rest


# --- one suite per namespace and domain ---------------------------------------------------------------


def test_a_second_suite_in_the_same_namespace_is_refused_and_a_namespace_moves_the_whole_suite(suite):
    intruder = Bringup(parameters=NODE_PARAMETERS, env=node_env(suite.domain))
    try:
        with pytest.raises(BringupError, match="already running on ROS_DOMAIN_ID .* in namespace ./.: .* answered"):
            intruder.start()
    finally:
        intruder.stop()  # nothing to stop when refused; a suite started by mistake must not outlive the test
    other = start_suite(suite.domain, suite.mesh_paths, NODE_PARAMETERS, namespace="/robot2")
    try:
        expected = {"/robot2/plan_packing", "/robot2/packing/reset_scene", "/robot2/packing/plan_placement"}
        wait_until(lambda: expected <= {name for name, _ in other.session.node.get_service_names_and_types()})
        moved = other.call(PlanPacking, "/robot2/plan_packing", plan_request(suite.mesh_paths[:2]), timeout=120.0)
        assert moved.success, moved.message
        root = suite.call(PlanPacking, "/plan_packing", plan_request(suite.mesh_paths[2:4]), timeout=120.0)
        assert root.success, root.message
        assert [p.object_name for p in moved.placements] != [p.object_name for p in root.placements]
    finally:
        codes = stop_suite(other)
    assert set(codes.values()) == {0}, other.logs()


# --- bounded requests -----------------------------------------------------------------------------------


def test_oversized_requests_are_refused_in_under_a_second_and_memory_returns_to_its_baseline(suite, tmp_path):
    worker = suite.bringup.pids()["worker_node"]
    small = suite.call(PlanPlacement, "/packing/plan_placement", PlanPlacement.Request(
        box_heightmap=heightmap_to_image(np.zeros(BOX_SHAPE, np.float32)), object=catalog_entry(suite, 1.0)))
    assert small.success and small.found, small.message
    baseline = rss_mb(worker)
    answers = {}
    for scale in (40.0, 8.0, 1000.0):
        start = time.monotonic()
        answers[scale] = suite.call(PlanPlacement, "/packing/plan_placement", PlanPlacement.Request(
            box_heightmap=heightmap_to_image(np.zeros(BOX_SHAPE, np.float32)), object=catalog_entry(suite, scale)))
        assert time.monotonic() - start < FAST + 0.5  # + the reset catalog_entry makes
    assert not answers[40.0].success and "limits.max_scale" in answers[40.0].message
    assert not answers[1000.0].success and "limits.max_scale" in answers[1000.0].message
    assert answers[8.0].success and not answers[8.0].found  # 0.96 m: larger than the box in every orientation

    start = time.monotonic()
    huge = suite.call(PlanPacking, "/plan_packing", plan_request(suite.mesh_paths, items=2147483647))
    assert time.monotonic() - start < FAST
    assert not huge.success and "limits.max_items" in huge.message, huge.message

    sparse = tmp_path / "sparse.obj"
    with open(sparse, "wb") as handle:
        handle.truncate(2 * 1024**3)  # 2 GB of nothing, on no disk space
    start = time.monotonic()
    alone = suite.call(PlanPacking, "/plan_packing", plan_request([str(sparse)]))
    assert time.monotonic() - start < FAST + 1.0
    assert not alone.success and "limits.max_mesh_file_mb" in alone.message, alone.message
    assert rss_mb(worker) < baseline + 50.0


def test_the_time_budget_is_a_deadline_the_plan_honours(suite):
    suite.reset(suite.mesh_paths)  # meshes preprocessed: the budget is spent planning
    start = time.monotonic()
    response = suite.call(PlanPacking, "/plan_packing", plan_request(suite.mesh_paths, items=40, time_budget=1.0))
    elapsed = time.monotonic() - start
    assert response.success, response.message
    assert elapsed < 1.0 + 2.0, elapsed  # the budget, plus the scene reset and the last call's answer
    reasons = {s.reason for s in response.skipped}
    assert "time budget exhausted" in reasons and len(response.placements) < 40


# --- plans nobody can corrupt ---------------------------------------------------------------------------


def test_a_second_client_cannot_disturb_a_running_plan(suite):
    alone = suite.call(PlanPacking, "/plan_packing", plan_request(suite.mesh_paths, items=14), timeout=300.0)
    assert alone.success, alone.message
    plan = PlanInFlight(suite, plan_request(suite.mesh_paths, items=14))
    assert plan.first_placement.wait(120.0), suite.logs()
    reset = suite.call(ResetScene, "/packing/reset_scene", ResetScene.Request(mesh_paths=suite.mesh_paths[:1]))
    assert not reset.success and "holds the scene" in reset.message, reset.message
    apply = suite.call(ApplyPlacement, "/packing/apply_placement",
                       ApplyPlacement.Request(placement=placement(5, (0.2, 0.2, 0.1))))
    assert not apply.success and "holds the scene" in apply.message, apply.message
    response = plan.response(300.0)
    assert response.success, response.message
    assert [p.object_id for p in response.placements] == [p.object_id for p in alone.placements]
    assert [s.reason for s in response.skipped] == [s.reason for s in alone.skipped]
    free = suite.call(ResetScene, "/packing/reset_scene", ResetScene.Request(mesh_paths=suite.mesh_paths[:1]))
    assert free.success, free.message  # the plan released the scene


def test_every_object_asked_for_and_not_planned_is_in_the_response_with_its_reason(suite, tmp_path):
    text = tmp_path / "notes.obj"
    text.write_text("this is not a mesh\n")
    garbage = tmp_path / "garbage.stl"
    garbage.write_bytes(np.random.default_rng(0).integers(0, 256, 3000, dtype=np.uint8).tobytes())
    huge = tmp_path / "huge.stl"
    trimesh.creation.box(extents=(1.0, 1.0, 1.0)).export(huge)
    asked = [suite.mesh_paths[0], str(text), "/etc/passwd", str(garbage), str(huge)]
    response = suite.call(PlanPacking, "/plan_packing", plan_request(asked))
    assert response.success, response.message
    assert "of 5 objects" in response.message, response.message
    skipped = {s.name: s.reason for s in response.skipped if s.object_id == -1}
    assert set(skipped) == set(asked[1:]), skipped
    assert "holds no triangles" in skipped[str(text)]
    assert "is not a mesh file" in skipped["/etc/passwd"] and "no file extension" in skipped["/etc/passwd"]
    assert "holds no triangles" in skipped[str(garbage)] and "ModuleNotFound" not in skipped[str(garbage)]
    assert "too large for the" in skipped[str(huge)]


# --- ROS conventions ------------------------------------------------------------------------------------


def test_catalog_views_are_stamped(suite):
    response = suite.call(ResetScene, "/packing/reset_scene", ResetScene.Request(mesh_paths=suite.mesh_paths[:2]))
    assert response.success, response.message
    stamps = [view.header.stamp for entry in response.catalog.objects for view in entry.views]
    assert len(stamps) == 12 and all(stamp.sec > 0 for stamp in stamps)
    assert response.box_heightmap.header.stamp.sec > 0


def test_the_pack_action_gives_feedback_per_placement_and_can_be_cancelled(suite):
    out = io.StringIO()
    with env_domain(suite.domain):
        code = send_goal(CaseSpec(mesh_paths=tuple(suite.mesh_paths[:3])), "bbox-hm", 0.0, 120.0, out)
    text = out.getvalue()
    assert code == 0 and "status: succeeded" in text, text
    feedback = [line for line in text.splitlines() if line.startswith("feedback:")]
    assert len(feedback) == text.count("object_name:") >= 2  # one feedback line per placement in the result
    assert feedback[0].startswith("feedback: 1/3")

    out = io.StringIO()
    with env_domain(suite.domain):
        code = send_goal(CaseSpec(mesh_paths=tuple(suite.mesh_paths), items=30), "bbox-hm", 0.0, 120.0, out,
                         cancel_after=2)
    text = out.getvalue()
    assert code == 1 and "status: canceled" in text and "cancelled by the client" in text, text
    placed = text.count("object_name:")
    assert 2 <= placed < 30
