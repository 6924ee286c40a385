"""Teacher-labelled placement states for the learned worker, as resumable shards.

A teacher (a physics-checked HM, see policies.physics_teachers) packs training
cases (the training seed stream, never the benchmark's test cases); every
decision it makes becomes one labelled state: the box heightmap it saw, the
object (model name, scale, instance id: its per-orientation heightmaps are
recomputed from the pool when training), the candidates the teacher tried
(orientation index, row, col) with its scores (higher is better, the teacher's
choice highest) and the step's reward terms. One shard per case,
OUT/<key>/case<NNNN>.npz, written atomically; the key hashes the config, the
set's models, items, base seed and the teacher, so a rerun resumes and other
arguments never mix in.
"""
from __future__ import annotations

import multiprocessing
import os
import tempfile
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from tqdm import tqdm

from packing_msgs_py.plan import PackingPlan
from packing_sim.mesh_cache import cache_key, write_json
from packing_sim.object_model import ObjectInstance, ObjectModel
from packing_sim.simulator import PackingSimulator

from packing_planner.evaluation.cases import prepare_case
from packing_planner.evaluation.episode import PolicyPlacer, StepAction, case_heightmaps, run_episode
from packing_planner.evaluation.rewards import StepReward
from packing_planner.evaluation.shards import shard_inputs
from packing_planner.policies.methods import PLACEMENTS, make_method, method_parts
from packing_planner.policies.state import PackingState
from packing_planner.settings import PackingConfig

LABEL_FORMAT = 1  # bump when a shard's arrays change
_worker: dict[str, Any] = {}


@dataclass
class _Recorder:
    """run_episode observer: one labelled state per decision that has a candidate set."""

    rows: list[dict[str, Any]] = field(default_factory=list)

    def __call__(self, state: PackingState, action: StepAction, reward: StepReward, next_state: PackingState) -> None:
        placement = action.decision.action
        if placement is None or placement.candidates is None:
            return
        candidates = placement.candidates
        self.rows.append({
            "box_heightmap": state.box_heightmap.astype(np.float16),
            "object_name": action.instance.model.name,
            "scale": action.instance.scale,
            "instance_id": action.instance.instance_id,
            "orientation_index": candidates.orientation_index,
            "row": candidates.row,
            "col": candidates.col,
            "score": candidates.score,
            "reward": (reward.d_compactness, reward.d_pyramidality, reward.stability, reward.d_objective),
        })


def check_teacher(teacher: str) -> None:
    """Fail before any work when `teacher` is not a method whose placement keeps candidates it tried in physics."""
    _, placement = method_parts(teacher)
    if not PLACEMENTS[placement].needs_simulator:
        teachers = ", ".join(name for name, kind in PLACEMENTS.items() if kind.needs_simulator)
        raise ValueError(f"teacher {teacher!r} is no physics teacher; use SEQUENCE+PLACEMENT with PLACEMENT in {teachers}")


def label_inputs(config: PackingConfig, models: Sequence[ObjectModel], set_name: str, items: int, seed: int,
                 teacher: str) -> dict[str, Any]:
    """What decides a shard's contents (hashed into the shard key)."""
    return {**shard_inputs(config, models, set_name, items, seed), "teacher": teacher, "labels": LABEL_FORMAT}


def shard_folder(out: str | Path, inputs: dict[str, Any]) -> Path:
    """OUT/<key>, with key.json recording the inputs."""
    folder = Path(out) / cache_key("labels", inputs)[:16]
    if not (folder / "key.json").exists():
        write_json(folder / "key.json", inputs)
    return folder


def write_shard(path: Path, rows: Sequence[dict[str, Any]], case_seed: int) -> None:
    """The case's labelled states as one npz, written atomically; candidate arrays padded with -1 / -inf."""
    width = max((len(r["score"]) for r in rows), default=0)

    def padded(key: str, fill: float, dtype: Any) -> np.ndarray:
        out = np.full((len(rows), width), fill, dtype=dtype)
        for i, r in enumerate(rows):
            out[i, : len(r[key])] = r[key]
        return out

    arrays = {
        "box_heightmap": np.stack([r["box_heightmap"] for r in rows]) if rows else np.zeros((0, 0, 0), np.float16),
        "object_name": np.array([r["object_name"] for r in rows], dtype=str),
        "scale": np.array([r["scale"] for r in rows], dtype=np.float64),
        "instance_id": np.array([r["instance_id"] for r in rows], dtype=np.int64),
        "orientation_index": padded("orientation_index", -1, np.int16),
        "row": padded("row", -1, np.int16),
        "col": padded("col", -1, np.int16),
        "score": padded("score", -np.inf, np.float32),
        "reward": np.array([r["reward"] for r in rows], dtype=np.float32).reshape(len(rows), 4),
        "case_seed": np.array(case_seed),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=path.parent, suffix=".npz.tmp")
    os.close(handle)
    try:
        with open(temporary, "wb") as stream:
            np.savez_compressed(stream, **arrays)
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.remove(temporary)


def _init_worker(config: PackingConfig) -> None:
    _worker["config"] = config
    _worker["simulator"] = PackingSimulator(config.box, config.sim)


def _label_case(case: list[ObjectInstance], case_seed: int, teacher: str, set_name: str, path: Path) -> int:
    """Pack one case with the teacher, recording its decisions into the shard at `path`; the state count."""
    config: PackingConfig = _worker["config"]
    simulator: PackingSimulator = _worker["simulator"]
    heightmaps, _ = case_heightmaps(case, config)
    sequence, policy = make_method(teacher, config, seed=case_seed)
    recorder = _Recorder()
    simulator.reset()
    placer = PolicyPlacer(policy, heightmaps, config.box.pixel_size, trials=simulator)
    plan = PackingPlan(method=teacher, set_name=set_name, seed=case_seed, items=len(case))
    run_episode(case, sequence, placer, simulator, config, plan, observer=recorder)
    write_shard(path, recorder.rows, case_seed)
    return len(recorder.rows)


def run_labelling(
    config: PackingConfig,
    models: Sequence[ObjectModel],
    set_name: str,
    cases: int,
    items: int,
    seed: int,
    teacher: str,
    out: str | Path,
    workers: int = 1,
    progress: bool = True,
) -> dict[str, Any]:
    """Label `cases` training cases (seeds seed..seed+cases-1 of the training stream); skips finished shards."""
    check_teacher(teacher)
    folder = shard_folder(out, label_inputs(config, models, set_name, items, seed, teacher))
    paths = {case: folder / f"case{case:04d}.npz" for case in range(cases)}
    pending = [case for case, path in paths.items() if not path.exists()]
    context = multiprocessing.get_context("spawn")  # never fork this process's threads (see evaluation.benchmark)
    with tqdm(total=cases, initial=cases - len(pending), desc="labelled cases", unit="case",
              disable=not progress) as bar:
        if pending:
            with ProcessPoolExecutor(max(1, min(workers, len(pending))), mp_context=context,
                                     initializer=_init_worker, initargs=(config,)) as pool:
                futures = []
                for case in pending:  # prepared one at a time, so the workers start on the first at once
                    instances = prepare_case(config, models, items, seed + case, split="train", progress=False)
                    futures.append(pool.submit(_label_case, instances, seed + case, teacher, set_name, paths[case]))
                for future in as_completed(futures):
                    future.result()
                    bar.update()
    states = sum(int(np.load(path)["scale"].size) for path in paths.values())
    return {"folder": str(folder), "cases": cases, "states": states, "teacher": teacher}
