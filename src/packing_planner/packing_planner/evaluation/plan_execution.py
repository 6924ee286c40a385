"""`packing execute`: a plan.json carried out by the simulated UR5 (packing_sim.execution).

The plan's case is drawn again from its set, items and seed (with the pool the
plan was made from, `--objects`), checked against the plan's object names, and
every placement is carried out in plan order in a fresh box. Writes exec.json
(see the README), optionally a GIF of the arm at work and a PNG of the final box.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

from packing_sim.execution import ExecutionReport, FrameRecorder, PlanExecutor
from packing_sim.object_model import ObjectInstance
from packing_sim.simulator import PackingSimulator

from packing_planner.evaluation.render import save_box_png
from packing_planner.settings import PackingConfig


class PlanFileError(ValueError):
    """A plan file cannot be read or does not match the case it names."""


def read_plan(path: str | Path) -> dict[str, Any]:
    """The plan JSON (`packing plan --json`), checked for the fields execution needs."""
    path = Path(path)
    try:
        plan = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise PlanFileError(f"cannot read the plan {path}: {err}") from err
    missing = [key for key in ("set_name", "seed", "items", "placements") if key not in plan]
    if missing:
        raise PlanFileError(f"{path} is not a plan (`packing plan --json`): it has no {', '.join(missing)}")
    return plan


def check_case(plan: dict[str, Any], case: Sequence[ObjectInstance]) -> dict[int, ObjectInstance]:
    """The case's instances by id, after checking that every planned object is in it under its name."""
    by_id = {instance.instance_id: instance for instance in case}
    for placement in plan["placements"]:
        instance = by_id.get(placement["object_id"])
        if instance is None or instance.model.name != placement["object_name"]:
            raise PlanFileError(
                f"object {placement['object_id']} ({placement['object_name']}) of the plan is not in the case drawn "
                f"from set {plan['set_name']!r}, {plan['items']} items, seed {plan['seed']}: execute with the same "
                "--config and --objects the plan was made with"
            )
    return by_id


def execute_plan(
    plan: dict[str, Any], instances: dict[int, ObjectInstance], config: PackingConfig,
    gif: str | Path | None = None, png: str | Path | None = None, progress=None,
) -> ExecutionReport:
    """Carry out the plan's placements in order; the report (and the GIF / PNG when asked for)."""
    report = ExecutionReport()
    with PackingSimulator(config.box, config.sim) as simulator:
        recorder = FrameRecorder(simulator.client) if gif else None
        executor = PlanExecutor(simulator, config.box, config.sim, on_step=recorder)
        for placement in plan["placements"]:
            done = executor.execute(placement["step"], instances[placement["object_id"]], placement["position"],
                                    placement["quaternion"])
            report.placements.append(done)
            if progress is not None:
                progress(done)
        if recorder is not None:
            recorder.write_gif(gif)
        if png:
            save_box_png(png, simulator.render_image(), simulator.scan_heightmap(), config.box,
                         f"executed: {report.summary()['within_tolerance']} of {len(plan['placements'])} "
                         "placements within tolerance")
    return report


def write_report(path: str | Path, report: ExecutionReport) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(report.to_dict(), indent=1))
    return path
