"""What volume+hm and sp-pp leave out on easy training cases: packed volume, top height, the objects left.

Usage: easy_leftovers.py FIRST LAST  (training-stream cases FIRST..LAST-1; the training seeds 700000 + i)
"""
import sys

from packing_planner.evaluation.cases import load_set, prepare_case
from packing_planner.settings import load_config

from wrapped_episode import episode, start

METHODS = ("volume+hm", "sp-pp")


def main(first: int, last: int) -> None:
    config = load_config(None)
    start(config)
    _, models = load_set(config, "easy", progress=False)
    area = config.box.length * config.box.width
    for index in range(first, last):
        case = prepare_case(config, models, 50, 700000 + index, split="train", progress=False)
        volume = {i.instance_id: i.volume for i in case}
        for method in METHODS:
            plan = episode(config, case, method, index)
            m = plan.metrics
            packed = {p.object_id for p in plan.placements}
            packed_volume = sum(volume[i] for i in packed)
            top = packed_volume / (area * m.compactness) if m.compactness else 0.0
            left = sorted((v for i, v in volume.items() if i not in packed), reverse=True)
            print(f"seed {index} {method:10s} packed {m.packed:2d} V {1e3 * packed_volume:6.2f} L  "
                  f"top {100 * top:5.1f} cm  C {m.compactness:.3f} P {m.pyramidality:.3f} S {m.stability:.3f} "
                  f"J {m.objective:.3f}  left {len(left)} ({1e3 * sum(left):.2f} L, largest "
                  f"{[round(1e3 * v, 2) for v in left[:4]]})", flush=True)


if __name__ == "__main__":
    main(int(sys.argv[1]), int(sys.argv[2]))
