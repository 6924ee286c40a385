"""The simulated UR5 carrying out planned placements: reachable ones land where planned, an
unreachable one is reported and skipped while the rest is carried out, and `packing execute`
writes exec.json, a GIF and a PNG."""
from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from packing_sim.arm import ArmCell, ur5_urdf  # noqa: E402
from packing_sim.execution import ExecutionReport, PlanExecutor  # noqa: E402
from packing_sim.simulator import PackingSimulator  # noqa: E402

from packing_planner.cli import main  # noqa: E402
from packing_planner.evaluation.planning import plan_case  # noqa: E402
from packing_planner.settings import PackingConfig  # noqa: E402

CONFIG = PackingConfig()

try:
    ur5_urdf()
except Exception as err:  # noqa: BLE001
    pytest.skip(f"no UR5 model: {err}", allow_module_level=True)


def test_the_ur5_reaches_every_box_cell_with_the_tool_down():
    with PackingSimulator(CONFIG.box, CONFIG.sim) as simulator:
        arm = ArmCell(simulator.client, (0.20, -0.30, 0.30), CONFIG.sim.time_step)
        for x in (0.03, 0.2, 0.37):
            for y in (0.03, 0.2, 0.37):
                for z in (0.03, 0.3):
                    assert arm.solve((x, y, z)) is not None, (x, y, z)
        assert arm.solve((1.5, 0.2, 0.1)) is None  # beyond the UR5's reach


@pytest.fixture(scope="module")
def small_plan(make_model_module):
    case = make_model_module
    result = plan_case(CONFIG, case, "bbox-hm", 0, "test")
    result.simulator.close()
    return case, result.plan


@pytest.fixture(scope="module")
def make_model_module(tmp_path_factory):
    """Four boxes and a cylinder as physics-ready instances."""
    from packing_sim.case_spec import CaseSpec, build_case

    folder = tmp_path_factory.mktemp("exec-meshes")
    shapes = {"brick.stl": trimesh.creation.box(extents=(0.12, 0.08, 0.05)),
              "slab.stl": trimesh.creation.box(extents=(0.16, 0.10, 0.03)),
              "cube.obj": trimesh.creation.box(extents=(0.07, 0.07, 0.07)),
              "can.obj": trimesh.creation.cylinder(radius=0.035, height=0.11, sections=24),
              "bar.ply": trimesh.creation.box(extents=(0.18, 0.04, 0.04))}
    for name, mesh in shapes.items():
        mesh.export(folder / name)
    case, _ = build_case(CONFIG, CaseSpec(mesh_paths=tuple(str(folder / name) for name in shapes), items=8, seed=2))
    return case


def test_a_reachable_plan_is_carried_out_where_planned_and_an_unreachable_placement_is_skipped(small_plan):
    case, plan = small_plan
    instances = {instance.instance_id: instance for instance in case}
    placements = list(plan.placements)
    assert len(placements) >= 6
    unreachable, colliding = 2, 4
    report = ExecutionReport()
    with PackingSimulator(CONFIG.box, CONFIG.sim) as simulator:
        executor = PlanExecutor(simulator, CONFIG.box, CONFIG.sim)
        for placement in placements:
            position = np.array(placement.position)
            if placement.step == unreachable:
                position = position + [1.5, 0.0, 0.0]  # 1.5 m beside the box: out of reach
            if placement.step == colliding:
                position = np.array([-0.03, 0.2, position[2]])  # 3 cm into the wall at x = 0
            report.placements.append(
                executor.execute(placement.step, instances[placement.object_id], position, placement.quaternion))
    by_step = {done.step: done for done in report.placements}
    skipped = by_step[unreachable]
    assert not skipped.reachable and "no IK solution" in skipped.unreachable and skipped.position_error_m is None
    wall = by_step[colliding]
    assert wall.reachable and "would collide" in wall.skipped and wall.position_error_m is None
    assert any(name.startswith("held object - box wall") for name in wall.collisions)
    carried = [done for done in report.placements if done.step not in (unreachable, colliding)]
    assert all(done.reachable for done in carried)  # the rest goes on
    assert sum(done.within_tolerance for done in carried) >= 0.9 * len(carried)
    assert all(done.position_error_m < 0.02 for done in carried if done.stable)
    summary = report.summary()
    assert summary["placements"] == len(placements) and summary["reachable"] == len(placements) - 1
    assert summary["skipped_for_collisions"] == 1


def test_packing_execute_writes_the_report_a_gif_and_a_png(tmp_path):
    plan_path, exec_path = tmp_path / "plan.json", tmp_path / "exec.json"
    gif, png = tmp_path / "exec.gif", tmp_path / "exec.png"
    assert main(["plan", "--set", "easy", "--items", "3", "--seed", "1", "--method", "bbox-hm", "--json",
                 str(plan_path), "--png", str(tmp_path / "plan.png"), "--workers", "1"]) == 0
    assert main(["execute", "--plan", str(plan_path), "--json", str(exec_path), "--gif", str(gif), "--png",
                 str(png), "--workers", "1"]) == 0
    report = json.loads(exec_path.read_text())
    assert [p["step"] for p in report["placements"]] == [p["step"] for p in json.loads(plan_path.read_text())[
        "placements"]]
    assert set(report["placements"][0]) >= {"step", "object_id", "reachable", "collisions", "position_error_m",
                                            "angle_error_rad", "stable", "time_s"}
    assert set(report["summary"]) == {"placements", "reachable", "packed", "stable", "within_tolerance",
                                      "skipped_for_collisions", "collisions", "time_s"}
    assert report["summary"]["reachable"] == 3
    import imageio.v3 as iio

    frames = iio.imread(gif)
    assert frames.ndim == 4 and len(frames) > 10 and frames.std() > 0
    assert png.stat().st_size > 10_000


def test_a_plan_of_another_case_is_refused_with_a_clear_message(tmp_path):
    plan_path = tmp_path / "plan.json"
    assert main(["plan", "--set", "easy", "--items", "2", "--seed", "1", "--method", "bbox-hm", "--json",
                 str(plan_path), "--png", str(tmp_path / "plan.png"), "--workers", "1"]) == 0
    plan = json.loads(plan_path.read_text())
    plan["seed"] = 5  # another draw
    plan_path.write_text(json.dumps(plan))
    assert main(["execute", "--plan", str(plan_path), "--json", str(tmp_path / "exec.json"), "--workers", "1"]) == 2
