"""Plan one case with one method and write the plan JSON and a PNG."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from packing_sim.object_model import ObjectInstance
from packing_sim.execution import ArmInTheLoop, ExecutionReport, PlanExecutor
from packing_sim.simulator import PackingSimulator

from packing_planner.settings import PackingConfig
from packing_planner.evaluation.episode import PolicyPlacer, case_heightmaps, policy_geometry, run_episode
from packing_planner.policies.methods import make_method
from packing_msgs_py.plan import PackingPlan, PlannedPlacement
from packing_planner.evaluation.render import save_plan_png


@dataclass
class PlanResult:
    """A finished episode: the plan, the final box heightmap and the simulator (still open)."""

    plan: PackingPlan
    box_heightmap: np.ndarray
    simulator: PackingSimulator
    heightmap_time_s: float  # preparing every object's per-orientation heightmaps
    execution: ExecutionReport | None = None  # closed loop: the arm's report of every placement


def plan_case(
    config: PackingConfig,
    case: Sequence[ObjectInstance],
    method: str,
    seed: int,
    set_name: str,
    simulator: PackingSimulator | None = None,
    on_placement: Callable[[PlannedPlacement], None] | None = None,
    deadline: float | None = None,
    sequence_checkpoint: str | Path | None = None,
    placement_checkpoint: str | Path | None = None,
    execute: bool = False,
    on_step: Callable[[], None] | None = None,
) -> PlanResult:
    """Plan one case in-process; the simulator stays open for pictures (close it).

    The checkpoints are those of a learned sequence / placement policy (a heuristic takes none).
    `execute`: closed loop, each placement is carried out by the simulated UR5
    before the next is planned, from the box as the arm left it (`on_step`:
    called after each physics step of the arm, e.g. a GIF recorder).
    """
    sequence, policy = make_method(method, config, seed, sequence_checkpoint, placement_checkpoint)
    heightmaps, heightmap_time = case_heightmaps(case, config, policy_geometry(policy, config))
    simulator = simulator or PackingSimulator(config.box, config.sim)
    simulator.reset()
    plan = PackingPlan(method=method, set_name=set_name, seed=seed, items=len(case))
    placer = PolicyPlacer(policy, heightmaps, config.box.pixel_size, trials=simulator)
    arm = ArmInTheLoop(PlanExecutor(simulator, config.box, config.sim, on_step=on_step)) if execute else None
    plan, box_heightmap = run_episode(
        case, sequence, placer, arm or simulator, config, plan, on_placement=on_placement, deadline=deadline
    )
    return PlanResult(plan, box_heightmap, simulator, heightmap_time, arm.report if arm else None)


def write_plan_json(path: str | Path, plan: PackingPlan) -> Path:
    """The plan as JSON (see the README for the fields)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(plan.to_dict(), indent=2))
    return path


def write_plan_png(path: str | Path, result: PlanResult, config: PackingConfig) -> Path:
    """Picture of the packed box: simulator render and heightmap side by side."""
    return save_plan_png(path, result.simulator.render_image(), result.box_heightmap, config.box, result.plan)
