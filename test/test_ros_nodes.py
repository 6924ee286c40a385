"""The ROS node suite as real processes on loopback DDS: plans equal `packing plan`'s, malformed
requests are answered with success=false and the nodes go on (faults: test_ros_faults.py).

Each bringup gets its own ROS_DOMAIN_ID; the nodes run this working tree (`python -m`, PYTHONPATH).
Needs the generated packing_msgs package: run `scripts/build_interfaces.sh .venv` first.
"""
from __future__ import annotations

import io
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip("packing_msgs", reason="packing_msgs is not built; run scripts/build_interfaces.sh .venv")

from packing_msgs.srv import ApplyPlacement, PlanPacking, PlanPlacement, SelectObject  # noqa: E402
from rcl_interfaces.srv import GetParameters, ListParameters  # noqa: E402

from packing_msgs_py import heightmap_to_image  # noqa: E402
from packing_planner.evaluation.planning import plan_case  # noqa: E402
from packing_planner.ros.remote import without_views  # noqa: E402
from packing_planner.ros.client_tools import RosCliError, call_service, echo_topic, spec_request  # noqa: E402
from packing_sim.case_spec import CaseSpec, build_case  # noqa: E402
from packing_sim.config import ConfigError  # noqa: E402
from packing_planner.settings import PackingConfig
from packing_sim.ros_config import flatten_config, unflatten_config  # noqa: E402

from ros_suite import BOX_SHAPE, IN_PROCESS_CONFIG, env_domain, placement, pose_values, tiny_plan, wait_until  # noqa: E402


def box_image(heightmap=None, **fields):
    image = heightmap_to_image(np.zeros(BOX_SHAPE, np.float32) if heightmap is None else heightmap)
    for name, value in fields.items():
        setattr(image, name, value)
    return image


def nan_heightmap():
    heightmap = np.zeros(BOX_SHAPE, np.float32)
    heightmap[3, 4] = np.nan
    image = heightmap_to_image(np.zeros(BOX_SHAPE, np.float32))
    image.data = heightmap.tobytes()
    return image


MALFORMED_HEIGHTMAPS = {
    "wrong encoding": (lambda: box_image(encoding="rgb8"), "encoding 'rgb8'"),
    "wrong size": (lambda: heightmap_to_image(np.zeros((100, 100), np.float32)), "100 x 100 pixels"),
    "NaN": (nan_heightmap, "1 NaN"),
    "truncated data": (lambda: box_image(height=BOX_SHAPE[0], step=BOX_SHAPE[1] * 4 + 8), "step x height"),
    "above the lid": (lambda: heightmap_to_image(np.full(BOX_SHAPE, 2.0, np.float32)), "above 0.3 m"),
}


# --- parameters <-> PackingConfig (no ROS needed) ---------------------------------------------------


def test_config_flattens_to_one_parameter_per_field_and_back():
    config = PackingConfig()
    flat = flatten_config(config)
    assert {"box.resolution", "sim.position_tolerance", "heuristics.hm_resolution", "objective.alpha",
            "pool.sources", "orientations.yaw_interval", "top_k"} <= set(flat)
    assert flat["pool.sources"] == list(config.pool.sources)
    assert unflatten_config(flat, PackingConfig) == config


def test_the_sim_node_config_reads_only_the_scene_sections_of_the_suite_file(tmp_path):
    from packing_sim.config import SceneConfig, load_config

    suite_file = tmp_path / "suite.yaml"
    suite_file.write_text("box: {resolution: 100}\nheuristics: {hm_resolution: 50}\ntop_k: 5\n")
    scene = load_config(suite_file, SceneConfig, partial=True)
    assert scene == SceneConfig().replace(box=scene.box) and scene.box.resolution == 100
    assert not hasattr(scene, "heuristics")
    with pytest.raises(ConfigError, match="unknown key"):
        load_config(suite_file, SceneConfig)  # strict: the planner's sections are not the scene's


def test_parameter_overrides_change_single_fields_and_bad_ones_are_rejected():
    config = unflatten_config({"box.resolution": 100, "objective.alpha": 1, "pool.excluded": ["ycb/011_banana"]},
                              PackingConfig)
    assert config.box.resolution == 100 and config.box.length == PackingConfig().box.length
    assert config.objective.alpha == 1.0 and isinstance(config.objective.alpha, float)
    assert config.pool.excluded == ("ycb/011_banana",)
    with pytest.raises(ConfigError, match="unknown key"):
        unflatten_config({"box.colour": "red"}, PackingConfig)
    with pytest.raises(ConfigError, match="must be a number"):
        unflatten_config({"objective.alpha": "high"}, PackingConfig)
    with pytest.raises(ConfigError, match="not a section"):
        unflatten_config({"top_k": 5, "top_k.inner": 1}, PackingConfig)


class FakeNode:
    """Just enough of an rclpy node for service_callback: a logger that keeps its lines."""

    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []
        node = self

        class Logger:
            def warning(self, text):
                node.lines.append(("warning", text))

            def error(self, text):
                node.lines.append(("error", text))

        self.logger = Logger()

    def get_logger(self):
        return self.logger


class Answer:
    success = True
    message = ""


def test_the_shared_service_handler_answers_request_errors_and_logs_internal_ones():
    from packing_sim.node_runner import service_callback

    @service_callback("demo_service", (ValueError,))
    def serve(node, request, response):
        if request == "bad":
            raise ValueError("field x must be positive")
        if request == "bug":
            raise KeyError("oops")
        response.message = "done"
        return response

    node = FakeNode()
    assert serve(node, "good", Answer()).message == "done"
    bad = serve(node, "bad", Answer())
    assert not bad.success and bad.message == "demo_service: field x must be positive"
    bug = serve(node, "bug", Answer())
    assert not bug.success and bug.message == "demo_service: internal error (KeyError: 'oops')"
    assert [level for level, _ in node.lines] == ["warning", "error", "warning"]
    assert "Traceback" in node.lines[1][1]


def test_the_worker_reads_its_checkpoint_once_at_start(monkeypatch, tmp_path):
    from packing_planner.policies.methods import PLACEMENTS, CheckpointError, PolicyKind, UnknownMethodError
    from packing_planner.ros.worker_node import PlacementRequestError, PlacementWorker

    loads = []
    monkeypatch.setitem(PLACEMENTS, "fake", PolicyKind(
        lambda config, seed, model: ("fake", model, seed), lambda path: loads.append(path) or path.read_text()))
    checkpoint = tmp_path / "worker.ckpt"
    checkpoint.write_text("weights")
    worker = PlacementWorker(PackingConfig(), "fake", checkpoint=str(checkpoint))
    assert loads == [checkpoint]
    policies = [worker.policy("fake", 0, f"episode {n}") for n in range(3)]
    assert loads == [checkpoint] and policies[2] == ("fake", "weights", 0)
    assert worker.policy("hm", 0, "episode 0").name == "hm"
    with pytest.raises(CheckpointError, match="'hm' is a heuristic and takes no checkpoint"):
        PlacementWorker(PackingConfig(), "hm", checkpoint=str(checkpoint))
    plain = PlacementWorker(PackingConfig(), "hm", checkpoint="")
    with pytest.raises(PlacementRequestError, match="'fake' is learned"):
        plain.policy("fake", 0, "")
    with pytest.raises(UnknownMethodError, match="'hm-check' checks candidates in physics"):
        PlacementWorker(PackingConfig(), "hm-check")


def test_select_object_chooses_among_the_episodes_top_k(tiny_instances):
    from conftest import as_hard

    from packing_planner.policies.sequence import VolumeSequence
    from packing_planner.ros.manager_node import select_object

    empty = np.zeros(BOX_SHAPE, np.float32)
    for top_k, expected in ((1, 1), (2, 2), (3, 2)):  # bbox: bowl > brick > cube; volume: brick > bowl > cube
        config = PackingConfig().replace(top_k=top_k)
        chosen, score = select_object(VolumeSequence(), "volume", empty, tiny_instances, config)
        assert chosen.instance_id == expected and score == pytest.approx(chosen.volume)
    hard = [as_hard(o) for o in tiny_instances]
    for top_k_irregular, expected in ((0, 1), (2, 2)):  # widened to the top 2 while most objects are hard
        config = PackingConfig().replace(top_k=1, top_k_irregular=top_k_irregular)
        assert select_object(VolumeSequence(), "volume", empty, hard, config)[0].instance_id == expected


def test_catalog_entries_carry_the_shape_difficulty_that_widens_the_managers_k(tiny_instances):
    import dataclasses

    from conftest import as_hard

    from packing_msgs_py import MessageValidationError
    from packing_planner.policies.state import candidate_count
    from packing_planner.ros.remote import catalog_instance
    from packing_sim.object_model import ObjectInstance
    from packing_sim.sim_node import object_views_message

    hard = [as_hard(o) for o in tiny_instances]
    hard = [ObjectInstance(o.instance_id, dataclasses.replace(o.model, mesh_path=f"/m/{o.instance_id}.obj"), o.scale)
            for o in hard]
    entries = [object_views_message(o, 0.002, with_views=False) for o in hard]
    received = [catalog_instance(entry) for entry in entries]
    assert [o.model.difficulty for o in received] == ["hard"] * 3
    assert candidate_count(received, 1, 2) == 2  # as in process: K widens while most objects are hard
    assert without_views(entries[0]).difficulty == "hard"
    entries[0].difficulty = ""  # a catalog from elsewhere that does not say
    assert catalog_instance(entries[0]).model.difficulty == "unknown"
    entries[0].difficulty = "medium"
    with pytest.raises(MessageValidationError, match="object 0: difficulty must be 'easy', 'hard' or ''"):
        catalog_instance(entries[0])


# --- the running suite ------------------------------------------------------------------------------


def test_nodes_declare_the_config_fields_they_read_as_parameters_with_overrides(suite):
    def declared(node: str) -> set[str]:
        return set(suite.call(ListParameters, f"/{node}/list_parameters", ListParameters.Request()).result.names)

    manager, sim, worker = declared("manager_node"), declared("sim_node"), declared("worker_node")
    assert {"box.resolution", "call_timeout", "top_k", "limits.max_items"} <= manager
    assert not any(name.startswith(("pool.", "sim.")) for name in manager)  # sim_node loads objects and steps physics
    assert {"pool.sources", "sim.time_step", "box.resolution", "limits.max_mesh_file_mb"} <= sim
    assert not any(name.startswith(("heuristics.", "objective.")) or name == "call_timeout" for name in sim)
    assert {"heuristics.hm_resolution", "heightmap_cache_mb", "limits.max_scale"} <= worker
    assert not any(name.startswith(("pool.", "sim.", "cases.")) for name in worker)
    request = GetParameters.Request(names=["pool.sources", "box.resolution"])
    sources, resolution = suite.call(GetParameters, "/sim_node/get_parameters", request).values
    assert list(sources.string_array_value) == ["pybullet"]
    assert resolution.integer_value == PackingConfig().box.resolution
    (timeout,) = suite.call(GetParameters, "/manager_node/get_parameters",
                            GetParameters.Request(names=["call_timeout"])).values
    assert timeout.double_value == 30.0


@pytest.mark.parametrize(("method", "items", "seed"), [
    ("stable-hm", 0, 0), ("random", 7, 3), ("packit", 0, 1),
    ("bestfit-check+hm", 0, 2), ("bbox+hm-check", 0, 3),  # checked through sim_node's packing/try_placement
    ("bbox-pp", 0, 5), ("sp+pp", 0, 5),  # the learned worker on the objects' collision shapes
    ("sp-critic+pp", 0, 5),  # manager_node's critic judges the worker's placements
])
def test_plan_packing_gives_the_placements_of_the_in_process_plan(suite, method, items, seed):
    spec = CaseSpec(mesh_paths=tuple(suite.mesh_paths), items=items, seed=seed)
    echoed, plans = [], []
    placements_sub = suite.session.subscribe("/packing/planned_placements", echoed.append)
    plan_sub = suite.session.subscribe("/packing/plan", plans.append)
    request = spec_request(PlanPacking, spec)
    request.method = method
    response = suite.call(PlanPacking, "/plan_packing", request, timeout=300.0)
    assert response.success, response.message

    case, _ = build_case(IN_PROCESS_CONFIG, spec)
    expected = plan_case(IN_PROCESS_CONFIG, case, method, seed, "meshes")
    expected.simulator.close()
    planned = expected.plan.placements
    assert len(planned) >= 4
    assert [m.object_id for m in response.placements] == [p.object_id for p in planned]
    for made, msg in zip(planned, response.placements):
        assert pose_values(msg.pose) == pytest.approx((*made.position, *made.quaternion), abs=1e-9)
        assert pose_values(msg.settled_pose) == pytest.approx(
            (*made.settled_position, *made.settled_quaternion), abs=1e-9)
        assert (msg.orientation_index, msg.stable, msg.inside_box) == (
            made.orientation_index, made.stable, made.inside_box)
    assert list(response.unpacked) == expected.plan.unpacked
    assert response.metrics.packed == expected.plan.metrics.packed

    wait_until(lambda: len(echoed) == len(planned) and plans and len(plans[-1].placements) == len(planned))
    assert [m.object_id for m in echoed] == [p.object_id for p in planned]
    assert plans[-1].header.frame_id == "box"
    suite.session.node.destroy_subscription(placements_sub)
    suite.session.node.destroy_subscription(plan_sub)


def test_markers_show_the_box_and_each_packed_object_as_its_mesh(suite):
    request = spec_request(PlanPacking, CaseSpec(mesh_paths=tuple(suite.mesh_paths[:2])))
    request.method = "bbox-hm"
    response = suite.call(PlanPacking, "/plan_packing", request)
    assert response.success, response.message
    markers = []
    subscription = suite.session.subscribe("/packing/markers", markers.append)
    wait_until(lambda: markers)
    by_namespace = {}
    for marker in markers[-1].markers:
        by_namespace.setdefault(marker.ns, []).append(marker)
    (edges,) = by_namespace["box"]
    assert len(edges.points) == 24  # 12 edges of the box
    meshes = by_namespace["objects"]
    assert sorted(m.id for m in meshes) == sorted(p.object_id for p in response.placements if p.inside_box)
    assert all(m.mesh_resource.startswith("file://") and Path(m.mesh_resource[7:]).is_file() for m in meshes)
    assert all(m.header.frame_id == "box" for m in markers[-1].markers)
    suite.session.node.destroy_subscription(subscription)


def test_reset_scene_publishes_the_catalog_with_views_and_the_empty_box(suite):
    response = suite.reset(suite.mesh_paths[:3])
    objects = response.catalog.objects
    assert [o.object_id for o in objects] == [0, 1, 2]
    assert all(len(o.views) == 6 and o.views[0].encoding == "32FC1" for o in objects)
    assert all(o.difficulty in ("easy", "hard") for o in objects)  # the pool's shape rule, which K reads
    brick = objects[0]
    assert sorted((brick.size.x, brick.size.y, brick.size.z)) == pytest.approx([0.05, 0.08, 0.12], abs=1e-6)
    assert brick.views[0].height <= 62  # canvas just big enough for a 12 cm object at 2 mm pixels
    out = io.StringIO()
    with env_domain(suite.domain):
        assert echo_topic("/packing/box_heightmap", count=1, timeout=20.0, out=out) == 0
    image = yaml.safe_load(out.getvalue().split("---")[0])
    assert (image["height"], image["width"], image["encoding"], image["max"]) == (*BOX_SHAPE, "32FC1", 0.0)


@pytest.mark.parametrize("problem", sorted(MALFORMED_HEIGHTMAPS))
def test_worker_rejects_a_malformed_heightmap_and_answers_the_next_request(suite, problem):
    make_image, message = MALFORMED_HEIGHTMAPS[problem]
    entry = without_views(suite.reset(suite.mesh_paths[:1]).catalog.objects[0])
    bad = suite.call(PlanPlacement, "/packing/plan_placement", PlanPlacement.Request(box_heightmap=make_image(),
                                                                                     object=entry))
    assert not bad.success and message in bad.message
    good = suite.call(PlanPlacement, "/packing/plan_placement", PlanPlacement.Request(box_heightmap=box_image(),
                                                                                      object=entry))
    assert good.success and good.found, good.message
    assert 0.0 <= good.placement.pose.position.z <= 0.12  # the canonical origin of an object on the floor


def test_worker_reports_the_planned_top_so_a_placement_over_the_lid_is_seen(suite):
    entry = without_views(suite.reset(suite.mesh_paths[:1]).catalog.objects[0])
    nearly_full = box_image(np.full(BOX_SHAPE, 0.29, np.float32))
    hm = suite.call(PlanPlacement, "/packing/plan_placement", PlanPlacement.Request(
        box_heightmap=box_image(), object=entry, placement_policy="hm"))
    assert hm.success and hm.found and 0.0 < hm.top_height <= 0.12
    random = suite.call(PlanPlacement, "/packing/plan_placement", PlanPlacement.Request(
        box_heightmap=nearly_full, object=entry, placement_policy="random", seed=5))
    assert random.success and random.found and random.top_height > 0.30
    legal = suite.call(PlanPlacement, "/packing/plan_placement", PlanPlacement.Request(
        box_heightmap=nearly_full, object=entry, placement_policy="random-legal", seed=5))
    assert legal.success and not legal.found


def test_worker_rejects_unknown_policies_and_unreadable_meshes(suite):
    entry = without_views(suite.reset(suite.mesh_paths[:1]).catalog.objects[0])
    response = suite.call(PlanPlacement, "/packing/plan_placement", PlanPlacement.Request(
        box_heightmap=box_image(), object=entry, placement_policy="teleport"))
    assert not response.success and "unknown placement policy 'teleport'" in response.message
    entry.mesh_path = "/nonexistent/mesh.obj"
    response = suite.call(PlanPlacement, "/packing/plan_placement", PlanPlacement.Request(
        box_heightmap=box_image(), object=entry))
    assert not response.success and "/nonexistent/mesh.obj" in response.message


def test_worker_tries_a_physics_teachers_candidates_in_the_named_scene_only(suite):
    scene = suite.reset(suite.mesh_paths[:1])
    entry = without_views(scene.catalog.objects[0])
    request = PlanPlacement.Request(box_heightmap=box_image(), object=entry, placement_policy="hm-check")
    without_scene = suite.call(PlanPlacement, "/packing/plan_placement", request)
    assert not without_scene.success and "name sim_node's scene in scene_id" in without_scene.message
    request.scene_id = scene.scene_id
    checked = suite.call(PlanPlacement, "/packing/plan_placement", request)
    assert checked.success and checked.found, checked.message
    applied = suite.call(ApplyPlacement, "/packing/apply_placement", ApplyPlacement.Request(
        placement=checked.placement, scene_id=scene.scene_id))
    assert applied.success and applied.result.stable, applied.message  # the worker's trial left the object out


@pytest.mark.parametrize("problem", sorted(MALFORMED_HEIGHTMAPS))
def test_select_object_rejects_a_malformed_heightmap_and_answers_the_next_request(suite, problem):
    make_image, message = MALFORMED_HEIGHTMAPS[problem]
    candidates = suite.reset(suite.mesh_paths).catalog.objects
    bad = suite.call(SelectObject, "/packing/select_object", SelectObject.Request(box_heightmap=make_image(),
                                                                                   candidates=candidates))
    assert not bad.success and message in bad.message
    good = suite.call(SelectObject, "/packing/select_object", SelectObject.Request(box_heightmap=box_image(),
                                                                                    candidates=candidates))
    assert good.success, good.message
    volumes = [c.size.x * c.size.y * c.size.z for c in candidates]
    assert good.object_id == int(np.argmax(volumes))  # sequence_policy bbox: largest bounding box first
    assert good.score == pytest.approx(max(volumes))


def test_select_object_checks_the_views_it_is_sent_and_answers_the_next_request(suite):
    from packing_msgs_py import msg_to_object_views

    candidates = suite.reset(suite.mesh_paths).catalog.objects
    first = candidates[0]
    views = msg_to_object_views(first)["views"]
    first.views = [heightmap_to_image(view[:-2, :-2], "object") for view in views]  # another pixel size
    bad = suite.call(SelectObject, "/packing/select_object", SelectObject.Request(box_heightmap=box_image(),
                                                                                   candidates=candidates))
    assert not bad.success and f"object {first.object_id}: its views are" in bad.message, bad.message
    first.views = []  # left empty: computed from the mesh where a policy needs them
    good = suite.call(SelectObject, "/packing/select_object", SelectObject.Request(box_heightmap=box_image(),
                                                                                    candidates=candidates))
    assert good.success, good.message


PLAN_PROBLEMS = {
    "unknown object name": (dict(object_names=["ycb/999_teapot"]), "ycb/999_teapot"),
    "empty set": (dict(object_set="easy", items=3), "'easy' object set is empty"),
    "negative items": (dict(object_set="hard", items=-2), "items must be 0 or more"),
    "unknown method": (dict(object_set="hard", items=2, method="teleport"), "unknown method 'teleport'"),
    "unknown set": (dict(object_set="medium"), "unknown object set 'medium'"),
    "names and paths": (dict(object_names=["ycb/003_cracker_box"], mesh_paths=["/tmp/x.stl"]), "one way only"),
    "negative time budget": (dict(object_set="hard", time_budget=-1.0), "time_budget"),
    "no usable mesh": (dict(mesh_paths=["/nonexistent/a.stl"]), "/nonexistent/a.stl"),
}


@pytest.mark.parametrize("problem", sorted(PLAN_PROBLEMS))
def test_plan_packing_rejects_a_bad_request_and_plans_the_next_one(suite, problem):
    fields, message = PLAN_PROBLEMS[problem]
    bad = suite.call(PlanPacking, "/plan_packing", PlanPacking.Request(**fields))
    assert not bad.success and message in bad.message, bad.message
    good = tiny_plan(suite)
    assert good.success and len(good.placements) == 2, good.message


def test_apply_placement_rejects_unknown_repeated_ids_and_bad_poses(suite):
    suite.reset(suite.mesh_paths[:2])
    cases = [
        (placement(99, (0.2, 0.2, 0.0)), "object id 99 is not in the current scene"),
        (placement(0, (0.2, 0.2, 0.0), quaternion=(0.0, 0.0, 0.0, 0.0)), "quaternion"),
        (placement(0, (0.2, math.nan, 0.0)), "position must be finite"),
    ]
    for request_placement, message in cases:
        response = suite.call(ApplyPlacement, "/packing/apply_placement",
                              ApplyPlacement.Request(placement=request_placement))
        assert not response.success and message in response.message, response.message
    first = suite.call(ApplyPlacement, "/packing/apply_placement",
                       ApplyPlacement.Request(placement=placement(0, (0.2, 0.2, 0.0))))
    assert first.success and first.result.inside_box, first.message
    assert float(np.frombuffer(bytes(first.box_heightmap.data), np.float32).max()) > 0.02
    again = suite.call(ApplyPlacement, "/packing/apply_placement",
                       ApplyPlacement.Request(placement=placement(0, (0.1, 0.1, 0.0))))
    assert not again.success and "placed already" in again.message


def test_try_placement_answers_what_apply_placement_will_and_leaves_the_scene_as_it_was(suite):
    suite.reset(suite.mesh_paths[:2])
    request = ApplyPlacement.Request(placement=placement(0, (0.2, 0.2, 0.0)))
    tried = [suite.call(ApplyPlacement, "/packing/try_placement", request) for _ in range(2)]
    assert all(answer.success and "tried; the scene is unchanged" in answer.message for answer in tried)
    assert pose_values(tried[0].result.settled_pose) == pytest.approx(pose_values(tried[1].result.settled_pose))
    applied = suite.call(ApplyPlacement, "/packing/apply_placement", request)
    assert applied.success, applied.message
    assert pose_values(applied.result.settled_pose) == pytest.approx(pose_values(tried[0].result.settled_pose),
                                                                     abs=1e-9)
    again = suite.call(ApplyPlacement, "/packing/try_placement", request)
    assert not again.success and "placed already" in again.message
    unknown = suite.call(ApplyPlacement, "/packing/try_placement",
                         ApplyPlacement.Request(placement=placement(99, (0.2, 0.2, 0.0))))
    assert not unknown.success and "object id 99 is not in the current scene" in unknown.message


def test_packing_call_prints_the_response_as_yaml(suite):
    out = io.StringIO()
    with env_domain(suite.domain):
        code = call_service("plan_packing", CaseSpec(mesh_paths=tuple(suite.mesh_paths[:2])), "bbox-hm", 0.0,
                            120.0, out)
    response = yaml.safe_load(out.getvalue())
    assert code == 0 and response["success"] is True
    assert len(response["placements"]) == 2 and response["metrics"]["packed"] == 2
    with pytest.raises(RosCliError, match="unknown topic"):
        echo_topic("/packing/nothing", count=1, timeout=1.0)


def test_fifty_alternating_malformed_and_valid_calls_are_answered_without_a_restart(suite):
    pids = suite.bringup.pids()
    catalog = suite.reset(suite.mesh_paths).catalog.objects
    entries = [without_views(entry) for entry in catalog]
    malformed = [
        (PlanPlacement, "/packing/plan_placement", lambda: PlanPlacement.Request(
            box_heightmap=box_image(encoding="bgr8"), object=entries[0])),
        (SelectObject, "/packing/select_object", lambda: SelectObject.Request(
            box_heightmap=nan_heightmap(), candidates=catalog)),
        (PlanPacking, "/plan_packing", lambda: PlanPacking.Request(object_names=["nothing/such"])),
        (ApplyPlacement, "/packing/apply_placement",
         lambda: ApplyPlacement.Request(placement=placement(77, (0.0, 0.0, 0.0)))),
        (PlanPlacement, "/packing/plan_placement", lambda: PlanPlacement.Request(
            box_heightmap=heightmap_to_image(np.zeros((50, 60), np.float32)), object=entries[1])),
    ]
    answered_valid = 0
    for step in range(50):
        if step % 2 == 0:
            service_type, name, make = malformed[(step // 2) % len(malformed)]
            response = suite.call(service_type, name, make())
            assert not response.success and response.message, (name, step)
        elif step % 10 == 9:
            response = tiny_plan(suite)
            assert response.success, response.message
            answered_valid += 1
        else:
            heightmap = np.zeros(BOX_SHAPE, np.float32)
            heightmap[: 4 * step, :] = 0.002 * step  # a ledge of growing height and width
            response = suite.call(PlanPlacement, "/packing/plan_placement", PlanPlacement.Request(
                box_heightmap=heightmap_to_image(heightmap), object=entries[step % len(entries)]))
            assert response.success and response.found, response.message
            answered_valid += 1
    assert answered_valid == 25
    assert suite.bringup.pids() == pids and suite.bringup.exited() is None


if __name__ == "__main__":
    sys.exit(pytest.main([__file__, "-q"]))


def test_the_worker_nodes_object_heightmaps_are_of_the_geometry_its_policy_plans_with(slab_with_taller_collision):
    from packing_planner.ros.worker_node import PlacementWorker
    from packing_sim.object_model import ObjectInstance

    instance = ObjectInstance(0, slab_with_taller_collision, 1.0)
    worker = PlacementWorker(PackingConfig(), "hm")
    com = np.asarray(instance.center_of_mass)
    visual = worker.heightmaps(instance, com)
    collision = worker.heightmaps(instance, com, "collision")
    assert visual[0].height == pytest.approx(0.02, abs=0.003) and collision[0].height == pytest.approx(0.04, abs=0.003)
    assert worker.heightmaps(instance, com, "collision") is collision  # cached per geometry


def test_the_worker_node_decomposes_a_request_mesh_it_has_no_collision_shape_for(tmp_path):
    import dataclasses

    from packing_planner.ros.worker_node import PlacementRequestError, PlacementWorker
    from packing_sim.object_model import ObjectInstance

    from conftest import box_models

    model = dataclasses.replace(box_models(tmp_path, PackingConfig(), ((0.1, 0.06, 0.03),))[0], collision_path="")
    instance = ObjectInstance(0, model, 1.0)
    worker = PlacementWorker(PackingConfig(), "hm")
    maps = worker.heightmaps(instance, np.asarray(instance.center_of_mass), "collision")
    assert maps[0].height == pytest.approx(0.03, abs=0.004)  # a box's convex decomposition is the box
    broken = tmp_path / "broken.obj"
    broken.write_text("not a mesh")
    with pytest.raises(PlacementRequestError, match="cannot load the collision shape"):
        worker.heightmaps(ObjectInstance(1, dataclasses.replace(model, mesh_path=str(broken), source_path=str(broken)),
                                         1.0), np.zeros(3), "collision")


def test_a_catalog_entry_is_decomposed_as_the_pool_decomposed_its_object(tmp_path):
    import dataclasses

    from packing_sim.convex_decomposition import collision_file
    from packing_sim.object_sets import cache_dir

    from conftest import box_models

    config = PackingConfig()
    model = box_models(tmp_path, config, ((0.1, 0.06, 0.03),))[0]  # convex: the pool takes its hull
    entry = dataclasses.replace(model, convexity=math.nan)  # what catalog_instance knows of it
    assert collision_file(entry, None, config.pool, cache_dir()) == collision_file(model, None, config.pool, cache_dir())


def test_the_worker_says_which_object_shape_it_planned_on(slab_with_taller_collision):
    from packing_planner.ros.worker_node import PlacementWorker
    from packing_sim.object_model import ObjectInstance

    instance = ObjectInstance(0, slab_with_taller_collision, 1.0)
    com, box = np.asarray(instance.center_of_mass), np.zeros(BOX_SHAPE, np.float32)
    assert PlacementWorker(PackingConfig(), "pp").decide(box, instance, com, "", 0, "").object_geometry == "collision"
    assert PlacementWorker(PackingConfig(), "hm").decide(box, instance, com, "", 0, "").object_geometry == "visual"
