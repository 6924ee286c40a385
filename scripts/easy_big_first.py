"""Experiment (tried, not kept): sp-pp, but largest volume first once the heightmap mean passes tau * box height
(late), or until it does (early).

Usage: easy_big_first.py FIRST LAST TAU[,TAU...] [late|early]  (easy training cases, seeds 700000 + i, as
easy_leftovers.py)
"""
import sys

import numpy as np

from packing_planner.evaluation.cases import load_set, prepare_case
from packing_planner.settings import load_config

from wrapped_episode import episode, start


class BigFirst:
    """Largest volume first past (late) or below (early) a fill of tau of the box height, else the inner order."""

    def __init__(self, inner, tau, height, early):
        self.inner, self.tau, self.height, self.early, self.name = inner, tau, height, early, inner.name

    def rank(self, state):
        if (float(np.mean(state.box_heightmap)) < self.tau * self.height) == self.early:
            return sorted(state.remaining, key=lambda o: (-o.volume, o.instance_id))
        return self.inner.rank(state)


if __name__ == "__main__":
    config = load_config(None)
    start(config)
    _, models = load_set(config, "easy", progress=False)
    taus = [float(t) for t in sys.argv[3].split(",")]
    early = len(sys.argv) > 4 and sys.argv[4] == "early"
    for index in range(int(sys.argv[1]), int(sys.argv[2])):
        case = prepare_case(config, models, 50, 700000 + index, split="train", progress=False)
        for tau in taus:
            plan = episode(config, case, "sp-pp", index,
                           wrap=lambda inner: BigFirst(inner, tau, config.box.height, early))
            m = plan.metrics
            print(f"seed {index} tau {tau} packed {m.packed:2d} C {m.compactness:.3f} P {m.pyramidality:.3f} "
                  f"S {m.stability:.3f} J {m.objective:.3f} lat {m.latency_s:.2f}", flush=True)
