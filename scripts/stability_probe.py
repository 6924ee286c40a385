"""How well does heightmap geometry predict whether a placement settles stable? (README, the learned worker)

Reads worker label shards of a physics teacher (`packing label --teacher bbox+hm-settled`: every tried
candidate has its settled-stable flag), computes per candidate geometric features of the placement at
full resolution (landing height, object size, gaps under the footprint, contact shares and the centre
of mass's margin inside the contacts' convex hull at 2 / 5 / 10 mm, gap under the centre of mass,
neighbourhood height, HM rank) and cross-validates a gradient-boosted classifier, split by case,
beside the object's identity alone (each candidate predicted by its object's majority verdict in the
other folds):

    .venv/bin/python -m pip install scikit-learn   # the probe's only extra dependency
    .venv/bin/python scripts/stability_probe.py out/labels-col --config config/collision_geometry.yaml

The config must be the one the labels were made with (the object heightmaps follow
`heightmaps.object_geometry`).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull, QhullError

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "src" / package) for package in ("packing_sim", "packing_planner", "packing_msgs_py")]

from packing_planner.geometry.landing import footprint_corner  # noqa: E402
from packing_planner.geometry.object_heightmaps import OrientedHeightmaps  # noqa: E402
from packing_planner.learning.label_shards import shard_paths  # noqa: E402
from packing_planner.learning.worker_data import LabelledStates  # noqa: E402
from packing_planner.policies.physics_teachers import UNSTABLE_PENALTY  # noqa: E402
from packing_planner.settings import load_config  # noqa: E402
from packing_sim.object_sets import load_pool  # noqa: E402

CONTACT_TOLERANCES = (0.002, 0.005, 0.01)  # m
NO_SUPPORT = -0.05  # margin (m) when the contacts span no polygon


def support_margin(contacts: np.ndarray, com: np.ndarray) -> float:
    """Signed distance (pixels) of the centre of mass inside the contacts' convex hull (negative: outside)."""
    if len(contacts) < 3:
        return NO_SUPPORT
    try:
        hull = ConvexHull(contacts)
    except QhullError:  # collinear contacts
        return NO_SUPPORT
    return float(-(hull.equations[:, :2] @ com + hull.equations[:, 2]).max())


def candidate_features(box: np.ndarray, hm: OrientedHeightmaps, row: int, col: int, rank: int,
                       pixel_size: float) -> list[float]:
    """The probe's features of one placement (footprint centred at (row, col), box resolution)."""
    rows, cols = hm.bottom.shape
    top, left = footprint_corner(row, col, (rows, cols))
    window = box[top: top + rows, left: left + cols]
    foot = hm.footprint
    z = float(np.max(window[foot] - hm.bottom[foot]))
    gap = np.where(foot, z + hm.bottom - window, np.inf)
    com = hm.com_offset[:2] / pixel_size
    features = [z, hm.height, foot.sum() * pixel_size**2, float(hm.com_offset[2]), rank,
                float(gap[foot].mean()), float(gap[foot].max()), float((window[foot] <= 1e-3).mean())]
    for tolerance in CONTACT_TOLERANCES:
        contacts = np.argwhere(gap <= tolerance) + 0.5
        features += [len(contacts) / foot.sum(), support_margin(contacts, com) * pixel_size]
    under = gap[min(rows - 1, int(com[0])), min(cols - 1, int(com[1]))]
    around = box[max(0, top - 5): row + rows, max(0, left - 5): col + cols]
    return features + [float(under) if np.isfinite(under) else 0.1, float(around.max()) - z - hm.height]


def identity_accuracy(stable: np.ndarray, names: np.ndarray, groups: np.ndarray) -> float:
    """Accuracy of predicting each candidate by its object's majority verdict in the other folds (by case)."""
    from sklearn.model_selection import GroupKFold

    right = 0
    for train, test in GroupKFold(5).split(stable, groups=groups):
        overall = stable[train].mean() >= 0.5
        verdict = {name: stable[train][names[train] == name].mean() >= 0.5 for name in set(names[train])}
        right += sum(verdict.get(name, overall) == flag for name, flag in zip(names[test], stable[test]))
    return right / stable.size


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("labels", help="label folder (OUT/<key>) or its parent")
    parser.add_argument("--config", help="the packing YAML the labels were made with")
    parser.add_argument("--cases", type=int, default=0, help="use the first this many shards (0: all)")
    args = parser.parse_args()
    from sklearn.ensemble import HistGradientBoostingClassifier
    from sklearn.model_selection import GroupKFold, cross_val_predict

    config = load_config(args.config)
    paths = shard_paths(args.labels)[: args.cases or None]
    states = LabelledStates([], config, load_pool(config).models, factor=1, temperature=1.0)  # its heightmaps only
    features, stable, groups, names = [], [], [], []
    for path in paths:
        with np.load(path) as shard:
            for i in range(shard["scale"].size):
                box = shard["box_heightmap"][i].astype(np.float32)
                by_index = {hm.orientation.index: hm for hm in
                            states.object_heightmaps(str(shard["object_name"][i]), float(shard["scale"][i]))}
                tried = np.isfinite(shard["score"][i])
                candidates = zip(shard["orientation_index"][i][tried], shard["row"][i][tried],
                                 shard["col"][i][tried], shard["score"][i][tried])
                for rank, (k, row, col, score) in enumerate(candidates):
                    features.append(candidate_features(box, by_index[int(k)], int(row), int(col), rank,
                                                       config.box.pixel_size))
                    stable.append(score > -UNSTABLE_PENALTY / 2)
                    groups.append(int(shard["case_seed"]))
                    names.append(str(shard["object_name"][i]))
    x, y = np.array(features), np.array(stable, dtype=bool)
    model = HistGradientBoostingClassifier(max_iter=300, learning_rate=0.05, random_state=0)
    predicted = cross_val_predict(model, x, y, groups=np.array(groups), cv=GroupKFold(5), method="predict_proba")
    accuracy = float(((predicted[:, 1] > 0.5) == y).mean())
    print(f"{len(paths)} cases, {len(y)} candidates, {y.mean():.3f} stable; gradient-boosted accuracy "
          f"{accuracy:.3f} (5 folds by case) against {max(y.mean(), 1 - y.mean()):.3f} for the majority class, "
          f"{identity_accuracy(y, np.array(names), np.array(groups)):.3f} for the object's identity")
    return 0


if __name__ == "__main__":
    sys.exit(main())
