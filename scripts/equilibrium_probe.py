"""Does a static check on the exact collision shapes predict what PyBullet settles? (README, the learned worker)

Packs training cases with a physics teacher (`bbox+hm-settled`: it tries each of HM's first
`heuristics.teacher_candidates` candidates) and, before every trial, puts the object at the planned
pose among the scene's frozen bodies, reads PyBullet's closest points between its convex parts and
the scene's (no simulation step), and asks a linear program whether contact forces inside Coulomb's
friction cones (four-sided pyramids, the sim's lateral friction) can hold the object's weight with no
net force and torque: static equilibrium on what physics collides, an input no heightmap holds.
Prints how often that verdict agrees with the trial's settled-stable flag, beside "always stable",
and what `hm-check`'s rule would pick with it instead of physics (the first candidate in HM's order
found in equilibrium):

    .venv/bin/python scripts/equilibrium_probe.py --set hard --cases 4 --config config/teacher_candidates8.yaml
"""
from __future__ import annotations

import argparse
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pybullet as pb
from scipy.optimize import linprog

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "src" / package) for package in ("packing_sim", "packing_planner", "packing_msgs_py")]

from packing_msgs_py.plan import PackingPlan  # noqa: E402
from packing_planner.evaluation.cases import load_set, prepare_case  # noqa: E402
from packing_planner.evaluation.episode import PolicyPlacer, case_heightmaps, policy_geometry, run_episode  # noqa: E402
from packing_planner.policies.methods import make_method  # noqa: E402
from packing_planner.settings import load_config  # noqa: E402
from packing_sim.simulator import PackingSimulator  # noqa: E402

TOLERANCES = (0.002, 0.004, 0.008)  # m: closest points this near count as contacts
PYRAMID = 4  # edges of the linearised friction cone


def equilibrium(points: list[tuple[np.ndarray, np.ndarray]], com: np.ndarray, friction: float) -> bool:
    """Whether contact forces in the friction pyramids at `points` (position, normal into the object) can
    balance unit weight at `com` with zero net torque."""
    if not points:
        return False
    columns = []
    for position, normal in points:
        helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        t1 = np.cross(normal, helper)
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(normal, t1)
        for angle in np.arange(PYRAMID) * 2 * np.pi / PYRAMID:
            force = normal + friction * (np.cos(angle) * t1 + np.sin(angle) * t2)
            columns.append(np.concatenate([force, np.cross(position - com, force) / 0.05]))  # torque per 5 cm
    a_eq = np.array(columns).T
    b_eq = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    result = linprog(np.zeros(a_eq.shape[1]), A_eq=a_eq, b_eq=b_eq, bounds=(0, None), method="highs")
    return result.status == 0


class ProbedTrials:
    """The simulator's try_place, with the static verdicts of the pose recorded before each trial."""

    def __init__(self, simulator: PackingSimulator, friction: float) -> None:
        self.simulator = simulator
        self.friction = friction
        self.records: list[dict] = []
        self.state = 0

    def verdicts(self, instance, position, quaternion) -> dict[float, bool]:
        client = self.simulator.client
        body = self.simulator.spawn(instance, position, quaternion)
        try:
            com = np.array(pb.getBasePositionAndOrientation(body, physicsClientId=client)[0])
            found = []
            for other in self.simulator.scene_bodies():
                for point in pb.getClosestPoints(body, other, max(TOLERANCES), physicsClientId=client):
                    # point[5]: on the object, point[7]: normal on the other body, pointing to the object
                    found.append((np.array(point[5]), np.array(point[7]), point[8]))
        finally:
            pb.removeBody(body, physicsClientId=client)
        return {tolerance: equilibrium([(p, n) for p, n, d in found if d <= tolerance], com, self.friction)
                for tolerance in TOLERANCES}

    def try_place(self, instance, position, quaternion):
        verdicts = self.verdicts(instance, position, quaternion)
        outcome, heightmap = self.simulator.try_place(instance, position, quaternion)
        self.records.append({"state": self.state, "object": instance.model.name, "stable": bool(outcome.stable),
                             **{f"eq{t}": v for t, v in verdicts.items()}})
        return outcome, heightmap


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", default="hard")
    parser.add_argument("--cases", type=int, default=4)
    parser.add_argument("--seed", type=int, default=500000, help="first training-case seed")
    parser.add_argument("--items", type=int, default=50)
    parser.add_argument("--config", help="packing YAML")
    args = parser.parse_args()
    config = load_config(args.config)
    _pool, models = load_set(config, args.set)
    simulator = PackingSimulator(config.box, config.sim)
    probe = ProbedTrials(simulator, config.sim.lateral_friction)
    for case_index in range(args.cases):
        seed = args.seed + case_index
        case = prepare_case(config, models, args.items, seed, split="train", progress=False)
        sequence, policy = make_method("bbox+hm-settled", config, seed=seed)
        heightmaps, _ = case_heightmaps(case, config, policy_geometry(policy, config))
        simulator.reset()
        placer = PolicyPlacer(policy, heightmaps, config.box.pixel_size, trials=probe)
        plan = PackingPlan(method="bbox+hm-settled", set_name=args.set, seed=seed, items=len(case))

        def next_state(*_args) -> None:
            probe.state += 1

        run_episode(case, sequence, placer, simulator, config, plan, observer=next_state)
        print(f"case {seed}: {len(plan.placements)} placements, {len(probe.records)} trials so far", flush=True)
    report(probe.records)
    return 0


def report(records: list[dict]) -> None:
    """Agreement of each verdict with physics, and hm-check's rule with the verdict instead of physics."""
    stable = np.array([r["stable"] for r in records])
    print(f"{len(records)} trials, {stable.mean():.3f} settled stable")
    by_state = defaultdict(list)
    for record in records:
        by_state[record["state"]].append(record)
    first = np.mean([trials[0]["stable"] for trials in by_state.values()])
    best = np.mean([any(t["stable"] for t in trials) for trials in by_state.values()])
    print(f"{len(by_state)} states: HM's first stable in {first:.3f}, some tried candidate stable in {best:.3f}")
    for tolerance in TOLERANCES:
        key = f"eq{tolerance}"
        verdict = np.array([r[key] for r in records])
        picks = [next((t for t in trials if t[key]), trials[0])["stable"] for trials in by_state.values()]
        rejected = [trials for trials in by_state.values() if not trials[0][key]]
        switched = [trials for trials in rejected if any(t[key] for t in trials)]
        print(f"contacts within {tolerance * 1000:.0f} mm: in equilibrium {verdict.mean():.3f}, agrees with "
              f"physics {np.mean(verdict == stable):.3f} (P(stable | eq) {stable[verdict].mean():.3f}, "
              f"P(stable | not eq) {stable[~verdict].mean():.3f}); as hm-check's rule its picks are stable "
              f"in {np.mean(picks):.3f}; HM's first rejected in {len(rejected)} states, another candidate "
              f"accepted in {len(switched)} of them")


if __name__ == "__main__":
    sys.exit(main())
