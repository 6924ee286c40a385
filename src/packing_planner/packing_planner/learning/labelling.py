"""Teacher-labelled states for the learned worker and the learned manager, as resumable shards.

A teacher packs training cases (the training seed stream, never the
benchmark's test cases); every decision it makes becomes one labelled state.

- Worker labels (a physics-checked HM placement, see policies.physics_teachers):
  the box heightmap it saw, the object (model name, scale, instance id: its
  per-orientation heightmaps are recomputed from the pool when training), the
  candidates the teacher tried (orientation index, row, col) with its scores
  (higher is better, the teacher's choice highest), the one placed and the
  step's reward terms.
- Manager labels (a sequence teacher, see policies.sequence_teachers): the box
  heightmap, the top-K candidate objects in slot order (name, scale, instance
  id: their views are recomputed when training), the teacher's score per slot
  (-inf where it scored none), the slot packed and the step's reward terms.

With a visiting policy the visitor acts while the teacher scores every
state it reaches: DAgger's labels, states the student visits with the
teacher's scores. A visiting sequence policy (e.g. a learned manager) chooses
what is packed under a sequence teacher; a visiting placement policy (e.g.
the learned worker) places under a geometric placement teacher, which then
only ranks its candidates.

Which kind a teacher writes follows from the teacher. One shard per case,
OUT/<key>/case<NNNN>.npz, written atomically; the key hashes the config, the
set's models, items, base seed, the teacher and any visitor (with its
checkpoint's digest), so a rerun resumes and other
arguments never mix in.
"""
from __future__ import annotations

import multiprocessing
import os
import tempfile
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
from tqdm import tqdm

from packing_msgs_py.plan import PackingPlan
from packing_sim.core_share import share_cores, threads_per_worker
from packing_sim.mesh_cache import cache_key, write_json
from packing_sim.object_model import ObjectInstance, ObjectModel
from packing_sim.parent_watch import exit_with_parent
from packing_sim.simulator import PackingSimulator

from packing_planner.evaluation.cases import prepare_case
from packing_planner.evaluation.episode import PolicyPlacer, StepAction, case_heightmaps, run_episode
from packing_planner.evaluation.rewards import StepReward
from packing_planner.evaluation.shards import shard_inputs
from packing_planner.geometry.object_heightmaps import OrientedHeightmaps
from packing_planner.policies.base import (PlacementChoice, PlacementDecider, PlacementPolicy, PlacementTrials,
                                           SequencePolicy)
from packing_planner.policies.methods import PLACEMENTS, SEQUENCES, PolicyKind, make_method, method_parts, policy_factory
from packing_planner.policies.state import PackingState
from packing_planner.settings import PackingConfig

LABEL_FORMAT = 1  # bump when a shard's arrays change
WORKER, MANAGER = "worker", "manager"
_worker: dict[str, Any] = {}  # this worker process's config and simulator
_visitor_factories: dict[Visitor, Any] = {}  # this worker process's visitor policies, each loaded once


@dataclass
class WorkerRecorder:
    """run_episode observer: one labelled state per decision that has a candidate set.

    `taken` is the candidate actually placed (the highest-scored for a
    teacher; any of them for an exploring policy).
    """

    rows: list[dict[str, Any]] = field(default_factory=list)

    def __call__(self, state: PackingState, action: StepAction, reward: StepReward, next_state: PackingState) -> None:
        placement = action.decision.action
        if placement is None or placement.candidates is None or len(placement.candidates) == 0:
            return
        candidates = placement.candidates
        taken = np.flatnonzero((candidates.orientation_index == placement.orientation_index)
                               & (candidates.row == placement.row) & (candidates.col == placement.col))
        self.rows.append({
            "box_heightmap": state.box_heightmap.astype(np.float16),
            "object_name": action.instance.model.name,
            "scale": action.instance.scale,
            "instance_id": action.instance.instance_id,
            "orientation_index": candidates.orientation_index,
            "row": candidates.row,
            "col": candidates.col,
            "score": candidates.score,
            "taken": int(taken[0]) if taken.size else int(np.argmax(candidates.score)),
            "reward": (reward.d_compactness, reward.d_pyramidality, reward.stability, reward.d_objective),
        })


@dataclass
class SequenceRecorder:
    """run_episode observer: one labelled manager state per decision, with the sequence policy's slot scores."""

    teacher: Any  # a sequence teacher or learned manager: .scores maps instance id -> score of its last ranking
    rows: list[dict[str, Any]] = field(default_factory=list)

    def __call__(self, state: PackingState, action: StepAction, reward: StepReward, next_state: PackingState) -> None:
        slots = [candidate.instance for candidate in state.candidates]
        ids = [obj.instance_id for obj in slots]
        if action.instance.instance_id not in ids:
            return  # packed from outside the top K (every slot had no room): no label for the manager
        self.rows.append({
            "box_heightmap": state.box_heightmap.astype(np.float16),
            "object_name": [obj.model.name for obj in slots],
            "scale": [obj.scale for obj in slots],
            "instance_id": ids,
            "score": [self.teacher.scores.get(i, -np.inf) for i in ids],
            "chosen": ids.index(action.instance.instance_id),
            "reward": (reward.d_compactness, reward.d_pyramidality, reward.stability, reward.d_objective),
        })


@dataclass
class VisitedSequence:
    """Packs in the visitor's order while the teacher scores every state the visitor reaches (DAgger)."""

    teacher: Any  # a sequence teacher: .scores of its last ranking
    visitor: SequencePolicy

    @property
    def name(self) -> str:
        return self.visitor.name

    @property
    def scores(self) -> dict[int, float]:
        return self.teacher.scores

    def rank(self, state: PackingState) -> list[ObjectInstance]:
        self.teacher.rank(state)
        return self.visitor.rank(state)

    def rank_with_trials(
        self, state: PackingState, trials: PlacementTrials, placer: PlacementDecider
    ) -> list[ObjectInstance]:
        """As rank, for a teacher that checks objects in physics (the episode calls this one in-process)."""
        if hasattr(self.teacher, "rank_with_trials"):
            self.teacher.rank_with_trials(state, trials, placer)
        else:
            self.teacher.rank(state)
        return self.visitor.rank(state)


@dataclass
class VisitedPlacement:
    """Places where the visitor chooses while the teacher ranks its candidates in every state (DAgger).

    The choice carries the teacher's candidates and scores, so the state is
    labelled with them; `taken` marks the visitor's choice among them."""

    teacher: PlacementPolicy
    visitor: PlacementPolicy

    @property
    def name(self) -> str:
        return self.visitor.name

    def choose(self, box_heightmap: np.ndarray, maps: list[OrientedHeightmaps]) -> PlacementChoice | None:
        ranked = self.teacher.choose(box_heightmap, maps)
        choice = self.visitor.choose(box_heightmap, maps)
        if choice is None:
            return None
        return replace(choice, candidates=ranked.candidates if ranked is not None else None)  # None: no label


_ROLES = {"sequence": SEQUENCES, "placement": PLACEMENTS}


@dataclass(frozen=True)
class Visitor:
    """A policy (role "sequence" or "placement") that visits the states a teacher labels, and its checkpoint."""

    name: str
    checkpoint: str | None = None
    role: str = "sequence"

    @classmethod
    def resolve(cls, name: str, checkpoint: str | Path | None = None, role: str = "sequence") -> Visitor:
        """The visitor `name` with the checkpoint it would load (the shipped one by default), read once to check it."""
        factory = policy_factory(role, _ROLES[role], name, checkpoint)
        factory.load()  # CheckpointError naming the file: missing, unreadable or of the other role
        return cls(name, str(factory.checkpoint) if factory.checkpoint else None, role)

    def key(self) -> dict[str, str]:
        """What identifies this visitor in a shard key."""
        prefix = "visit" if self.role == "sequence" else "visit_placement"
        version = {f"{prefix}_version": _ROLES[self.role][self.name].version(self.checkpoint)} if self.checkpoint else {}
        return {prefix: self.name, **version}

    def around(self, sequence: Any, placement: PlacementPolicy, config: PackingConfig, seed: int
               ) -> tuple[Any, PlacementPolicy]:
        """The teacher's (sequence, placement) policies for one episode, this visitor wrapped around its role's."""
        if self not in _visitor_factories:
            _visitor_factories[self] = policy_factory(self.role, _ROLES[self.role], self.name, self.checkpoint)
        visitor = _visitor_factories[self](config, seed)
        if self.role == "sequence":
            return VisitedSequence(sequence, visitor), placement
        return sequence, VisitedPlacement(placement, visitor)


def _labels_candidates(kind: PolicyKind) -> bool:
    """A placement policy that keeps candidate scores to label: physics-tried ones or a geometric teacher's."""
    return kind.needs_simulator or kind.teacher


def teacher_role(teacher: str) -> str:
    """WORKER for a placement teacher (physics or hm-contact), MANAGER for a sequence teacher; ValueError otherwise."""
    sequence, placement = method_parts(teacher)
    if SEQUENCES[sequence].teacher:
        return MANAGER
    if _labels_candidates(PLACEMENTS[placement]):
        return WORKER
    placements = ", ".join(name for name, kind in PLACEMENTS.items() if _labels_candidates(kind))
    sequences = ", ".join(name for name, kind in SEQUENCES.items() if kind.teacher)
    raise ValueError(f"teacher {teacher!r} is no teacher: use SEQUENCE+PLACEMENT with PLACEMENT in {placements} "
                     f"(worker labels) or SEQUENCE in {sequences} (manager labels)")


def check_teacher(teacher: str, visitor: Visitor | None = None) -> None:
    """Fail before any work when `teacher` keeps no scores a student can learn from (or cannot score a visitor)."""
    role = teacher_role(teacher)
    if visitor is None:
        return
    if visitor.role == "sequence" and role != MANAGER:
        raise ValueError(f"a visiting sequence policy ({visitor.name!r}) needs a sequence teacher (manager labels); "
                         f"{teacher!r} is a placement teacher")
    if visitor.role == "placement":
        if role != WORKER:
            raise ValueError(f"a visiting placement policy ({visitor.name!r}) needs a placement teacher (worker "
                             f"labels); {teacher!r} is a sequence teacher")
        placement = method_parts(teacher)[1]
        if PLACEMENTS[placement].needs_simulator:
            raise ValueError(f"a visiting placement policy ({visitor.name!r}) needs a teacher that ranks without "
                             f"physics (hm-contact, hm-j); {placement!r} places by trying its candidates")


def label_inputs(config: PackingConfig, models: Sequence[ObjectModel], set_name: str, items: int, seed: int,
                 teacher: str, visitor: Visitor | None = None) -> dict[str, Any]:
    """What decides a shard's contents (hashed into the shard key)."""
    inputs = {**shard_inputs(config, models, set_name, items, seed), "teacher": teacher, "labels": LABEL_FORMAT}
    if teacher_role(teacher) == MANAGER:  # worker keys stay as they were
        inputs["role"] = MANAGER
    if visitor is not None:
        inputs |= visitor.key()
    return inputs


def shard_folder(out: str | Path, inputs: dict[str, Any]) -> Path:
    """OUT/<key>, with key.json recording the inputs."""
    folder = Path(out) / cache_key("labels", inputs)[:16]
    if not (folder / "key.json").exists():
        write_json(folder / "key.json", inputs)
    return folder


def write_shard(path: Path, rows: Sequence[dict[str, Any]], case_seed: int) -> None:
    """The case's labelled states as one npz, written atomically; candidate arrays padded with -1 / -inf."""
    width = max((len(r["score"]) for r in rows), default=0)

    def padded(key: str, fill: Any, dtype: Any) -> np.ndarray:
        out = np.full((len(rows), width), fill, dtype=dtype)
        for i, r in enumerate(rows):
            out[i, : len(r[key])] = r[key]
        return out

    arrays = {
        "box_heightmap": np.stack([r["box_heightmap"] for r in rows]) if rows else np.zeros((0, 0, 0), np.float16),
        "score": padded("score", -np.inf, np.float32),
        "reward": np.array([r["reward"] for r in rows], dtype=np.float32).reshape(len(rows), 4),
        "case_seed": np.array(case_seed),
    }
    if rows and "chosen" in rows[0]:  # manager labels: per slot
        arrays |= {
            "object_name": padded("object_name", "", object).astype(str),
            "scale": padded("scale", 0.0, np.float64),
            "instance_id": padded("instance_id", -1, np.int64),
            "chosen": np.array([r["chosen"] for r in rows], dtype=np.int64),
        }
    else:
        arrays |= {
            "object_name": np.array([r["object_name"] for r in rows], dtype=str),
            "scale": np.array([r["scale"] for r in rows], dtype=np.float64),
            "instance_id": np.array([r["instance_id"] for r in rows], dtype=np.int64),
            "orientation_index": padded("orientation_index", -1, np.int16),
            "row": padded("row", -1, np.int16),
            "col": padded("col", -1, np.int16),
            "taken": np.array([r["taken"] for r in rows], dtype=np.int64),
        }
    save_arrays(path, arrays)


def save_arrays(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """A compressed npz written atomically: a stopped run never leaves half a shard."""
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


def init_worker(config: PackingConfig, threads: int | None = None) -> None:
    """A labelling worker process: its share of the cores, the config and its own simulator."""
    exit_with_parent()
    share_cores(threads)
    _worker["config"] = config
    _worker["simulator"] = PackingSimulator(config.box, config.sim)


def worker_setup() -> tuple[PackingConfig, PackingSimulator]:
    """This labelling worker's config and simulator (init_worker's)."""
    return _worker["config"], _worker["simulator"]


def _case_task(compute: Callable[..., Any], config: PackingConfig, case: list[ObjectInstance], case_seed: int,
               *args: Any) -> Any:
    """One case in a worker process (local or a Ray task): `compute`'s result, which the driver writes."""
    if _worker.get("config") != config:
        init_worker(config)
    return compute(case, case_seed, *args)


def label_cases(config: PackingConfig, models: Sequence[ObjectModel], items: int, seed: int,
                paths: dict[int, Path], compute: Callable[..., Any], args: tuple,
                write: Callable[[Path, Any, int], None], desc: str, workers: int = 1, progress: bool = True,
                backend: str = "local", ray_address: str | None = None) -> None:
    """`write(paths[case], compute(instances, seed + case, *args), seed + case)` for every case whose shard is
    missing: `compute` (a module-level function) runs in worker processes (worker_setup() gives its config and
    simulator) or as Ray tasks (evaluation.ray_backend), `write` here, as each case finishes."""
    pending = [case for case, path in paths.items() if not path.exists()]

    def instances(case: int) -> list[ObjectInstance]:
        return prepare_case(config, models, items, seed + case, split="train", progress=False)

    with tqdm(total=len(paths), initial=len(paths) - len(pending), desc=desc, unit="case",
              disable=not progress) as bar:
        def finished(case: int, result: Any) -> None:
            write(paths[case], result, seed + case)
            bar.update()

        if pending and backend == "ray":
            from packing_planner.evaluation.ray_backend import map_on_ray

            jobs = {case: (compute, config, instances(case), seed + case, *args) for case in pending}
            map_on_ray(_case_task, jobs, finished, ray_address)
        elif pending:
            count = max(1, min(workers, len(pending)))
            context = multiprocessing.get_context("spawn")  # never fork this process's threads (evaluation.benchmark)
            with ProcessPoolExecutor(count, mp_context=context, initializer=init_worker,
                                     initargs=(config, threads_per_worker(count))) as pool:
                futures = {}
                for case in pending:  # prepared one at a time, so the workers start on the first at once
                    futures[pool.submit(_case_task, compute, config, instances(case), seed + case, *args)] = case
                for future in as_completed(futures):
                    finished(futures[future], future.result())


def _label_rows(case: list[ObjectInstance], case_seed: int, teacher: str, set_name: str,
                visitor: Visitor | None = None) -> list[dict[str, Any]]:
    """Pack one case with the teacher (or the visitor, the teacher scoring) in this worker's simulator."""
    config, simulator = worker_setup()
    heightmaps, _ = case_heightmaps(case, config)
    sequence, policy = make_method(teacher, config, seed=case_seed)
    if visitor is not None:
        sequence, policy = visitor.around(sequence, policy, config, case_seed)
    recorder = SequenceRecorder(sequence) if teacher_role(teacher) == MANAGER else WorkerRecorder()
    simulator.reset()
    placer = PolicyPlacer(policy, heightmaps, config.box.pixel_size, trials=simulator)
    plan = PackingPlan(method=teacher, set_name=set_name, seed=case_seed, items=len(case))
    run_episode(case, sequence, placer, simulator, config, plan, observer=recorder)
    return recorder.rows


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
    backend: str = "local",
    ray_address: str | None = None,
    visitor: Visitor | None = None,
) -> dict[str, Any]:
    """Label `cases` training cases (seeds seed..seed+cases-1 of the training stream); skips finished shards.

    `backend` "ray": the cases are Ray tasks (see evaluation.ray_backend), their shards written here.
    `visitor`: a sequence (placement) policy that packs (places) while the teacher scores its states."""
    check_teacher(teacher, visitor)
    folder = shard_folder(out, label_inputs(config, models, set_name, items, seed, teacher, visitor))
    paths = {case: folder / f"case{case:04d}.npz" for case in range(cases)}
    label_cases(config, models, items, seed, paths, _label_rows, (teacher, set_name, visitor), write_shard,
                "labelled cases", workers, progress, backend, ray_address)
    states = sum(int(np.load(path)["reward"].shape[0]) for path in paths.values())
    return {"folder": str(folder), "cases": cases, "states": states, "teacher": teacher,
            "visit": visitor.name if visitor else None}
