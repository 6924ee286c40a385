"""Does HM gain when it keeps only an object's flattest orientations? (README, the learned worker)

PackIt's first rule is "flattest orientation first", and its placements are steadier than HM's (S
+0.085 on hard). This probe packs training cases in the bounding-box order with HM over the
orientations no more than `slack` taller than the object's flattest one (all of them where none of
those has a legal placement) and prints the paired difference from plain HM per set and slack:

    .venv/bin/python scripts/flat_orientation_probe.py --sets hard,easy --slacks 0,0.3 --cases 12
"""
from __future__ import annotations

import argparse
import sys
from multiprocessing import Pool
from pathlib import Path
from typing import Sequence

import numpy as np
from scipy import stats

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "src" / package) for package in ("packing_sim", "packing_planner", "packing_msgs_py")]

from packing_msgs_py.plan import PackingPlan  # noqa: E402
from packing_planner.evaluation.cases import load_set, prepare_case  # noqa: E402
from packing_planner.evaluation.episode import PolicyPlacer, case_heightmaps, run_episode  # noqa: E402
from packing_planner.geometry.object_heightmaps import OrientedHeightmaps  # noqa: E402
from packing_planner.policies.placement import HeightmapMinimization  # noqa: E402
from packing_planner.policies.sequence import BoundingBoxSequence  # noqa: E402
from packing_planner.settings import PackingConfig  # noqa: E402
from packing_sim.simulator import PackingSimulator  # noqa: E402

CONFIG = PackingConfig()
TRAIN_SEED = 500000  # the training stream's first case seed (never the benchmark's test cases)


class FlatHM(HeightmapMinimization):
    """HM over the orientations at most `slack` (a fraction) taller than the flattest one."""

    name = "hm-flat"

    def __init__(self, slack: float) -> None:
        super().__init__(CONFIG.box, CONFIG.heuristics)
        self.slack = slack

    def choose(self, box_heightmap: np.ndarray, heightmaps: Sequence[OrientedHeightmaps]):
        lowest = min(oriented.height for oriented in heightmaps)
        flat = [oriented for oriented in heightmaps if oriented.height <= lowest * (1.0 + self.slack) + 1e-6]
        return super().choose(box_heightmap, flat) or super().choose(box_heightmap, heightmaps)


def pack(job: tuple[str, int, float | None]) -> dict:
    """One training case in the bounding-box order; slack None: plain HM."""
    set_name, seed, slack = job
    _, models = load_set(CONFIG, set_name, progress=False)
    case = prepare_case(CONFIG, models, 50, seed, split="train", progress=False)
    maps, _ = case_heightmaps(case, CONFIG)
    simulator = PackingSimulator(CONFIG.box, CONFIG.sim)
    simulator.reset()
    policy = HeightmapMinimization(CONFIG.box, CONFIG.heuristics) if slack is None else FlatHM(slack)
    plan = PackingPlan(policy.name, set_name, seed, len(case))
    run_episode(case, BoundingBoxSequence(), PolicyPlacer(policy, maps, CONFIG.box.pixel_size), simulator, CONFIG,
                plan)
    simulator.close()
    return {"set": set_name, "seed": seed, "slack": slack, "packed": plan.metrics.packed,
            "J": plan.metrics.objective, "S": plan.metrics.stability}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", default="hard,easy")
    parser.add_argument("--slacks", default="0,0.3")
    parser.add_argument("--cases", type=int, default=12)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    sets, slacks = args.sets.split(","), [float(value) for value in args.slacks.split(",")]
    jobs = [(s, TRAIN_SEED + i, slack) for s in sets for i in range(args.cases) for slack in (None, *slacks)]
    with Pool(args.workers) as pool:
        rows = pool.map(pack, jobs, chunksize=1)
    for set_name in sets:
        plain = {row["seed"]: row for row in rows if row["set"] == set_name and row["slack"] is None}
        for slack in slacks:
            ours = [row for row in rows if row["set"] == set_name and row["slack"] == slack]
            diff = np.array([[row[key] - plain[row["seed"]][key] for key in ("packed", "J", "S")] for row in ours])
            half = stats.t.ppf(0.975, len(diff) - 1) * diff.std(0, ddof=1) / np.sqrt(len(diff))
            print(f"{set_name} slack {slack:g} vs hm ({len(diff)} cases): objects {diff[:, 0].mean():+.2f} ± "
                  f"{half[0]:.2f}, J {diff[:, 1].mean():+.3f} ± {half[1]:.3f}, S {diff[:, 2].mean():+.3f} ± "
                  f"{half[2]:.3f}")


if __name__ == "__main__":
    main()
