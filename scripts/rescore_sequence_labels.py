"""Give bestfit labels another teacher setting: the same states, that teacher's scores (README, the learned manager).

A `bestfit` label stores, per state, minus the fit ratio of every slot the
teacher scored. A teacher with a tolerance (`heuristics.bestfit_tolerance`:
near-ties broken by mesh volume), a volume exponent
(`heuristics.bestfit_volume_exponent`: voids per unit of volume**p) or fewer
candidates (`heuristics.bestfit_candidates`: the first slots, which are in
bounding-box order) ranks the same ratios, so its scores at those states
follow exactly from the stored ratios and the objects' volumes; only which
states were visited comes from the teacher the labels were made with (as in
DAgger, the states of one policy labelled by another):

    .venv/bin/python scripts/rescore_sequence_labels.py out/manager_labels20 out/manager_labels20_tol10 \
        --tolerance 0.1

Every case*.npz under SOURCE (one key folder or their parent) is written
under TARGET with the same relative path; other arrays are unchanged.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "src" / package) for package in ("packing_sim", "packing_planner", "packing_msgs_py")]

from packing_planner.learning.label_shards import label_kind, shard_paths  # noqa: E402
from packing_planner.policies.sequence_teachers import tied_scores, weighted_ratio  # noqa: E402
from packing_planner.settings import load_config  # noqa: E402
from packing_sim.object_model import ObjectInstance, ObjectModel  # noqa: E402
from packing_sim.object_sets import load_pool  # noqa: E402


def rescored(arrays: dict[str, np.ndarray], models: dict[str, ObjectModel], tolerance: float,
             exponent: float = 1.0, candidates: int | None = None) -> np.ndarray:
    """The score array of one shard under `tolerance`, `exponent` and the first `candidates` slots (None: all);
    slots the teacher did not score stay -inf."""
    scores = arrays["score"].astype(np.float64).copy()
    if candidates is not None:
        scores[:, candidates:] = -np.inf
    for i, (names, scales, row) in enumerate(zip(arrays["object_name"], arrays["scale"], arrays["score"])):
        scored = [slot for slot in range(row.size)[:candidates] if names[slot] != "" and row[slot] > -np.inf]
        slot_volumes = {slot: ObjectInstance(0, models[str(names[slot])], float(scales[slot])).volume
                        for slot in scored}
        ratios = {slot: weighted_ratio(-float(row[slot]), slot_volumes[slot], exponent) for slot in scored}
        for slot, score in tied_scores(ratios, slot_volumes, tolerance).items():
            scores[i, slot] = score
    return scores.astype(arrays["score"].dtype)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", help="bestfit label folder (OUT/<key>) or its parent")
    parser.add_argument("target", help="folder for the rescored shards")
    parser.add_argument("--tolerance", type=float, default=0.0, help="heuristics.bestfit_tolerance to apply")
    parser.add_argument("--volume-exponent", type=float, default=1.0,
                        help="heuristics.bestfit_volume_exponent to apply (the labels' own must be 1)")
    parser.add_argument("--candidates", type=int, default=0,
                        help="heuristics.bestfit_candidates to apply: score only the first slots (0: as labelled)")
    parser.add_argument("--config", help="packing YAML the labels were made with (default: built-in)")
    args = parser.parse_args()
    if not args.tolerance >= 0:
        parser.error(f"--tolerance must be >= 0, got {args.tolerance}")
    if not 0.0 <= args.volume_exponent <= 1.0:
        parser.error(f"--volume-exponent must be in [0, 1], got {args.volume_exponent}")
    if args.candidates < 0:
        parser.error(f"--candidates must be >= 0, got {args.candidates}")
    pool = load_pool(load_config(args.config), progress=False)
    models = {model.name: model for model in pool.models}
    source = Path(args.source)
    paths = shard_paths(source)
    changed = states = 0
    for path in paths:
        with np.load(path) as data:
            arrays = {key: data[key] for key in data.files}
        if label_kind(arrays) != "manager":
            parser.error(f"{path} holds worker labels, not bestfit labels")
        before = arrays["score"]
        arrays["score"] = after = rescored(arrays, models, args.tolerance, args.volume_exponent,
                                           args.candidates or None)
        scored = np.isfinite(after).any(axis=1)
        changed += int(np.sum((np.argmax(before, axis=1) != np.argmax(after, axis=1)) & scored))
        states += int(scored.sum())
        out = Path(args.target) / path.relative_to(source)
        out.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(out, **arrays)
    print(f"{len(paths)} shards, {states} scored states: the best slot changed in {changed}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
