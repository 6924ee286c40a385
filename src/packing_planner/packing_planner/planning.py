"""Plan one case with one method and write the plan JSON and a PNG."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Callable, Sequence

from packing_sim.object_model import ObjectInstance
from packing_sim.simulator import PackingSimulator

from .config import PackingConfig
from .episode import EpisodeResult, run_episode
from .methods import make_method
from packing_msgs_py.plan import PackingPlan, PlannedPlacement
from .render import save_plan_png


def plan_case(
    config: PackingConfig,
    case: Sequence[ObjectInstance],
    method: str,
    seed: int,
    set_name: str,
    simulator: PackingSimulator | None = None,
    on_placement: Callable[[PlannedPlacement], None] | None = None,
    deadline: float | None = None,
) -> tuple[EpisodeResult, PackingSimulator]:
    """Run one episode; returns the result and the simulator (left open for pictures)."""
    sequence, placement = make_method(method, config, seed=seed)
    simulator = simulator or PackingSimulator(config.box, config.sim)
    plan = PackingPlan(method=method, set_name=set_name, seed=seed, items=len(case))
    result = run_episode(
        case, sequence, placement, simulator, config, plan, on_placement=on_placement, deadline=deadline
    )
    return result, simulator


def write_plan_json(path: str | Path, plan: PackingPlan) -> Path:
    """The plan as JSON (see the README for the fields)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(plan.to_dict(), indent=2))
    return path


def write_plan_png(path: str | Path, result: EpisodeResult, simulator: PackingSimulator, config: PackingConfig) -> Path:
    """Picture of the packed box: simulator render and heightmap side by side."""
    return save_plan_png(path, simulator.render_image(), result.box_heightmap, config.box, result.plan)
