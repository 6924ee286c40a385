"""The stability critic's labels: physics outcomes of the placements a method would make, as resumable shards.

A method (`sp+pp` by default) packs training cases. In every state the first
`checks` objects of its sequence policy's ranking that have a legal placement
each have that placement (the episode's placement policy's) tried in physics
(PackingSimulator.try_place: settle, scan, undo); each try is one label: the
placement's planes (stability_inputs) at the critic's working resolution and
whether it settled stable. The episode then packs as `sp-check` would (the
first of them that settled stable, else the ranking's own first), so the
states are those of a checked order, the order the critic stands in for.

One shard per case, OUT/<key>/case<NNNN>.npz: planes (n, C, m, m) float16,
stable (n,) bool, rank (n,) (the try's position among the state's tries),
case_seed; the key hashes what labelling's does, the method, its checkpoints'
digests, `checks` and the working factor, so a rerun resumes.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from packing_msgs_py.plan import PackingPlan
from packing_sim.object_model import ObjectInstance, ObjectModel

from packing_planner.evaluation.episode import PolicyPlacer, case_heightmaps, policy_geometry, run_episode
from packing_planner.evaluation.shards import shard_inputs
from packing_planner.learning.labelling import label_cases, save_arrays, shard_folder, worker_setup
from packing_planner.learning.stability_inputs import CHANNELS, decision_planes
from packing_planner.policies.base import PlacementDecider, PlacementTrials, SequencePolicy
from packing_planner.policies.methods import make_method, method_factories, method_parts
from packing_planner.policies.physics_teachers import try_pose
from packing_planner.policies.sequence_teachers import HeightmapLookup, checked_ranking
from packing_planner.policies.state import PackingState
from packing_planner.settings import PackingConfig

STABILITY_LABELS = 1  # bump when a shard's arrays change


class TriedSequence:
    """A sequence policy's ranking with its first `checks` legal objects tried in physics, every try recorded."""

    def __init__(self, inner: SequencePolicy, config: PackingConfig, checks: int, factor: int) -> None:
        if checks < 1:
            raise ValueError(f"checks must be at least 1, got {checks}")
        self.inner, self.checks, self.factor, self._config = inner, checks, factor, config
        self.name = f"{inner.name}-tried"
        self._lookup = HeightmapLookup(config)
        self.rows: list[tuple[np.ndarray, bool, int]] = []  # (planes float16, stable, try's position)

    def rank(self, state: PackingState) -> list[ObjectInstance]:
        raise TypeError(f"sequence policy {self.name!r} tries objects in the simulator: use rank_with_trials")

    def rank_with_trials(self, state: PackingState, trials: PlacementTrials, placer: PlacementDecider
                         ) -> list[ObjectInstance]:
        ranked = self.inner.rank(state)
        first_stable, unstable, tries = None, [], 0
        for instance in ranked:
            if tries == self.checks:
                break
            decision = placer.decide(state.box_heightmap, instance)
            if decision is None:
                continue
            trial = try_pose(trials, instance, decision.position, decision.quaternion)
            stable = trial is not None and bool(trial[0].stable)
            planes = decision_planes(state, instance, decision, decision.orientation_index, self._lookup,
                                     self._config, self.factor)
            self.rows.append((planes.astype(np.float16), stable, tries))
            tries += 1
            if first_stable is None:
                if stable:
                    first_stable = instance
                else:
                    unstable.append(instance.instance_id)
        return checked_ranking(ranked, first_stable, unstable)


def label_key(config: PackingConfig, models: Sequence[ObjectModel], set_name: str, items: int, seed: int,
              method: str, checks: int, factor: int) -> dict[str, Any]:
    """What decides a shard's contents (hashed into the shard key): the cases, the method and its checkpoints."""
    digests = {}
    for role, factory in zip(("sequence", "placement"), method_factories(method)):
        if factory.checkpoint:
            digests[f"{role}_version"] = factory.kind.version(factory.checkpoint)
    return {**shard_inputs(config, models, set_name, items, seed), "stability_of": method, "checks": checks,
            "factor": factor, "labels": STABILITY_LABELS, **digests}


def _label_arrays(case: list[ObjectInstance], case_seed: int, set_name: str, method: str, checks: int,
                  factor: int) -> dict[str, np.ndarray]:
    """Pack one case with `method`, its first `checks` objects tried in every state; the shard's arrays."""
    config, simulator = worker_setup()
    sequence, placement = make_method(method, config, seed=case_seed)
    tried = TriedSequence(sequence, config, checks, factor)
    heightmaps, _ = case_heightmaps(case, config, policy_geometry(placement, config))
    simulator.reset()
    placer = PolicyPlacer(placement, heightmaps, config.box.pixel_size, trials=simulator)
    run_episode(case, tried, placer, simulator, config, PackingPlan(method, set_name, case_seed, len(case)))
    shape = (0, len(CHANNELS), 0, 0)
    return {
        "planes": np.stack([row[0] for row in tried.rows]) if tried.rows else np.zeros(shape, np.float16),
        "stable": np.array([row[1] for row in tried.rows], dtype=bool),
        "rank": np.array([row[2] for row in tried.rows], dtype=np.int16),
        "case_seed": np.array(case_seed),
    }


def run_stability_labelling(config: PackingConfig, models: Sequence[ObjectModel], set_name: str, cases: int,
                            items: int, seed: int, method: str, out: str | Path, checks: int = 5, factor: int = 2,
                            workers: int = 1, progress: bool = True, backend: str = "local",
                            ray_address: str | None = None) -> dict[str, Any]:
    """Label `cases` training cases (seeds seed..seed+cases-1 of the training stream); skips finished shards.
    `backend` "ray": the cases are Ray tasks, their shards written here (as run_labelling)."""
    sequence, _placement = method_parts(method)
    if sequence.endswith("-check"):
        raise ValueError(f"method {method!r}: give the unchecked order whose placements are tried (e.g. sp+pp); "
                         "the labelling checks them itself")
    folder = shard_folder(out, label_key(config, models, set_name, items, seed, method, checks, factor))
    paths = {case: folder / f"case{case:04d}.npz" for case in range(cases)}
    label_cases(config, models, items, seed, paths, _label_arrays, (set_name, method, checks, factor),
                lambda path, arrays, _seed: save_arrays(path, arrays), "stability-labelled cases", workers,
                progress, backend, ray_address)
    labels = [np.load(path)["stable"] for path in paths.values()]
    stable = int(sum(int(x.sum()) for x in labels))
    total = int(sum(x.size for x in labels))
    return {"folder": str(folder), "cases": cases, "labels": total, "stable": stable, "method": method}
