"""From an object source to a physics-ready packing case."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from packing_sim.case_spec import physics_ready
from packing_sim.object_model import ObjectInstance, ObjectModel
from packing_sim.object_sets import ObjectPool, draw_case, load_pool

from packing_planner.settings import PackingConfig


def load_set(
    config: PackingConfig,
    set_name: str,
    objects_dir: str | Path | None = None,
    mesh_scale: float = 1.0,
    workers: int = 1,
    progress: bool = True,
) -> tuple[ObjectPool, list[ObjectModel]]:
    """The pool (see pool.errors for the meshes left out and why) and the models of one set."""
    pool = load_pool(config, objects_dir=objects_dir, mesh_scale=mesh_scale, workers=workers, progress=progress)
    models = pool.subset(set_name)
    if not models:
        raise ValueError(f"the {set_name!r} set is empty ({len(pool.models)} usable meshes in the pool)")
    return pool, models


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
