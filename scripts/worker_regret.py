"""How much of its teacher's choice does a distilled worker take? (README, the learned worker)

On the validation states of a stage-1 run (the states of the last `validation_cases` training case
seeds, as `packing train worker` holds them out), the teacher's score of the student's pick (U-Net
plus rank prior) against the best tried candidate's, beside HM's first candidate's: the regret in the
teacher's units, a finer measure than the agreement `packing train worker` logs when many candidates
score nearly alike:

    .venv/bin/python scripts/worker_regret.py out/train_worker/checkpoint.pt --config config/collision_objects.yaml
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "src" / package) for package in ("packing_sim", "packing_planner", "packing_msgs_py")]

from packing_planner.learning.training_io import read_checkpoint  # noqa: E402
from packing_planner.learning.distillation import prior_scores, split_states  # noqa: E402
from packing_planner.learning.label_shards import shard_paths  # noqa: E402
from packing_planner.learning.learned_placement import load_worker  # noqa: E402
from packing_planner.learning.worker_data import LabelledStates  # noqa: E402
from packing_planner.settings import load_config  # noqa: E402
from packing_sim.object_sets import load_pool  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", help="a `packing train worker` checkpoint.pt")
    parser.add_argument("--config", help="the packing YAML the labels were made with")
    args = parser.parse_args()
    worker = load_worker(Path(args.checkpoint))
    train = read_checkpoint(Path(args.checkpoint), "worker")["train_config"]
    config = load_config(args.config)
    states = LabelledStates(shard_paths(train["labels"]), config, load_pool(config).models, worker.factor,
                            float(train["temperature"]))
    _train, validation = split_states(states, int(train["validation_cases"]))
    student, first, picks = [], [], []
    for index in validation:
        scores = states.teacher_scores(index)
        with torch.inference_mode():
            logits = prior_scores(worker.net, [states.sample(index)], worker.rank_prior)[0].float().numpy()
        picks.append(int(np.argmax(logits)))
        student.append(scores.max() - scores[picks[-1]])
        first.append(scores.max() - scores[0])
    student, first = np.array(student), np.array(first)
    print(f"{len(validation)} validation states: mean regret {student.mean():.3f} (student) against {first.mean():.3f} "
          f"(HM's first); no regret in {np.mean(student < 1e-3):.3f} against {np.mean(first < 1e-3):.3f}; "
          f"the student takes HM's first in {np.mean(np.array(picks) == 0):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
