"""Experiment (tried, not kept): sp-pp with the volume bias only while the box's mean height is below tau * box height.

Usage: easy_early_bias.py FIRST LAST TAU BIAS  (easy training cases 500000 + i, the benchmark's seed-500000 cases;
docs/results/volume_bias/early_bias_sel_easy.txt)
"""
import sys
from dataclasses import replace
import numpy as np
from packing_msgs_py.plan import PackingPlan
from packing_planner.evaluation import benchmark
from packing_planner.evaluation.cases import load_set, prepare_case
from packing_planner.evaluation.episode import PolicyPlacer, policy_geometry, run_episode
from packing_planner.policies.methods import make_method
from packing_planner.settings import load_config

if __name__ == "__main__":
    first, last, tau, bias = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
    plain = load_config(None)
    biased = replace(plain, heuristics=replace(plain.heuristics, manager_volume_bias=bias))
    benchmark._init_worker(plain)
    _, models = load_set(plain, "easy", progress=False)
    for case_index in range(first, last):
        seed = 500000 + case_index
        case = prepare_case(plain, models, 50, seed, split="train", progress=False)
        manager, worker = benchmark.method_checkpoints("sp-pp", None, None)
        seq_plain, policy = make_method("sp-pp", plain, seed=seed, sequence_checkpoint=manager, placement_checkpoint=worker)
        seq_bias, _ = make_method("sp-pp", biased, seed=seed, sequence_checkpoint=manager, placement_checkpoint=worker)

        class Switch:
            name = "sp"
            def rank(self, state):
                early = float(np.mean(state.box_heightmap)) < tau * plain.box.height
                return (seq_bias if early else seq_plain).rank(state)

        maps, _ = benchmark._heightmaps_of(benchmark.Unit(case_index, seed, "sp-pp"), case, policy_geometry(policy, plain))
        fresh = {key: [replace(o) for o in oriented] for key, oriented in maps.items()}
        plan = PackingPlan(method="sp-pp", set_name="easy", seed=seed, items=len(case))
        sim = benchmark._worker["simulator"]
        sim.reset()
        run_episode(case, Switch(), PolicyPlacer(policy, fresh, plain.box.pixel_size, trials=sim), sim, plain, plan)
        m = plan.metrics
        print(f"case {case_index} tau {tau} bias {bias} packed {m.packed} C {m.compactness:.4f} P {m.pyramidality:.4f} "
              f"S {m.stability:.4f} J {m.objective:.4f}", flush=True)
