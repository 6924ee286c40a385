"""Benchmark units and labelling cases on a Ray cluster (`--backend ray`); ray is imported only here.

`ray.init(address)` joins the cluster at `address` (else $RAY_ADDRESS, else it
starts a local instance), unless this process initialised Ray already (then its
own runtime_env must carry this suite). This suite's code travels with the job
(`runtime_env` py_modules), so the cluster's nodes need only the venv's
third-party packages. The objects are the case instances, sent through Ray's
object store; their mesh and collision files are paths into the preprocessing
cache, so every node must see the same cache: set PACKING_CACHE_DIR to a shared
path (for example an NFS mount) on all of them. Each unit is a task that returns
its row (a labelling task its case's rows); the driver writes the shards, so they
are the same files as with local processes and a sweep can start on one machine
and finish on a cluster. A task
whose worker dies is run again (max_retries); progress counts the units done
across the cluster.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Sequence

from tqdm import tqdm

from packing_sim.object_model import ObjectInstance

from packing_planner.evaluation import benchmark
from packing_planner.evaluation.shards import ShardStore
from packing_planner.settings import PackingConfig

UNIT_RETRIES = 3  # a unit whose worker dies is run again this many times
PACKAGES = ("packing_planner", "packing_sim", "packing_msgs_py")


def _package_dirs() -> list[str]:
    """This suite's package folders (as imported by the driver) for the tasks' runtime_env."""
    import importlib

    return [str(Path(importlib.import_module(name).__file__).parent) for name in PACKAGES]


def _unit_task(unit: benchmark.Unit, case: list[ObjectInstance], set_name: str, config: PackingConfig,
               worker_checkpoint: str | None, manager_checkpoint: str | None) -> dict[str, Any]:
    """One unit in a Ray worker process (which keeps its simulator and last case's heightmaps)."""
    setup = (config, worker_checkpoint, manager_checkpoint)
    if benchmark._worker.get("setup") != setup:
        benchmark._init_worker(*setup)
        benchmark._worker["setup"] = setup
    return benchmark._run_unit(unit, case, set_name, None)


def map_on_ray(function: Callable[..., Any], jobs: dict[Any, tuple], on_done: Callable[[Any, Any], None],
               address: str | None = None) -> None:
    """Run `function(*args)` as a Ray task for every job (key -> args), calling `on_done(key, result)` here
    as each finishes. Joins or starts the cluster first (see the module docstring)."""
    import ray

    if not ray.is_initialized():
        cache = {"PACKING_CACHE_DIR": os.environ["PACKING_CACHE_DIR"]} if os.environ.get("PACKING_CACHE_DIR") else {}
        ray.init(address=address or os.environ.get("RAY_ADDRESS") or None, log_to_driver=False,
                 include_dashboard=False, runtime_env={"py_modules": _package_dirs(), "env_vars": cache})
    task = ray.remote(max_retries=UNIT_RETRIES, retry_exceptions=False)(function)
    running = {task.remote(*args): key for key, args in jobs.items()}
    while running:
        done, _ = ray.wait(list(running), num_returns=1)
        for reference in done:
            on_done(running.pop(reference), ray.get(reference))


def run_units_on_ray(
    units: Sequence[benchmark.Unit],
    prepared: dict[int, list[ObjectInstance]],
    config: PackingConfig,
    set_name: str,
    store: ShardStore | None,
    bar: tqdm,
    worker_checkpoint: str | None = None,
    manager_checkpoint: str | None = None,
    address: str | None = None,
) -> dict[benchmark.Unit, dict[str, Any]]:
    """Rows of `units`, each a Ray task; with a store, saved by this process and read back from their shards."""
    rows = {}

    def finished(unit: benchmark.Unit, row: dict[str, Any]) -> None:
        if store is not None:
            store.save(unit.case, unit.method, row)
            row = store.load(unit.case, unit.method)
        rows[unit] = row
        bar.update()

    jobs = {unit: (unit, prepared[unit.case], set_name, config, worker_checkpoint, manager_checkpoint)
            for unit in units}
    map_on_ray(_unit_task, jobs, finished, address)
    return rows
