"""Whole episodes: heuristics x simulator on small cases, what counts as packed, the box scan, the observer,
errors, the plan CLI and bad input."""
import dataclasses
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation
from trimesh.ray.ray_triangle import RayMeshIntersector

from conftest import AnalyticSimulator, RecordingPolicy, shape_case
from packing_planner.geometry.box_heightmap import place_on_heightmap
from packing_planner.evaluation.cases import load_set, physics_ready
from packing_planner.cli import main
from packing_planner.evaluation.episode import (
    EpisodeInterrupted, PlacementDecision, PolicyPlacer, StepAction, case_heightmaps, run_episode,
)
from packing_planner.evaluation.metrics import pyramidality
from packing_planner.evaluation.rewards import StepReward, state_objective
from packing_planner.policies.base import SequencePolicyError
from packing_planner.policies.methods import make_method
from packing_planner.evaluation.planning import plan_case
from packing_msgs_py.plan import PackingPlan
from packing_sim.case_spec import CaseSpec, build_case
from packing_sim.config import BoxSpec
from packing_planner.settings import HeuristicConfig, PackingConfig
from packing_sim.object_model import MeshError, ObjectInstance
from packing_sim.object_sets import draw_case
from packing_sim.simulator import PackingSimulator, SimulationError

CONFIG = PackingConfig()
BOX = CONFIG.box
# Real pool meshes, concave and irregular ones included (cheap to prepare: a few seconds each).
REAL_OBJECTS = (
    "ycb/003_cracker_box", "ycb/024_bowl", "ycb/025_mug", "ycb/011_banana", "ycb/006_mustard_bottle",
    "pybullet/random_urdfs/008",
)


def write_objects(folder: Path) -> Path:
    """Five usable meshes (boxes, a cylinder, an L) in a user folder."""
    folder.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=(0.12, 0.08, 0.06)).export(folder / "brick.stl")
    trimesh.creation.box(extents=(0.20, 0.10, 0.04)).export(folder / "tray.obj")
    trimesh.creation.box(extents=(0.07, 0.07, 0.07)).export(folder / "cube.ply")
    trimesh.creation.cylinder(radius=0.04, height=0.10, sections=24).export(folder / "can.stl")
    leg = trimesh.creation.box(extents=(0.03, 0.09, 0.08))
    leg.apply_translation((0.045, 0, 0.04))
    foot = trimesh.creation.box(extents=(0.12, 0.09, 0.02))
    foot.apply_translation((0, 0, 0.01))
    (folder / "nested").mkdir(exist_ok=True)
    trimesh.util.concatenate([leg, foot]).export(folder / "nested" / "ell.stl")
    return folder


@pytest.fixture(scope="module")
def objects_dir(tmp_path_factory):
    return write_objects(tmp_path_factory.mktemp("objects"))


@pytest.fixture(scope="module")
def small_case(objects_dir):
    _pool, models = load_set(CONFIG, "all", objects_dir, progress=False)
    assert len(models) == 5
    return physics_ready(draw_case(models, 12, seed=3, cases=CONFIG.cases), CONFIG, progress=False)


@pytest.mark.parametrize("method", ["random", "bbox-hm", "packit", "stable-hm"])
def test_every_method_packs_a_small_case_legally(small_case, method):
    result = plan_case(CONFIG, small_case, method, seed=3, set_name="all")
    try:
        plan = result.plan
        assert plan.metrics.packed == sum(p.inside_box for p in plan.placements) == 12 - len(plan.unpacked)
        assert plan.metrics.packed >= 10  # 12 small objects fit easily
        for placement in plan.placements:
            x, y, z = placement.position
            assert 0 <= x <= BOX.length and 0 <= y <= BOX.width and 0 <= z <= BOX.height
            assert placement.planning_time_s > 0
        assert 0 < plan.metrics.compactness <= 1 and 0 < plan.metrics.pyramidality <= 1
        packed_volume = sum(o.volume for o in small_case if o.instance_id not in plan.unpacked)
        expected_c = packed_volume / (BOX.length * BOX.width * result.box_heightmap.max())
        assert plan.metrics.compactness == pytest.approx(expected_c, rel=1e-6)
    finally:
        result.simulator.close()


def test_plans_are_reproducible(small_case):
    first, second = (plan_case(CONFIG, small_case, "stable-hm", seed=3, set_name="all") for _ in range(2))
    for result in (first, second):
        result.simulator.close()
    assert [p.position for p in first.plan.placements] == [p.position for p in second.plan.placements]
    assert [p.settled_position for p in first.plan.placements] == [p.settled_position for p in second.plan.placements]


def test_scanned_and_analytic_heightmaps_agree_after_a_placement(small_case):
    """After one HM placement of each object in an empty box, the scan matches the analytic update.

    Tolerance: inside the analytic footprint eroded by one pixel, 99 % of the pixels agree
    within 3 mm; over the union of both footprints (edges included, where a settling shift
    under a pixel or partial edge pixels differ) at least 90 %.
    """
    heightmaps, _ = case_heightmaps(small_case[:5], CONFIG)
    _sequence, policy = make_method("bbox-hm", CONFIG)
    with PackingSimulator(BOX, CONFIG.sim) as simulator:
        for instance in small_case[:5]:
            simulator.reset()
            empty = simulator.scan_heightmap()
            choice = policy.choose(empty, heightmaps[instance.instance_id])
            placer = PolicyPlacer(policy, heightmaps, BOX.pixel_size)
            decision = placer.decide(empty, instance)
            outcome = simulator.place(instance, decision.position, decision.quaternion)
            assert outcome.stable
            analytic = place_on_heightmap(empty, choice.heightmaps, choice.row, choice.col, choice.z)
            scanned = simulator.scan_heightmap()
            close = np.abs(analytic - scanned) <= 0.003
            interior = cv2.erode((analytic > 0).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
            union = (analytic > 0) | (scanned > 0)
            assert close[interior].mean() >= 0.99, f"{instance.model.name}: {close[interior].mean():.3f} inside"
            assert close[union].mean() >= 0.90, f"{instance.model.name}: {close[union].mean():.3f} with edges"


class _CaseOrder:
    """Sequence policy: the case's own order."""

    name = "case-order"

    def rank(self, state):
        return list(state.remaining)


class _ScriptedPlacer:
    """Puts each object at a fixed upright pose and claims its top 1 cm under the lid."""

    def __init__(self, positions):
        self.positions = positions

    def decide(self, box_heightmap, instance):
        position = np.array(self.positions[instance.instance_id], dtype=float)
        return PlacementDecision(position, (0.0, 0.0, 0.0, 1.0), 0, 0.0, BOX.height - 0.01)


def _standing_cuboid(extents) -> trimesh.Trimesh:
    """Cuboid in a canonical frame: bottom face on z = 0, centred at x = y = 0."""
    half_x, half_y, height = extents[0] / 2, extents[1] / 2, extents[2]
    return trimesh.creation.box(bounds=[(-half_x, -half_y, 0.0), (half_x, half_y, height)])


def test_an_object_sticking_out_of_the_box_is_neither_packed_nor_in_c(make_model):
    cube = make_model("cube", _standing_cuboid((0.08, 0.08, 0.08)))
    tall = make_model("tall", _standing_cuboid((0.06, 0.06, BOX.height + 0.04)))  # 4 cm over the lid
    case = [ObjectInstance(0, cube, 1.0), ObjectInstance(1, tall, 1.0), ObjectInstance(2, cube, 1.2)]
    placer = _ScriptedPlacer({0: (0.10, 0.10, 0.0), 1: (0.30, 0.10, 0.0), 2: (0.10, 0.30, 0.0)})
    plan = PackingPlan("scripted", "test", 0, len(case))
    with PackingSimulator(BOX, CONFIG.sim) as simulator:
        plan, box_heightmap = run_episode(case, _CaseOrder(), placer, simulator, CONFIG, plan)

    assert [p.inside_box for p in plan.placements] == [True, False, True]
    assert [p.stable for p in plan.placements] == [True, False, True]
    assert plan.metrics.packed == 2 and plan.unpacked == [1]
    assert plan.metrics.stability == pytest.approx(2 / 3)
    assert box_heightmap.max() == pytest.approx(BOX.height)  # the tall object stays in the box, seen
    packed_volume = case[0].volume + case[2].volume
    assert plan.metrics.compactness == pytest.approx(packed_volume / (BOX.length * BOX.width * BOX.height))
    assert plan.metrics.pyramidality == pytest.approx(pyramidality(packed_volume, box_heightmap, BOX))


@pytest.fixture(scope="module")
def real_case():
    instances, errors = build_case(CONFIG, CaseSpec(object_names=REAL_OBJECTS, items=10, seed=1))
    assert errors == []
    return instances


def _settled_mesh(placement) -> trimesh.Trimesh:
    """The placement's visual mesh at its scale and settled pose, box frame."""
    mesh = trimesh.load(placement.mesh_path, force="mesh", process=False)
    rotation = Rotation.from_quat(placement.settled_quaternion).as_matrix()  # x, y, z, w
    vertices = placement.scale * np.asarray(mesh.vertices) @ rotation.T + np.asarray(placement.settled_position)
    return trimesh.Trimesh(vertices, mesh.faces, process=False)


def _ray_triangle_heightmap(meshes) -> np.ndarray:
    """Highest hit of a vertical ray through each pixel centre, by trimesh's pure-numpy intersector (no embree)."""
    rows, cols = BOX.shape
    x, y = np.meshgrid((np.arange(rows) + 0.5) * BOX.pixel_size, (np.arange(cols) + 0.5) * BOX.pixel_size,
                       indexing="ij")
    origins = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, BOX.height + 1.0)])
    directions = np.tile([0.0, 0.0, -1.0], (x.size, 1))
    locations, ray_index, _ = RayMeshIntersector(trimesh.util.concatenate(meshes)).intersects_location(
        origins, directions, multiple_hits=True
    )
    heights = np.zeros(x.size)
    np.maximum.at(heights, ray_index, locations[:, 2])
    return np.clip(heights.reshape(rows, cols), 0.0, BOX.height)


def test_box_scan_agrees_with_a_pixel_centre_ray_cast_of_the_settled_meshes(real_case):
    """Within 1 mm on 99.5 % of all pixels and 99 % of the outline pixels, sum within 0.2 %.

    The reference is independent of the scan: trimesh's ray-triangle intersector on the meshes
    rebuilt from the plan's mesh_path, scale and settled pose. On this scene the TinyRenderer
    scan it replaced had 98.8 % and 96.8 % of the pixels within 1 mm and a sum 1.4 % low.
    """
    result = plan_case(CONFIG, real_case, "bbox-hm", seed=1, set_name="real")
    result.simulator.close()
    placements = result.plan.placements
    assert len(placements) == len(real_case) and all(p.inside_box for p in placements)
    meshes = [_settled_mesh(p) for p in placements]
    assert sum(mesh.bounds[0][2] > 0.01 for mesh in meshes) >= 2  # some rest on others
    reference = _ray_triangle_heightmap(meshes)
    scanned = result.box_heightmap

    close = np.abs(scanned - reference) <= 0.001
    kernel = np.ones((3, 3), np.uint8)
    reference32 = reference.astype(np.float32)
    # outlines: pixels next to a step of more than 5 mm (object borders, steep sides)
    outline = cv2.dilate(reference32, kernel) - cv2.erode(reference32, kernel) > 0.005
    assert outline.sum() > 1000
    assert close.mean() >= 0.995, f"{close.mean():.4f} of the pixels within 1 mm"
    assert close[outline].mean() >= 0.99, f"{close[outline].mean():.4f} of the outline pixels within 1 mm"
    assert scanned.sum() == pytest.approx(reference.sum(), rel=0.002)


def test_a_failing_placement_does_not_lose_the_rest_of_the_plan(small_case):
    class FlakySimulator(PackingSimulator):
        def place(self, instance, position, quaternion):
            if instance.instance_id == small_case[0].instance_id:
                raise SimulationError("gripper fault")
            return super().place(instance, position, quaternion)

    sequence, policy = make_method("bbox-hm", CONFIG)
    heightmaps, _ = case_heightmaps(small_case, CONFIG)
    plan = PackingPlan("bbox-hm", "all", 3, len(small_case))
    with FlakySimulator(BOX, CONFIG.sim) as simulator:
        simulator.reset()
        run_episode(small_case, sequence, PolicyPlacer(policy, heightmaps, BOX.pixel_size), simulator, CONFIG, plan)
    failed = [s for s in plan.skipped if s["object_id"] == small_case[0].instance_id]
    assert failed and "gripper fault" in failed[0]["reason"]
    assert plan.metrics.packed >= 9


@pytest.mark.parametrize("failed", [True, False])
def test_an_interrupted_episode_keeps_its_placements_and_skips_the_rest_with_the_reason(small_case, failed):
    sequence, policy = make_method("bbox-hm", CONFIG)
    heightmaps, _ = case_heightmaps(small_case, CONFIG)
    legal = PolicyPlacer(policy, heightmaps, BOX.pixel_size)
    decided = []

    class DyingPlacer:
        def decide(self, box_heightmap, instance):
            if len(decided) == 3:
                raise EpisodeInterrupted("worker_node did not answer", failed=failed)
            decided.append(instance.instance_id)
            return legal.decide(box_heightmap, instance)

    plan = PackingPlan("bbox-hm", "all", 3, len(small_case))
    with PackingSimulator(BOX, CONFIG.sim) as simulator:
        simulator.reset()
        run_episode(small_case, sequence, DyingPlacer(), simulator, CONFIG, plan)
    assert [p.object_id for p in plan.placements] == decided
    assert plan.interrupted == ("worker_node did not answer" if failed else "")
    skipped = {s["object_id"]: s["reason"] for s in plan.skipped}
    assert set(skipped) == {i.instance_id for i in small_case} - set(decided)
    assert set(skipped.values()) == {"worker_node did not answer"}
    assert plan.metrics.packed == sum(p.inside_box for p in plan.placements)


def test_a_placement_over_the_lid_leaves_that_object_out_and_goes_on(small_case):
    sequence, policy = make_method("bbox-hm", CONFIG)
    heightmaps, _ = case_heightmaps(small_case, CONFIG)
    legal = PolicyPlacer(policy, heightmaps, BOX.pixel_size)
    sticking_out = small_case[2].instance_id

    class LidBlindPlacer:
        def decide(self, box_heightmap, instance):
            decision = legal.decide(box_heightmap, instance)
            if instance.instance_id == sticking_out:
                return dataclasses.replace(decision, top_height=BOX.height + 0.01)
            return decision

    plan = PackingPlan("bbox-hm", "all", 3, len(small_case))
    with PackingSimulator(BOX, CONFIG.sim) as simulator:
        simulator.reset()
        run_episode(small_case, sequence, LidBlindPlacer(), simulator, CONFIG, plan)
    assert {"object_id": sticking_out, "name": "user/can", "reason": "placement over the lid"} in plan.skipped
    assert sticking_out in plan.unpacked
    assert sticking_out not in [p.object_id for p in plan.placements]
    assert plan.metrics.packed >= 9


def test_an_object_larger_than_the_free_space_is_skipped_not_fatal(objects_dir):
    _pool, models = load_set(CONFIG, "all", objects_dir, progress=False)
    tall = [ObjectInstance(i, models[0], 2.4) for i in range(8)]  # 2.4 x the brick: 29 x 19 x 14 cm
    result = plan_case(CONFIG, physics_ready(tall, CONFIG, progress=False), "bbox-hm", 0, "all")
    result.simulator.close()
    assert 1 <= result.plan.metrics.packed < 8
    assert all(s["reason"] == "no legal placement" for s in result.plan.skipped)


def test_plan_cli_writes_json_and_png_and_reports_bad_meshes(tmp_path, objects_dir, capsys):
    folder = tmp_path / "objects"
    for path in objects_dir.rglob("*.*"):
        target = folder / path.relative_to(objects_dir)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(path.read_bytes())
    (folder / "empty.stl").write_bytes(b"")
    (folder / "garbage.obj").write_text("this is not a mesh\n")
    trimesh.creation.box(extents=(0.5, 0.5, 0.5)).export(folder / "huge.stl")
    code = main([
        "plan", "--objects", str(folder), "--set", "all", "--items", "6", "--seed", "1", "--method", "bbox-hm",
        "--json", str(tmp_path / "plan.json"), "--png", str(tmp_path / "plan.png"), "--workers", "1",
    ])
    out = capsys.readouterr()
    assert code == 0, out.err
    plan = json.loads((tmp_path / "plan.json").read_text())
    assert len(plan["placements"]) == plan["metrics"]["packed"] == 6
    first = plan["placements"][0]
    assert set(first) >= {"object_id", "mesh_path", "scale", "position", "quaternion", "stable"}
    assert abs(np.linalg.norm(first["quaternion"]) - 1) < 1e-9
    assert (tmp_path / "plan.png").stat().st_size > 10_000
    for name in ("empty.stl", "garbage.obj", "huge.stl"):
        assert name in out.err


def test_cli_errors_are_clear(tmp_path, capsys):
    (tmp_path / "none").mkdir()
    assert main(["plan", "--objects", str(tmp_path / "none"), "--set", "all"]) == 2
    assert str(tmp_path / "none") in capsys.readouterr().err
    assert main(["plan", "--method", "teleport"]) == 2
    assert "unknown method 'teleport'" in capsys.readouterr().err
    assert main(["plan", "--method", "bbox-hm", "--worker-checkpoint", str(tmp_path / "w.ckpt")]) == 2
    assert "placement policy 'hm' is a heuristic and takes no checkpoint" in capsys.readouterr().err


@pytest.mark.parametrize("resolution", [100, 400])
def test_other_box_resolutions(small_case, resolution):
    config = CONFIG.replace(box=BoxSpec(resolution=resolution))
    result = plan_case(config, small_case[:6], "stable-hm", seed=3, set_name="all")
    result.simulator.close()
    assert result.box_heightmap.shape == (resolution, resolution)
    assert result.plan.metrics.packed == 6
    # the scan samples pixel centres: at 4 mm pixels round objects can read up to ~2 % under their volume
    assert 0 < result.plan.metrics.pyramidality <= 1.02


# --- the policy seam: plans, observer, top-K views, errors (analytic simulator, no physics) ---------

SEAM_CONFIG = CONFIG.replace(heuristics=HeuristicConfig(stable_min_tilt=0.5))  # Stable HM walks further
NO_PLACE, OVER_LID = "no legal placement", "placement over the lid"
# (object_id, orientation_index, x, y, z, score) of each placement, skipped (object_id, reason) and J,
# computed on the code before the policy seam (commit 870d4d8) with seed 5 on shape_case(14).
EXPECTED_PLANS = {
    "random": (
        [
            (9, 4, 0.19, 0.206, 0.12, 0.0), (13, 4, 0.276, 0.158, 0.044, 0.0), (7, 23, 0.137, 0.233, 0.0495, 0.0),
            (5, 5, 0.142, 0.216, 0.131, 0.0), (6, 16, 0.186, 0.118, 0.045, 0.0), (11, 5, 0.062, 0.334, 0.064, 0.0),
            (2, 0, 0.3175, 0.3175, 0.0, 0.0), (8, 0, 0.338, 0.358, 0.063, 0.0), (0, 5, 0.306, 0.262, 0.123, 0.0),
            (3, 16, 0.128, 0.052, 0.162, 0.0),
        ],
        [(1, OVER_LID), (12, NO_PLACE), (10, OVER_LID), (4, NO_PLACE)],
        0.461125569,
    ),
    "bbox-hm": (
        [
            (9, 4, 0.0, 0.06, 0.12, -86.403289), (7, 0, 0.125, 0.0495, 0.0, -123.941029),
            (1, 16, 0.11, 0.164, 0.055, -190.712156), (3, 0, 0.096, 0.236, 0.0, -252.920224),
            (6, 5, 0.045, 0.164, 0.096, -277.070581), (13, 0, 0.248, 0.044, 0.0, -320.190561),
            (0, 5, 0.04, 0.184, 0.126, -356.19091), (8, 0, 0.346, 0.036, 0.0, -382.434874),
            (10, 0, 0.127, 0.199, 0.036, -405.114861), (5, 0, 0.032, 0.276, 0.036, -421.754751),
            (11, 16, 0.064, 0.144, 0.158, -440.18655), (2, 0, 0.0315, 0.3395, 0.0, -456.314887),
        ],
        [(4, NO_PLACE), (12, NO_PLACE)],
        0.559239718,
    ),
    "packit": (
        [
            (9, 0, 0.12, 0.06, 0.0, -0.0), (1, 0, 0.11, 0.175, 0.0, -0.0), (3, 0, 0.096, 0.302, 0.0, -0.0),
            (13, 4, 0.192, 0.274, 0.044, -0.0), (7, 0, 0.297, 0.1715, 0.0, -0.0), (0, 0, 0.252, 0.358, 0.0, -0.0),
            (6, 0, 0.3, 0.047, 0.0, -0.0), (8, 0, 0.054, 0.266, 0.036, -0.036), (10, 0, 0.337, 0.257, 0.0, -0.0),
            (11, 0, 0.064, 0.35, 0.036, -0.036), (5, 4, 0.312, 0.324, 0.032, -0.0),
            (2, 0, 0.3675, 0.1255, 0.0185, -0.0185),
        ],
        [(4, NO_PLACE), (12, NO_PLACE)],
        0.785970594,
    ),
    "stable-hm": (
        [
            (9, 4, 0.0, 0.06, 0.12, -86.403289), (7, 0, 0.125, 0.0495, 0.0, -123.941029),
            (1, 16, 0.11, 0.164, 0.055, -190.712156), (3, 0, 0.096, 0.236, 0.0, -252.920224),
            (6, 5, 0.045, 0.164, 0.096, -277.070581), (13, 0, 0.248, 0.044, 0.0, -320.190561),
            (0, 16, 0.06, 0.304, 0.076, -356.19101), (8, 0, 0.346, 0.036, 0.0, -382.434874),
            (10, 0, 0.127, 0.199, 0.036, -405.114861), (5, 0, 0.032, 0.34, 0.0, -421.755031),
            (11, 0, 0.288, 0.136, 0.0, -440.187009), (2, 0, 0.2555, 0.1195, 0.024, -456.315167),
        ],
        [(4, NO_PLACE), (12, NO_PLACE)],
        0.559239717,
    ),
    "volume+random-legal": (
        [
            (9, 5, 0.206, 0.0, 0.12, 0.0), (1, 4, 0.114, 0.305, 0.11, 0.0), (3, 4, 0.19, 0.278, 0.096, 0.0),
            (13, 5, 0.354, 0.152, 0.044, 0.0), (7, 15, 0.3135, 0.048, 0.077, 0.0),
            (0, 16, 0.15, 0.232, 0.232, 0.0), (6, 3, 0.297, 0.296, 0.086552, 0.0),
            (8, 17, 0.01, 0.278, 0.036, 0.0), (10, 0, 0.359, 0.263, 0.166552, 0.0),
            (11, 16, 0.334, 0.09, 0.164, 0.0), (5, 5, 0.068, 0.04, 0.032, 0.0), (2, 0, 0.0415, 0.3435, 0.072, 0.0),
        ],
        [(4, NO_PLACE), (12, NO_PLACE)],
        0.466712492,
    ),
    "random+stable-hm": (
        [
            (9, 4, 0.0, 0.06, 0.12, -86.403289), (13, 0, 0.092, 0.044, 0.0, -129.522504),
            (1, 16, 0.11, 0.164, 0.055, -196.293653), (7, 0, 0.213, 0.0495, 0.0, -233.831916),
            (10, 0, 0.035, 0.199, 0.0, -256.511607), (5, 0, 0.08, 0.04, 0.11, -273.151653),
            (6, 5, 0.045, 0.236, 0.06, -297.302967), (11, 0, 0.156, 0.212, 0.0, -315.734454),
            (2, 0, 0.0315, 0.1955, 0.07, -331.862151), (8, 0, 0.146, 0.2, 0.024, -358.106751),
            (0, 1, 0.332, 0.06, 0.0, -394.107065), (3, 1, 0.296, 0.216, 0.0, -456.316036),
        ],
        [(12, NO_PLACE), (4, NO_PLACE)],
        0.559178771,
    ),
}


@pytest.fixture(scope="module")
def shapes(tmp_path_factory):
    """shape_case(14) and its per-orientation heightmaps."""
    case = shape_case(tmp_path_factory.mktemp("shapes"))
    heightmaps, _ = case_heightmaps(case, SEAM_CONFIG)
    return case, heightmaps


def analytic_episode(shapes, method, config=SEAM_CONFIG, sequence=None, simulator=None, **kwargs):
    """run_episode of a method on the shapes, physics replaced by AnalyticSimulator."""
    case, heightmaps = shapes
    method_sequence, policy = make_method(method, config, seed=5)
    recorder = RecordingPolicy(policy)
    plan = PackingPlan(method, "shapes", 5, len(case))
    run_episode(
        case, sequence or method_sequence, PolicyPlacer(recorder, heightmaps, config.box.pixel_size),
        simulator or AnalyticSimulator(recorder, config.box.shape), config, plan, **kwargs,
    )
    return plan


@pytest.mark.parametrize("method", sorted(EXPECTED_PLANS))
def test_heuristic_plans_are_unchanged_by_the_policy_seam(shapes, method):
    placements, skipped, objective = EXPECTED_PLANS[method]
    plan = analytic_episode(shapes, method)
    assert [(p.object_id, p.orientation_index, *(round(v, 6) for v in p.position)) for p in plan.placements] == [
        placement[:-1] for placement in placements]
    # HM's scores are float32 sums (OpenCV): the last digits differ between OpenCV versions
    assert [p.score for p in plan.placements] == pytest.approx([placement[-1] for placement in placements], rel=1e-6)
    assert [(s["object_id"], s["reason"]) for s in plan.skipped] == skipped
    assert plan.metrics.objective == pytest.approx(objective, abs=1e-9)


@pytest.mark.parametrize("method", ["stable-hm", "random"])
def test_observer_sees_each_step_and_the_rewards_add_up_to_the_final_objective(shapes, method):
    steps = []
    plan = analytic_episode(shapes, method, observer=lambda *step: steps.append(step))
    over_lid = sum(s["reason"] == OVER_LID for s in plan.skipped)
    assert len(steps) == len(plan.placements) + over_lid
    first_state = steps[0][0]
    assert first_state.packed_volume == 0 and state_objective(first_state, SEAM_CONFIG).objective == 0
    for (state, action, reward, next_state), following in zip(steps, steps[1:] + [None]):
        assert isinstance(action, StepAction) and isinstance(reward, StepReward)
        assert action.instance in state.remaining and action.instance not in next_state.remaining
        before, after = state_objective(state, SEAM_CONFIG), state_objective(next_state, SEAM_CONFIG)
        assert reward.d_objective == pytest.approx(after.objective - before.objective)
        made = len(next_state.stable_flags) == len(state.stable_flags) + 1
        assert reward.stability == float(made and next_state.stable_flags[-1])
        if not made:
            assert (reward.d_compactness, reward.d_pyramidality, reward.d_objective) == (0.0, 0.0, 0.0)
        if following is not None:
            assert following[0] is next_state
    final = plan.metrics
    assert math.fsum(r.d_objective for _, _, r, _ in steps) == pytest.approx(final.objective, abs=1e-12)
    assert math.fsum(r.d_compactness for _, _, r, _ in steps) == pytest.approx(final.compactness, abs=1e-12)
    assert math.fsum(r.d_pyramidality for _, _, r, _ in steps) == pytest.approx(final.pyramidality, abs=1e-12)
    assert state_objective(steps[-1][3], SEAM_CONFIG).stability == final.stability


def test_a_placement_keeps_its_action_and_candidates(shapes):
    steps = []
    analytic_episode(shapes, "stable-hm", observer=lambda *step: steps.append(step))
    for _, action, _, _ in steps:
        decision = action.decision
        placed = decision.action
        assert placed.orientation_index == decision.orientation_index
        walked = placed.candidates
        assert 1 <= len(walked) <= SEAM_CONFIG.heuristics.stable_max_candidates
        first, last = ((walked.orientation_index[k], walked.row[k], walked.col[k]) for k in (0, -1))
        assert (placed.orientation_index, placed.row, placed.col) in (last, first)  # first: HM's, as fallback
    assert any(len(action.decision.action.candidates) > 1 for _, action, _, _ in steps)


class TopKSequence:
    """A manager that, like a learned one, ranks only the state's top-K candidates and reads their views."""

    name = "top-k"

    def __init__(self) -> None:
        self.states = []

    def rank(self, state):
        self.states.append(state)
        views = [candidate.views for candidate in state.candidates]
        order = np.argsort([-float(v[4].max()) for v in views], kind="stable")  # tallest top view first
        return [state.candidates[i].instance for i in order]


def test_the_state_carries_the_top_k_by_bounding_box_with_views_computed_once(shapes, monkeypatch):
    import packing_planner.policies.state as state_module

    computed = []
    views_of = state_module.square_principal_views
    monkeypatch.setattr(state_module, "square_principal_views",
                        lambda mesh, pixel_size: computed.append(1) or views_of(mesh, pixel_size))
    case, _ = shapes
    analytic_episode(shapes, "bbox-hm")
    assert computed == []  # heuristics never look at the views
    config = SEAM_CONFIG.replace(top_k=3)
    manager = TopKSequence()
    plan = analytic_episode(shapes, "bbox-hm", config=config, sequence=manager)
    for state in manager.states:
        expected = sorted(state.remaining, key=lambda o: (-o.bbox_volume, o.instance_id))[:3]
        assert [c.instance for c in state.candidates] == expected
        assert all(c.views.shape[0] == 6 and c.views.shape[1] == c.views.shape[2] for c in state.candidates)
    seen = {c.instance.instance_id for state in manager.states for c in state.candidates}
    assert len(computed) == len(seen)  # once per instance for the whole episode
    assert plan.metrics.packed == 12 and {s["object_id"] for s in plan.skipped} == {4, 12}


def test_a_sequence_policy_that_ranks_nothing_is_a_clear_error(shapes):
    class Lazy:
        name = "lazy"

        def rank(self, state):
            return []

    with pytest.raises(SequencePolicyError, match="'lazy' ranked none of the 14 remaining objects"):
        analytic_episode(shapes, "bbox-hm", sequence=Lazy())


class FailingSimulator(AnalyticSimulator):
    """Raises `error` when placing object `failing_id`."""

    def __init__(self, recorder, failing_id, error):
        super().__init__(recorder, SEAM_CONFIG.box.shape)
        self.failing_id, self.error = failing_id, error

    def place(self, instance, position, quaternion):
        if instance.instance_id == self.failing_id:
            raise self.error
        return super().place(instance, position, quaternion)


def failing_episode(shapes, error):
    case, heightmaps = shapes
    sequence, policy = make_method("bbox-hm", SEAM_CONFIG)
    recorder = RecordingPolicy(policy)
    plan = PackingPlan("bbox-hm", "shapes", 0, len(case))
    simulator = FailingSimulator(recorder, 7, error)
    run_episode(case, sequence, PolicyPlacer(recorder, heightmaps, BOX.pixel_size), simulator, SEAM_CONFIG, plan)
    return plan


@pytest.mark.parametrize("error", [SimulationError("engine failure"), MeshError("/m/ell.stl", "broken")])
def test_an_engine_error_leaves_that_object_out(shapes, error):
    plan = failing_episode(shapes, error)
    assert [s["reason"] for s in plan.skipped if s["object_id"] == 7] == [f"simulation failed: {error}"]
    assert plan.metrics.packed == 11


def test_other_errors_propagate_out_of_the_episode(shapes):
    with pytest.raises(KeyError, match="a bug"):
        failing_episode(shapes, KeyError("a bug"))


def test_a_dead_node_ends_the_episode_but_a_refused_placement_only_skips_it(shapes):
    pytest.importorskip("packing_msgs", reason="packing_msgs is not built; run scripts/build_interfaces.sh .venv")
    from packing_msgs.msg import ObjectViews
    from packing_msgs.srv import ApplyPlacement

    from packing_planner.ros.remote import Cancellation, RemoteCallError, RemoteSimulator

    class Caller:
        """A ServiceCaller stand-in: sim_node refuses each placement, and stops answering at object 7."""

        def call(self, request, cancellation):
            assert request.scene_id == "scene-1"
            if request.placement.object_id == 7:
                raise RemoteCallError("sim_node did not answer /packing/apply_placement within 3 s")
            return ApplyPlacement.Response(success=False, message="apply_placement: broken mesh")

    case, heightmaps = shapes
    sequence, policy = make_method("bbox-hm", SEAM_CONFIG)
    catalog = {o.instance_id: ObjectViews(object_id=o.instance_id, name=o.model.name, mesh_path=o.model.mesh_path,
                                          scale=o.scale) for o in case}
    simulator = RemoteSimulator(Caller(), np.zeros(BOX.shape, np.float32), catalog, "scene-1", Cancellation())
    plan = PackingPlan("bbox-hm", "shapes", 0, len(case))
    run_episode(case, sequence, PolicyPlacer(policy, heightmaps, BOX.pixel_size), simulator, SEAM_CONFIG, plan)
    assert plan.interrupted.startswith("sim_node did not answer")
    assert any(s["object_id"] == 7 and s["reason"].startswith("sim_node did not answer") for s in plan.skipped)
    refused = [s for s in plan.skipped if s["reason"].startswith("simulation failed")]
    assert refused and refused[0]["reason"] == "simulation failed: sim_node: apply_placement: broken mesh"


def test_a_service_never_seen_gets_a_discovery_grace_and_a_known_one_only_its_timeout(monkeypatch):
    pytest.importorskip("packing_msgs", reason="packing_msgs is not built; run scripts/build_interfaces.sh .venv")
    import time

    from packing_planner.ros import remote

    class Client:
        ready_after = float("inf")  # seconds after the first call when the service shows up

        def __init__(self):
            self.start = None

        def service_is_ready(self):
            self.start = self.start or time.monotonic()
            return time.monotonic() - self.start > self.ready_after

        def wait_for_service(self, timeout_sec):
            time.sleep(timeout_sec)

        def call_async(self, request):
            return Answered()

    class Answered:
        """A future already answered."""

        def add_done_callback(self, callback):
            callback(self)

        def exception(self):
            return None

        def result(self):
            return "answer"

    class Node:
        def create_client(self, *_args, **_kwargs):
            return Client()

    monkeypatch.setattr(remote, "DISCOVERY_S", 0.4)
    caller = remote.ServiceCaller(Node(), object, "packing/try_placement", "sim_node", timeout=0.1)
    started = time.monotonic()
    with pytest.raises(remote.RemoteCallError, match="sim_node is not running: .* within 0.4 s"):
        caller.call(None)
    assert time.monotonic() - started >= 0.4 and not caller.discovered
    caller.client.ready_after = 0.2  # slower than the call's timeout, found within the grace
    caller.client.start = None
    assert caller.call(None) == "answer" and caller.discovered
    caller.client.ready_after, caller.client.start = float("inf"), None
    started = time.monotonic()
    with pytest.raises(remote.RemoteCallError, match="within 0.1 s"):
        caller.call(None)
    assert time.monotonic() - started < 0.35
