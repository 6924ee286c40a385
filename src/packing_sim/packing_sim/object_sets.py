"""The object pool, its easy and hard sets, and seeded packing cases.

Easy/hard rule (shape regularity, after the paper's "easy" and "hard" settings):
a model is easy when all three of
- bbox_fill = volume / bounding-box volume  >= pool.easy_min_bbox_fill
  (boxes ~0.9, cans ~0.7, fruit and balls ~0.5; tools, bowls, cups < 0.35),
- convexity = volume / convex-hull volume   >= pool.easy_min_convexity
  (no handles, cavities or hooks),
- thinness  = smallest / largest extent     >= pool.easy_min_thinness
  (not a flat or stick-like object such as a plate, knife or spatula)
hold, and hard otherwise (see packing_sim.mesh_preprocess.shape_difficulty).
The measures are taken in the canonical frame (resting pose, footprint turned
to its smallest bounding rectangle).

Building a pool is split in two because a case only needs its own models to be
physics-ready: `load_pool` analyses every mesh (cached on disk) and returns
models without a collision file; `with_collision` adds the convex
decompositions for the models a case uses.

Cases draw `items` models with replacement, each scaled uniformly in
[scale_min, scale_max]; training and test cases come from separate seed
namespaces (numpy SeedSequence entropy [split code, seed]), so a training case
never repeats a test case.
"""
from __future__ import annotations

import dataclasses
import difflib
import logging
import os
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from tqdm import tqdm

from packing_sim.config import BoxSpec, CaseConfig, SceneConfig, PoolConfig
from packing_sim.convex_decomposition import collision_file, process_context
from packing_sim.mesh_preprocess import analyse_mesh, cached_analysis
from packing_sim.mesh_sources import (
    MeshSource,
    ObjectSourceError,
    pybullet_sources,
    user_sources,
    ycb_sources,
)
from packing_sim.object_model import MeshError, ObjectInstance, ObjectModel
from packing_sim.parent_watch import exit_with_parent

LOG = logging.getLogger(__name__)

SET_NAMES = ("easy", "hard", "all")
SPLIT_CODES = {"train": 1, "test": 2}
RANDOM_URDF_PREFIX = "pybullet/random_urdfs/"
ALL_RANDOM_URDFS = 1000


def cache_dir() -> Path:
    """The preprocessing cache: $PACKING_CACHE_DIR or ~/.cache/packing_planner (created)."""
    folder = Path(os.environ.get("PACKING_CACHE_DIR") or "~/.cache/packing_planner").expanduser()
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@dataclass
class ObjectPool:
    """The usable models (in source order) and one message per mesh that could not be used.

    The easy set is the easy shapes of at least `easy_min_volume` (m^3); the
    smaller easy shapes are only in "all".
    """

    models: list[ObjectModel]
    errors: list[str]
    easy_min_volume: float = 0.0

    def subset(self, set_name: str) -> list[ObjectModel]:
        """The models of one set: "easy", "hard" or "all"."""
        if set_name not in SET_NAMES:
            raise ValueError(f"unknown object set {set_name!r}; choose one of {', '.join(SET_NAMES)}")
        if set_name == "all":
            return list(self.models)
        if set_name == "easy":
            return [m for m in self.models if m.difficulty == "easy" and m.volume >= self.easy_min_volume]
        return [m for m in self.models if m.difficulty == "hard"]

    def by_name(self, name: str) -> ObjectModel:
        """The model called `name`; KeyError naming close matches otherwise."""
        for model in self.models:
            if model.name == name:
                return model
        raise KeyError(_unknown_name_message(name, [m.name for m in self.models]))


def _unknown_name_message(name: str, known: Sequence[str]) -> str:
    close = difflib.get_close_matches(name, known, n=5, cutoff=0.5)
    hint = f"; close names: {', '.join(close)}" if close else f"; the pool has {len(known)} models"
    return f"no object model named {name!r}{hint}"


def load_pool(
    config: SceneConfig,
    objects_dir: str | Path | None = None,
    mesh_scale: float = 1.0,
    workers: int = 1,
    progress: bool = False,
    names: Sequence[str] | None = None,
) -> ObjectPool:
    """Analyse the configured meshes (or those under `objects_dir`) into an ObjectPool.

    The pool is `objects_dir` alone when given, else the sources of
    `config.pool.sources` ("ycb", "pybullet", or "random_urdfs": the pybullet
    blobs without the toys), with the first `pool.pybullet_random_urdfs`
    random_urdfs (numeric order, after the first `pool.random_urdfs_skip`)
    that pass the filters; `pool.included`, when given, keeps those models
    alone. Models listed in `pool.excluded` or whose largest side is under
    `pool.min_largest_side` are left out; unusable meshes are recorded in
    `errors`. `names` restricts the pool to these model names (KeyError for a
    name no source provides). Cached analyses are loaded in this process; the
    others run in `workers` processes started by a fork server, so a script
    calling this with workers > 1 needs an `if __name__ == "__main__":` guard.
    """
    pool = config.pool
    if objects_dir is not None:
        candidates = user_sources(objects_dir, mesh_scale)
    else:
        candidates = _configured_sources(pool)
    if pool.included:
        try:
            candidates = _named(candidates, pool.included)
        except KeyError as err:
            raise ObjectSourceError(f"pool.included: {err.args[0]}") from None
    excluded = set(pool.excluded)
    candidates = [source for source in candidates if source.name not in excluded]
    if names is not None:
        candidates = _named(candidates, names)
    cache = cache_dir()
    if names is not None or objects_dir is not None or pool.included:
        ordered = candidates
        results = dict(_analyse_all(ordered, config, workers, progress, cache))
    else:
        ordered, results = _with_random_urdfs(candidates, config, workers, progress, cache)
    models, errors = [], []
    for source in ordered:
        result = results[source.name]
        if isinstance(result, str):
            errors.append(result)
        elif _kept(result, pool):
            models.append(result)
        else:
            LOG.info("left out %s: largest side %.3f m < pool.min_largest_side", source.name, max(result.extents))
    return ObjectPool(models, errors, pool.easy_min_volume)


def _with_random_urdfs(
    candidates: Sequence[MeshSource], config: SceneConfig, workers: int, progress: bool, cache: Path
) -> tuple[list[MeshSource], dict[str, ObjectModel | str]]:
    """Analyse the fixed sources and random_urdfs in numeric order until enough of those pass."""
    wanted = config.pool.pybullet_random_urdfs
    fixed = [source for source in candidates if not source.name.startswith(RANDOM_URDF_PREFIX)]
    randoms = [source for source in candidates if source.name.startswith(RANDOM_URDF_PREFIX)]
    randoms = randoms[config.pool.random_urdfs_skip:]
    ordered = fixed + randoms[:wanted]
    results = dict(_analyse_all(ordered, config, workers, progress, cache))
    next_index = len(ordered) - len(fixed)
    while next_index < len(randoms):
        missing = wanted - sum(_kept(results[s.name], config.pool) for s in ordered[len(fixed) :])
        if missing <= 0:
            break
        batch = randoms[next_index : next_index + missing]
        results.update(_analyse_all(batch, config, workers, progress, cache))
        ordered += batch
        next_index += len(batch)
    return ordered, results


def _configured_sources(pool: PoolConfig) -> list[MeshSource]:
    if {"pybullet", "random_urdfs"} <= set(pool.sources):
        raise ObjectSourceError("pool.sources has both 'pybullet' and 'random_urdfs' ('pybullet' includes the blobs)")
    sources: list[MeshSource] = []
    for source_name in pool.sources:
        if source_name == "ycb":
            sources.extend(ycb_sources())
        elif source_name == "pybullet":
            sources.extend(pybullet_sources(ALL_RANDOM_URDFS, pool.random_urdf_scale))
        elif source_name == "random_urdfs":  # the blobs alone
            blobs = pybullet_sources(ALL_RANDOM_URDFS, pool.random_urdf_scale)
            sources.extend(source for source in blobs if source.name.startswith(RANDOM_URDF_PREFIX))
        else:
            raise ObjectSourceError(f"unknown pool source {source_name!r} in pool.sources; "
                                    "use 'ycb', 'pybullet' and/or 'random_urdfs'")
    return sources


def _named(candidates: Sequence[MeshSource], names: Sequence[str]) -> list[MeshSource]:
    by_name = {source.name: source for source in candidates}
    for name in names:
        if name not in by_name:
            raise KeyError(_unknown_name_message(name, list(by_name)))
    wanted = set(names)
    return [source for source in candidates if source.name in wanted]


def _kept(result: ObjectModel | str, pool: PoolConfig) -> bool:
    return isinstance(result, ObjectModel) and max(result.extents) >= pool.min_largest_side


def _analyse_all(
    sources: Sequence[MeshSource], config: SceneConfig, workers: int, progress: bool, cache: Path
) -> list[tuple[str, ObjectModel | str]]:
    """(name, model or error message) per source, cache hits first, the rest in workers."""
    results: list[tuple[str, ObjectModel | str]] = []
    misses = []
    for source in sources:
        try:
            model = cached_analysis(source, config.pool, config.box, cache)
        except MeshError as err:
            results.append((source.name, str(err)))
            continue
        if model is None:
            misses.append(source)
        else:
            results.append((source.name, model))
    with tqdm(total=len(misses), desc="analysing meshes", unit="mesh", disable=not progress or not misses) as bar:
        if workers <= 1 or len(misses) <= 1:
            for source in misses:
                results.append((source.name, _analysed_or_error(source, config.pool, config.box, cache)))
                bar.update()
        else:
            with ProcessPoolExecutor(min(workers, len(misses)), mp_context=process_context(),
                                     initializer=exit_with_parent) as executor:
                futures = {
                    executor.submit(_analysed_or_error, source, config.pool, config.box, cache): source
                    for source in misses
                }
                for future in as_completed(futures):
                    results.append((futures[future].name, future.result()))
                    bar.update()
    return results


def _analysed_or_error(source: MeshSource, pool: PoolConfig, box: BoxSpec, cache: Path) -> ObjectModel | str:
    try:
        return analyse_mesh(source, pool, box, cache)
    except MeshError as err:
        return str(err)


def with_collision(
    models: Sequence[ObjectModel], config: SceneConfig, workers: int = 1, progress: bool = False
) -> list[ObjectModel]:
    """Copies of `models` with `collision_path` set (decompositions computed or loaded from the cache)."""
    cache = cache_dir()

    def ready(model: ObjectModel) -> ObjectModel:
        return dataclasses.replace(model, collision_path=collision_file(model, None, config.pool, cache))

    with tqdm(total=len(models), desc="convex decomposition", unit="mesh", disable=not progress) as bar:
        with ThreadPoolExecutor(max(1, workers)) as executor:  # each V-HACD runs in its own process
            futures = [executor.submit(ready, model) for model in models]
            for future in as_completed(futures):
                bar.update()
            return [future.result() for future in futures]


def instance_with_collision(instance: ObjectInstance, config: SceneConfig) -> ObjectInstance:
    """`instance`, its model given a collision shape (with_collision) if it has none (a catalog entry over ROS)."""
    if instance.model.collision_path:
        return instance
    return ObjectInstance(instance.instance_id, with_collision([instance.model], config)[0], instance.scale)

def draw_case(
    models: Sequence[ObjectModel], items: int, seed: int, cases: CaseConfig, split: str = "test"
) -> list[ObjectInstance]:
    """`items` instances drawn with replacement from `models`, scaled uniformly in [scale_min, scale_max]."""
    if split not in SPLIT_CODES:
        raise ValueError(f"unknown split {split!r}; use 'train' or 'test'")
    if not models:
        raise ValueError("cannot draw a case from an empty object set")
    if items < 1:
        raise ValueError(f"a case needs at least one item, got items={items}")
    if seed < 0:
        raise ValueError(f"case seeds must be >= 0, got {seed}")
    rng = np.random.default_rng([SPLIT_CODES[split], seed])
    picks = rng.integers(len(models), size=items)
    scales = rng.uniform(cases.scale_min, cases.scale_max, size=items)
    return [ObjectInstance(index, models[pick], float(scale)) for index, (pick, scale) in enumerate(zip(picks, scales))]


def pool_table(models: Sequence[ObjectModel]) -> str:
    """Aligned text table: name, difficulty, extents (cm), volume (L), bbox_fill, convexity, thinness."""
    header = ("name", "set", "extents (cm)", "volume (L)", "bbox_fill", "convexity", "thinness")
    rows = [
        (
            model.name,
            model.difficulty,
            " x ".join(f"{100 * side:.1f}" for side in model.extents),
            f"{1000 * model.volume:.3f}",
            f"{model.bbox_fill:.2f}",
            f"{model.convexity:.2f}",
            f"{model.thinness:.2f}",
        )
        for model in models
    ]
    widths = [max(len(row[i]) for row in [header, *rows]) for i in range(len(header))]
    lines = [
        "  ".join(cell.ljust(width) if i < 3 else cell.rjust(width) for i, (cell, width) in enumerate(zip(row, widths)))
        for row in [header, *rows]
    ]
    return "\n".join(lines)
