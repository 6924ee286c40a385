"""Open loop (plan in the simulator, then the arm carries the plan out) against closed loop (the arm
carries out each placement before the next is planned, from the box as it left it), on the same cases.

    .venv/bin/python scripts/open_closed_loop.py --set easy --cases 10 --items 50 --method bbox-hm \
        --json docs/results/open_closed_loop_easy.json
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "src" / package) for package in ("packing_sim", "packing_planner", "packing_msgs_py")]

from packing_planner.evaluation.cases import load_set, prepare_case  # noqa: E402
from packing_planner.evaluation.plan_execution import execute_plan  # noqa: E402
from packing_planner.evaluation.planning import plan_case  # noqa: E402
from packing_planner.evaluation.statistics import mean_ci95  # noqa: E402
from packing_planner.settings import PackingConfig  # noqa: E402


def measures(report) -> dict[str, float]:
    done = [p for p in report.placements if p.position_error_m is not None]  # carried out
    return {
        "packed": sum(p.inside_box for p in done),
        "stability": float(np.mean([p.stable for p in done])) if done else 0.0,
        "unreachable": sum(not p.reachable for p in report.placements),
        "skipped_for_collisions": sum(bool(p.skipped) for p in report.placements),
        "position_error_m": float(np.mean([p.position_error_m for p in done])) if done else 0.0,
        "angle_error_rad": float(np.mean([p.angle_error_rad for p in done])) if done else 0.0,
        "time_per_placement_s": float(np.mean([p.time_s for p in done])) if done else 0.0,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", default="easy", choices=("easy", "hard", "all"))
    parser.add_argument("--cases", type=int, default=10)
    parser.add_argument("--items", type=int, default=50)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--method", default="bbox-hm")
    parser.add_argument("--json", type=Path, required=True)
    args = parser.parse_args()
    config = PackingConfig()
    _pool, models = load_set(config, args.set, progress=False)
    rows = []
    for case_index in tqdm(range(args.cases), desc="cases (open and closed loop)"):
        seed = args.seed + case_index
        case = prepare_case(config, models, args.items, seed, progress=False)
        planned = plan_case(config, case, args.method, seed, args.set)
        planned.simulator.close()
        executed = execute_plan(planned.plan.to_dict(), {i.instance_id: i for i in case}, config)
        closed = plan_case(config, case, args.method, seed, args.set, execute=True)
        closed.simulator.close()
        rows.append({"seed": seed, "planned_packed": planned.plan.metrics.packed,
                     "open": measures(executed), "closed": measures(closed.execution)})
    summary = {}
    for loop in ("open", "closed"):
        summary[loop] = {key: mean_ci95([row[loop][key] for row in rows]) for key in rows[0][loop]}
    summary["closed - open"] = {
        key: mean_ci95([row["closed"][key] - row["open"][key] for row in rows]) for key in ("packed", "stability")
    }
    summary["planned_packed"] = mean_ci95([row["planned_packed"] for row in rows])
    result = {"set": args.set, "cases": args.cases, "items": args.items, "method": args.method, "seed": args.seed,
              "summary": summary, "rows": rows}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=1))
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
