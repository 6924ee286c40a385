"""The paper's comparison (Tables IV/V): several methods on the same seeded cases.

Cases run in worker processes, each with its own PyBullet simulator; every
method packs the same cases. Results: mean and 95 % t-interval per metric.
"""
from __future__ import annotations

import math
import multiprocessing
import queue
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, replace
from typing import Any, Sequence

import numpy as np
from scipy import stats
from tqdm import tqdm

from packing_sim.object_model import ObjectInstance, ObjectModel
from packing_sim.simulator import PackingSimulator

from packing_planner.evaluation.cases import prepare_case
from packing_sim.config import PackingConfig, config_to_dict
from packing_planner.evaluation.episode import PolicyPlacer, case_heightmaps, run_episode
from packing_planner.policies.methods import make_method, method_parts
from packing_msgs_py.plan import PackingPlan

METRICS = ("compactness", "pyramidality", "stability", "packed", "latency_s")

_worker: dict[str, Any] = {}


def _init_worker(config: PackingConfig, progress: Any) -> None:
    _worker["config"] = config
    _worker["progress"] = progress
    _worker["simulator"] = PackingSimulator(config.box, config.sim)


def _run_case(
    case_index: int, case_seed: int, case: list[ObjectInstance], methods: Sequence[str], set_name: str
) -> list[dict[str, Any]]:
    """Every method on one case, in this worker's simulator."""
    config: PackingConfig = _worker["config"]
    progress = _worker["progress"]
    heightmaps, heightmap_time = case_heightmaps(case, config)
    rows = []
    for method in methods:
        sequence, policy = make_method(method, config, seed=case_seed)
        plan = PackingPlan(method=method, set_name=set_name, seed=case_seed, items=len(case))
        simulator = _worker["simulator"]
        # fresh copies: no method reuses the level splits and pooled maps another one cached
        fresh = {key: [replace(oriented) for oriented in maps] for key, maps in heightmaps.items()}
        start = time.perf_counter()
        simulator.reset()
        run_episode(
            case,
            sequence,
            PolicyPlacer(policy, fresh, config.box.pixel_size),
            simulator,
            config,
            plan,
            on_placement=(lambda _p: progress.put(1)) if progress is not None else None,
        )
        rows.append(
            {
                "method": method,
                "case": case_index,
                "seed": case_seed,
                **asdict(plan.metrics),
                "placements": len(plan.placements),
                "skipped": len(plan.skipped),
                "episode_s": time.perf_counter() - start,
                "heightmap_s": heightmap_time,
            }
        )
    return rows


def mean_ci95(values: Sequence[float]) -> dict[str, float]:
    """Mean and half-width of the 95 % Student-t interval (0 for a single value)."""
    data = np.asarray(values, float)
    mean = float(data.mean()) if data.size else math.nan
    if data.size < 2:
        return {"mean": mean, "ci95": 0.0}
    half = float(stats.t.ppf(0.975, data.size - 1) * data.std(ddof=1) / math.sqrt(data.size))
    return {"mean": mean, "ci95": half}


def summarize(rows: Sequence[dict[str, Any]], methods: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Per method: each metric's mean and 95 % interval, plus the per-case rows."""
    summary = {}
    for method in methods:
        cases = sorted((r for r in rows if r["method"] == method), key=lambda r: r["case"])
        summary[method] = {key: mean_ci95([r[key] for r in cases]) for key in METRICS}
        summary[method]["cases"] = cases
    return summary


def format_table(summary: dict[str, dict[str, Any]]) -> str:
    """The paper's table layout: C, P, S, objects packed, latency per object (mean ± 95 %)."""
    header = f"{'method':<22}{'C':>16}{'P':>16}{'S':>16}{'# obj':>16}{'lat. (s)':>18}"
    lines = [header, "-" * len(header)]
    for method, row in summary.items():
        cells = []
        for key, digits in zip(METRICS, (3, 3, 3, 2, 3)):
            cells.append(f"{row[key]['mean']:.{digits}f} ± {row[key]['ci95']:.{digits}f}")
        lines.append(f"{method:<22}" + "".join(f"{c:>16}" for c in cells[:4]) + f"{cells[4]:>18}")
    return "\n".join(lines)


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
) -> dict[str, Any]:
    """Run every method on `cases` test cases drawn from `models`; returns the JSON-ready result."""
    for method in methods:
        method_parts(method)  # fail before any work on a typo
    drawn = [
        (i, seed + i, prepare_case(config, models, items, seed + i, workers=workers, progress=progress))
        for i in range(cases)
    ]
    context = multiprocessing.get_context("fork")
    ticks = context.Queue() if progress else None
    total = cases * len(methods) * items
    rows: list[dict[str, Any]] = []
    with ProcessPoolExecutor(max(1, workers), mp_context=context, initializer=_init_worker,
                             initargs=(config, ticks)) as pool:
        futures = [pool.submit(_run_case, i, s, case, list(methods), set_name) for i, s, case in drawn]
        with tqdm(total=total, desc="benchmark placements", disable=not progress, unit="obj") as bar:
            while not all(f.done() for f in futures):
                _drain(ticks, bar, timeout=0.5)
            _drain(ticks, bar, timeout=0.0)
            bar.total = bar.n  # episodes end early when objects no longer fit
            bar.refresh()
        for future in futures:
            rows.extend(future.result())
    return {
        "methods": summarize(rows, methods),
        "config": {
            "set": set_name,
            "cases": cases,
            "items": items,
            "seed": seed,
            "workers": workers,
            "pool_size": len(models),
            "packing": config_to_dict(config),
        },
    }


def _drain(ticks: Any, bar: tqdm, timeout: float) -> None:
    if ticks is None:
        time.sleep(timeout)
        return
    try:
        bar.update(ticks.get(timeout=timeout) if timeout else ticks.get_nowait())
        while True:
            bar.update(ticks.get_nowait())
    except queue.Empty:
        pass
