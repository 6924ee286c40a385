"""Experiment (tried, not kept): sp-pp keeping room for the largest waiting objects.

The learned order's first object with a legal placement is placed on a copy of the box heightmap (the
episode's own placement of it); if one of the RESERVE largest remaining objects (by mesh volume, larger
than it) fits now (HM's coarse legality) but would not after it, that object is packed first instead.
The easy-J diagnosis (docs/learned_manager.md) found sp-pp leaving out the largest objects of a case.

Usage: easy_reserve.py FIRST LAST [RESERVE]  (easy training cases 500000 + i, the benchmark's seed-500000
cases; docs/results/easy_diagnosis/reserve_train_0-3.txt)
"""
import sys

import numpy as np

from packing_planner.evaluation.cases import load_set, prepare_case
from packing_planner.geometry.box_heightmap import place_on_heightmap
from packing_planner.geometry.pooling import downsample_max
from packing_planner.geometry.landing import landing_height_map, legal_mask
from packing_planner.policies.placement import hm_factor
from packing_planner.settings import load_config

from wrapped_episode import episode, start


def fits(box_heightmap, heightmaps, factor, box_height):
    """Whether some orientation has a legal position on HM's coarse grid."""
    coarse = downsample_max(box_heightmap, factor)
    return any(legal_mask(landing_height_map(coarse, o.pooled(factor).levels), o.height, box_height).any()
               for o in heightmaps)


class Reserve:
    """The inner order, or the largest reserved object its first choice would shut out, first."""

    def __init__(self, inner, config, reserve):
        self.inner, self.config, self.reserve, self.name = inner, config, reserve, inner.name
        self.factor = hm_factor(config.box, config.heuristics.hm_resolution)
        self.no_room = set()  # ids that fit nowhere any more (heights only grow)

    def rank_with_trials(self, state, trials, placer):  # in-process only: given the episode's placements
        ranked = self.inner.rank(state)
        maps, box = state.heightmaps, self.config.box
        first, decision = next(((obj, d) for obj in ranked if (d := placer.decide(state.box_heightmap, obj))),
                               (None, None))
        if first is None:
            return ranked
        reserved = []
        for obj in sorted((o for o in state.remaining if o.volume > first.volume and o.instance_id not in self.no_room),
                          key=lambda o: (-o.volume, o.instance_id)):
            if len(reserved) == self.reserve:
                break
            if fits(state.box_heightmap, maps[obj.instance_id], self.factor, box.height):
                reserved.append(obj)
            else:
                self.no_room.add(obj.instance_id)
        oriented = next(o for o in maps[first.instance_id] if o.orientation.index == decision.orientation_index)
        after = place_on_heightmap(state.box_heightmap, oriented, decision.action.row, decision.action.col,
                                   decision.top_height - oriented.height)
        for obj in reserved:
            if not fits(after, maps[obj.instance_id], self.factor, box.height) \
                    and placer.decide(state.box_heightmap, obj) is not None:
                print(f"  fill {float(np.mean(state.box_heightmap)) / box.height:.2f}: {obj.model.name} "
                      f"({1e3 * obj.volume:.2f} L) before {first.model.name} ({1e3 * first.volume:.2f} L)", flush=True)
                return [obj] + [o for o in ranked if o is not obj]
        return ranked


if __name__ == "__main__":
    first_case, last_case = int(sys.argv[1]), int(sys.argv[2])
    reserve = int(sys.argv[3]) if len(sys.argv) > 3 else 1
    config = load_config(None)
    start(config)
    _, models = load_set(config, "easy", progress=False)
    for index in range(first_case, last_case):
        seed = 500000 + index
        case = prepare_case(config, models, 50, seed, split="train", progress=False)
        for name, wrap in (("sp-pp", None), (f"sp-pp reserve {reserve}", lambda inner: Reserve(inner, config, reserve))):
            m = episode(config, case, "sp-pp", seed, wrap=wrap).metrics
            print(f"case {index} {name:18s} packed {m.packed:2d} C {m.compactness:.3f} P {m.pyramidality:.3f} "
                  f"S {m.stability:.3f} J {m.objective:.3f}", flush=True)
