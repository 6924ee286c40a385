"""The paper's comparison (Tables IV/V): several methods on the same seeded cases.

The work is split into units, one (case, method) each, run in worker processes
(each with its own PyBullet simulator) that are spawned: never forked from this
process, whose threads (landing's pool, tqdm) a fork could not use, and
importing this process's code (its sys.path; Python 3.11's fork server imports
its preloaded modules from the default path, e.g. an installed copy). A worker
keeps the heightmaps of its last case and gets that case's units first, so a
case's heightmaps are computed about once. With `out`, every
finished unit is a shard file (see shards.py) and a rerun with the same
arguments runs only the missing units; cases whose units are all done are not
even prepared. Results: mean and 95 % t-interval per metric and, with a
baseline, of the paired per-case differences from it.
"""
from __future__ import annotations

import logging
import multiprocessing
import time
from collections import Counter
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Sequence

from tqdm import tqdm

from packing_msgs_py.plan import PackingPlan
from packing_sim.config import config_to_dict
from packing_planner.settings import PackingConfig
from packing_sim.object_model import ObjectInstance, ObjectModel
from packing_sim.core_share import share_cores, threads_per_worker
from packing_sim.parent_watch import exit_with_parent
from packing_sim.simulator import PackingSimulator

from packing_planner.evaluation.cases import prepare_case
from packing_planner.evaluation.episode import PolicyPlacer, case_heightmaps, policy_geometry, run_episode
from packing_planner.evaluation.machine import machine_signature
from packing_planner.evaluation.shards import ShardStore, shard_inputs
from packing_planner.evaluation.statistics import paired_differences, summarize
from packing_planner.policies.methods import PLACEMENTS, SEQUENCES, make_method, method_factories, method_parts

LOG = logging.getLogger(__name__)

WORKER_START_METHOD = "spawn"  # see the module docstring
BACKENDS = ("local", "ray")  # where units run: local worker processes, or a Ray cluster (ray_backend.py)


@dataclass(frozen=True)
class Unit:
    """One method on one case: the benchmark's unit of work (and of its shards)."""

    case: int  # index in the run, 0..cases-1
    seed: int  # the case's seed: base seed + case
    method: str


_worker: dict[str, Any] = {}


def _init_worker(config: PackingConfig, worker_checkpoint: str | None = None,
                 manager_checkpoint: str | None = None, threads: int | None = None) -> None:
    exit_with_parent()
    share_cores(threads)
    _worker["config"] = config
    _worker["checkpoints"] = (manager_checkpoint, worker_checkpoint)
    _worker["simulator"] = PackingSimulator(config.box, config.sim)
    _worker["heightmaps"] = {}  # object geometry -> (case key, maps, seconds) of the last case seen


def _heightmaps_of(unit: Unit, case: list[ObjectInstance], geometry: str) -> tuple[dict, float]:
    """The case's per-orientation heightmaps of `geometry`, computed once per case in this worker.

    Keyed by the case's content, not its index: a Ray worker outlives one benchmark run.
    """
    key = (unit.seed, tuple((i.instance_id, i.model.name, i.scale) for i in case))
    cached_key, maps, seconds = _worker["heightmaps"].get(geometry, (None, {}, 0.0))
    if cached_key != key:
        maps, seconds = case_heightmaps(case, _worker["config"], geometry)
        _worker["heightmaps"][geometry] = (key, maps, seconds)
    return maps, seconds


def _run_unit(unit: Unit, case: list[ObjectInstance], set_name: str, store: ShardStore | None) -> dict[str, Any]:
    """One method on one case in this worker's simulator; its row, also saved as a shard."""
    config: PackingConfig = _worker["config"]
    simulator: PackingSimulator = _worker["simulator"]
    manager, worker = method_checkpoints(unit.method, *_worker["checkpoints"])
    sequence, policy = make_method(unit.method, config, seed=unit.seed, sequence_checkpoint=manager,
                                   placement_checkpoint=worker)
    heightmaps, heightmap_time = _heightmaps_of(unit, case, policy_geometry(policy, config))
    # fresh copies: no method reuses the level splits and pooled maps another one cached
    fresh = {key: [replace(oriented) for oriented in maps] for key, maps in heightmaps.items()}
    plan = PackingPlan(method=unit.method, set_name=set_name, seed=unit.seed, items=len(case))
    start = time.perf_counter()
    simulator.reset()
    placer = PolicyPlacer(policy, fresh, config.box.pixel_size, trials=simulator)
    run_episode(case, sequence, placer, simulator, config, plan)
    row = {
        "method": unit.method,
        "case": unit.case,
        "seed": unit.seed,
        **asdict(plan.metrics),
        "placements": len(plan.placements),
        "skipped": len(plan.skipped),
        "episode_s": time.perf_counter() - start,
        "heightmap_s": heightmap_time,
        "machine": machine_signature(),
    }
    if store is not None:
        store.save(unit.case, unit.method, row)
    return row


def method_checkpoints(method: str, manager_checkpoint: str | Path | None, worker_checkpoint: str | Path | None
                       ) -> tuple[str | Path | None, str | Path | None]:
    """(sequence, placement) checkpoints of a method: each one only where that policy is learned."""
    sequence, placement = method_parts(method)
    return SEQUENCES[sequence].checkpoint(manager_checkpoint), PLACEMENTS[placement].checkpoint(worker_checkpoint)


def method_version(method: str, checkpoints: tuple[str | Path | None, str | Path | None]) -> str:
    """A learned method's version in the shard key: its checkpoints' digests (with their companion files')."""
    sequence, placement = method_parts(method)
    kinds = (SEQUENCES[sequence], PLACEMENTS[placement])
    return "-".join(kind.version(checkpoint) for kind, checkpoint in zip(kinds, checkpoints) if checkpoint is not None)


def check_methods(methods: Sequence[str], baseline: str | None = None) -> None:
    """Fail before any work on no, unknown or repeated methods, or a baseline not among them."""
    if not methods:
        raise ValueError("no methods to compare; name at least one, e.g. --methods bbox-hm,stable-hm")
    for method in methods:
        method_parts(method)
    repeated = sorted({method for method in methods if list(methods).count(method) > 1})
    if repeated:
        raise ValueError(f"method(s) {', '.join(repeated)} listed more than once; list each method once")
    if baseline is not None and baseline not in methods:
        raise ValueError(
            f"baseline {baseline!r} is not one of the methods ({', '.join(methods)}); "
            "add it to --methods or choose one of them"
        )


def run_benchmark(
    config: PackingConfig,
    models: Sequence[ObjectModel],
    set_name: str,
    cases: int,
    items: int,
    methods: Sequence[str],
    seed: int,
    workers: int = 1,
    progress: bool = True,
    baseline: str | None = None,
    out: str | Path | None = None,
    worker_checkpoint: str | Path | None = None,
    manager_checkpoint: str | Path | None = None,
    backend: str = "local",
    ray_address: str | None = None,
    split: str = "test",
) -> dict[str, Any]:
    """Run every method on `cases` test cases drawn from `models`; returns the JSON-ready result.

    `split`: "test" (the benchmark's cases) or "train" (the training stream's:
    for choosing a teacher or a setting without looking at the test cases).

    `backend`: "local" (`workers` processes) or "ray" (a Ray cluster at `ray_address`,
    $RAY_ADDRESS or a local instance; see ray_backend.py).
    With `out`, finished units are read from and written to shards under it
    (see shards.py), so the same call again runs nothing and returns the same result.
    `worker_checkpoint` is the learned placement policy's (methods ending in `pp`),
    `manager_checkpoint` the learned sequence policy's (methods starting with `sp`).
    """
    check_methods(methods, baseline)
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; use one of {', '.join(BACKENDS)}")
    learned = {method: method_checkpoints(method, manager_checkpoint, worker_checkpoint) for method in methods}
    for method, checkpoints in learned.items():  # a learned method without its checkpoint fails here, before any work
        method_factories(method, *checkpoints)
    manager_checkpoint = next((m for m, _ in learned.values() if m is not None), manager_checkpoint)
    worker_checkpoint = next((w for _, w in learned.values() if w is not None), worker_checkpoint)
    versions = {method: method_version(method, checkpoints)
                for method, checkpoints in learned.items() if any(c is not None for c in checkpoints)}
    inputs = shard_inputs(config, models, set_name, items, seed, split)
    store = ShardStore(out, inputs, versions) if out is not None else None
    units = [Unit(case, seed + case, method) for case in range(cases) for method in methods]
    rows = {unit: store.load(unit.case, unit.method) for unit in units} if store else {}
    rows = {unit: row for unit, row in rows.items() if row is not None}
    pending = [unit for unit in units if unit not in rows]
    prepared = {
        case: prepare_case(config, models, items, seed + case, split=split, workers=workers, progress=progress)
        for case in sorted({unit.case for unit in pending})
    }
    with tqdm(total=len(units), initial=len(rows), desc="benchmark units (case x method)", unit="unit",
              disable=not progress) as bar:
        checkpoints = tuple(None if c is None else str(c) for c in (worker_checkpoint, manager_checkpoint))
        if pending and backend == "ray":
            from packing_planner.evaluation.ray_backend import run_units_on_ray

            rows.update(run_units_on_ray(pending, prepared, config, set_name, store, bar, *checkpoints,
                                         address=ray_address))
        elif pending:
            rows.update(_run_units(pending, prepared, config, set_name, store, workers, bar, *checkpoints))
    ordered = [rows[unit] for unit in units]
    machines = sorted({row.get("machine", "unrecorded") for row in ordered})
    if len(machines) > 1:
        LOG.warning("these rows come from %d machines (%s): episodes can round differently on another CPU, "
                    "so paired differences across them include that", len(machines), "; ".join(machines))
    return {
        "methods": summarize(ordered, methods),
        "paired": paired_differences(ordered, methods, baseline) if baseline is not None else {},
        "config": {
            "set": set_name,
            "cases": cases,
            "items": items,
            "seed": seed,
            "split": split,
            "workers": workers,
            "baseline": baseline,
            "out": str(out) if out is not None else None,
            "shard_key": store.key if store else None,
            "machines": machines,
            "pool_size": len(models),
            "packing": config_to_dict(config),
        },
    }


def _run_units(
    units: Sequence[Unit],
    prepared: dict[int, list[ObjectInstance]],
    config: PackingConfig,
    set_name: str,
    store: ShardStore | None,
    workers: int,
    bar: tqdm,
    worker_checkpoint: str | None = None,
    manager_checkpoint: str | None = None,
) -> dict[Unit, dict[str, Any]]:
    """Rows of `units`, run in `workers` processes; with a store, the rows as read back from their shards.

    Each worker process is its own executor, so that the next unit it gets can
    be chosen (see next_unit) to reuse the case heightmaps it computed last.
    """
    context = multiprocessing.get_context(WORKER_START_METHOD)
    count = max(1, min(workers, len(units)))
    slots = [
        ProcessPoolExecutor(1, mp_context=context, initializer=_init_worker,
                            initargs=(config, worker_checkpoint, manager_checkpoint, threads_per_worker(count)))
        for _ in range(count)
    ]
    previous_case: list[int | None] = [None] * len(slots)
    waiting, running, rows = list(units), {}, {}
    try:
        while waiting or running:
            for slot, pool in enumerate(slots):
                if waiting and slot not in {s for s, _ in running.values()}:
                    unit = next_unit(waiting, previous_case[slot], {u.case for _, u in running.values()})
                    waiting.remove(unit)
                    previous_case[slot] = unit.case
                    running[pool.submit(_run_unit, unit, prepared[unit.case], set_name, store)] = (slot, unit)
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            for future in done:
                _slot, unit = running.pop(future)
                row = future.result()
                # read back, so that a first run and a resumed one give the same JSON
                rows[unit] = store.load(unit.case, unit.method) if store else row
                bar.update()
    finally:
        for pool in slots:  # on an error, units already running still finish and save their shards
            pool.shutdown(cancel_futures=True)
    return rows


def next_unit(waiting: Sequence[Unit], previous_case: int | None, busy_cases: set[int]) -> Unit:
    """The unit a free worker runs next: one of its previous case (whose heightmaps it holds),
    else of a case no other worker runs, else of the case with the most units waiting."""
    for preferred in (
        [unit for unit in waiting if unit.case == previous_case],
        [unit for unit in waiting if unit.case not in busy_cases],
    ):
        if preferred:
            return preferred[0]
    case, _count = Counter(unit.case for unit in waiting).most_common(1)[0]
    return next(unit for unit in waiting if unit.case == case)
