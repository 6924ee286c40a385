"""From an object source to a physics-ready packing case."""
from __future__ import annotations

import logging
from pathlib import Path
from typing import Sequence

from packing_sim.object_model import ObjectInstance, ObjectModel
from packing_sim.object_sets import ObjectPool, draw_case, load_pool, with_collision

from packing_sim.config import PackingConfig

LOG = logging.getLogger(__name__)


def load_set(
    config: PackingConfig,
    set_name: str,
    objects_dir: str | Path | None = None,
    mesh_scale: float = 1.0,
    workers: int = 1,
    progress: bool = True,
) -> tuple[ObjectPool, list[ObjectModel]]:
    """The pool (with its per-mesh errors logged) and the models of one set."""
    pool = load_pool(config, objects_dir=objects_dir, mesh_scale=mesh_scale, workers=workers, progress=progress)
    for error in pool.errors:
        LOG.warning("skipped mesh: %s", error)
    models = pool.subset(set_name)
    if not models:
        raise ValueError(f"the {set_name!r} set is empty ({len(pool.models)} usable meshes in the pool)")
    return pool, models


def physics_ready(
    instances: Sequence[ObjectInstance], config: PackingConfig, workers: int = 1, progress: bool = True
) -> list[ObjectInstance]:
    """The same instances with convex decompositions computed (or loaded from the cache)."""
    distinct = {instance.model.name: instance.model for instance in instances}
    ready = {m.name: m for m in with_collision(list(distinct.values()), config, workers=workers, progress=progress)}
    return [ObjectInstance(i.instance_id, ready[i.model.name], i.scale) for i in instances]


def prepare_case(
    config: PackingConfig,
    models: Sequence[ObjectModel],
    items: int,
    seed: int,
    split: str = "test",
    workers: int = 1,
    progress: bool = True,
) -> list[ObjectInstance]:
    """A seeded case of `items` instances, ready for the simulator."""
    case = draw_case(models, items, seed, config.cases, split=split)
    return physics_ready(case, config, workers=workers, progress=progress)
