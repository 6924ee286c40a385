"""Experiment (tried, not kept): sp-pp with the volume bias only while the box's mean height is below tau * box height.

Usage: easy_early_bias.py FIRST LAST TAU BIAS  (easy training cases 500000 + i, the benchmark's seed-500000 cases;
docs/results/volume_bias/early_bias_sel_easy.txt)
"""
import sys
from dataclasses import replace

import numpy as np

from packing_planner.evaluation import benchmark
from packing_planner.evaluation.cases import load_set, prepare_case
from packing_planner.policies.methods import make_method
from packing_planner.settings import load_config

from wrapped_episode import episode, start


class Switch:
    """`early` while the box's mean height is below tau * its height, then `late`."""

    name = "sp"

    def __init__(self, early, late, tau, height):
        self.early, self.late, self.tau, self.height = early, late, tau, height

    def rank(self, state):
        early = float(np.mean(state.box_heightmap)) < self.tau * self.height
        return (self.early if early else self.late).rank(state)


if __name__ == "__main__":
    first, last, tau, bias = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
    plain = load_config(None)
    biased = replace(plain, heuristics=replace(plain.heuristics, manager_volume_bias=bias))
    start(plain)
    _, models = load_set(plain, "easy", progress=False)
    manager, _ = benchmark.method_checkpoints("sp-pp", None, None)
    for case_index in range(first, last):
        seed = 500000 + case_index
        case = prepare_case(plain, models, 50, seed, split="train", progress=False)
        seq_bias, _ = make_method("sp-pp", biased, seed=seed, sequence_checkpoint=manager)
        plan = episode(plain, case, "sp-pp", seed, wrap=lambda inner: Switch(seq_bias, inner, tau, plain.box.height))
        m = plan.metrics
        print(f"case {case_index} tau {tau} bias {bias} packed {m.packed} C {m.compactness:.4f} P {m.pyramidality:.4f} "
              f"S {m.stability:.4f} J {m.objective:.4f}", flush=True)
