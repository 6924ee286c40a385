"""A packing case named in a request, and the physics-ready instances it stands for.

A request names its objects in exactly one of three ways (the fields of the
PlanPacking and ResetScene services):
- `object_names`: pool models ("ycb/024_bowl"), one instance per listed name at
  scale 1 (a name listed twice gives two instances);
- `mesh_paths`: the user's own mesh files (OBJ/STL/PLY), preprocessed like the
  pool meshes, `mesh_scale` turning their units into metres;
- `object_set` ("easy", "hard", "all"): `items` objects drawn with `seed`.
With `items > 0`, named models or mesh files are a set to draw `items` from
(with replacement, scaled in [cases.scale_min, cases.scale_max]) instead.
"""
from __future__ import annotations

import os
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from packing_sim.config import LimitsConfig, SceneConfig
from packing_sim.mesh_preprocess import analyse_mesh
from packing_sim.mesh_sources import MeshSource
from packing_sim.object_model import MeshError, ObjectInstance, ObjectModel
from packing_sim.object_sets import SET_NAMES, cache_dir, draw_case, load_pool, with_collision


MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb")  # formats a user's mesh file may have


class CaseSpecError(ValueError):
    """A case request cannot be turned into objects; the message says what to change."""


@dataclass(frozen=True)
class UnusableObject:
    """An object a request named (a model name or a mesh path) that is not in the case, and why.

    `name` is empty for a pool mesh that a drawn set could not use (not named by the request).
    """

    name: str
    reason: str

    def __str__(self) -> str:
        return self.reason


@dataclass(frozen=True)
class CaseSpec:
    """How a request names its objects (see the module docstring); mesh_scale only for mesh_paths."""

    object_names: tuple[str, ...] = ()
    object_set: str = "easy"
    items: int = 0  # 0: each named object once, or cases.items drawn from object_set
    seed: int = 0
    mesh_paths: tuple[str, ...] = ()
    mesh_scale: float = 1.0


def case_spec_from_request(request: Any) -> CaseSpec:
    """The CaseSpec of a PlanPacking or ResetScene request (any object with those fields).

    Unset fields mean: object_set "" -> "easy", mesh_scale 0 -> 1 (metres).
    """
    return CaseSpec(
        object_names=tuple(request.object_names),
        object_set=request.object_set or "easy",
        items=int(request.items),
        seed=int(request.seed),
        mesh_paths=tuple(request.mesh_paths),
        mesh_scale=float(request.mesh_scale) or 1.0,
    )


def build_case(
    config: SceneConfig, spec: CaseSpec, workers: int = 1, progress: bool = False
) -> tuple[list[ObjectInstance], list[UnusableObject]]:
    """The physics-ready instances a spec names, and each mesh that was skipped with the reason.

    Raises CaseSpecError for a malformed or oversized spec (config.limits),
    unknown names, an empty set or when no named mesh is usable.
    """
    check_case_spec(spec, config.limits)
    if spec.object_names:
        models, errors = _named_models(config, spec.object_names, workers, progress)
    elif spec.mesh_paths:
        models, errors = _mesh_file_models(config, spec.mesh_paths, spec.mesh_scale)
    else:
        pool = load_pool(config, workers=workers, progress=progress)
        models = pool.subset(spec.object_set)
        if not models:
            raise CaseSpecError(
                f"the {spec.object_set!r} object set is empty ({len(pool.models)} usable meshes in "
                "the pool); choose another set or check pool.sources and pool.excluded"
            )
        instances = draw_case(models, spec.items or config.cases.items, spec.seed, config.cases)
        return physics_ready(instances, config, workers, progress), [UnusableObject("", e) for e in pool.errors]
    if spec.items > 0:
        instances = draw_case(models, spec.items, spec.seed, config.cases)
    else:
        instances = [ObjectInstance(index, model, 1.0) for index, model in enumerate(models)]
    return physics_ready(instances, config, workers, progress), errors


def physics_ready(
    instances: Sequence[ObjectInstance], config: SceneConfig, workers: int = 1, progress: bool = False
) -> list[ObjectInstance]:
    """The same instances with convex decompositions computed (or loaded from the cache)."""
    distinct = {instance.model.name: instance.model for instance in instances}
    ready = {m.name: m for m in with_collision(list(distinct.values()), config, workers=workers, progress=progress)}
    return [ObjectInstance(i.instance_id, ready[i.model.name], i.scale) for i in instances]


def check_case_spec(spec: CaseSpec, limits: LimitsConfig | None = None) -> None:
    """CaseSpecError when the spec is malformed or asks for more than `limits` (without loading any mesh)."""
    limits = limits or LimitsConfig()
    for what, count in (("items", spec.items), ("object_names", len(spec.object_names)),
                        ("mesh_paths", len(spec.mesh_paths))):
        if count > limits.max_items:
            raise CaseSpecError(f"{what}: {count} objects asked for; the limit is {limits.max_items} (limits.max_items)")
    if spec.object_names and spec.mesh_paths:
        raise CaseSpecError(
            "name the objects in one way only: object_names (pool models) or mesh_paths "
            f"(mesh files), not both ({len(spec.object_names)} names and {len(spec.mesh_paths)} paths given)"
        )
    if spec.items < 0:
        raise CaseSpecError(f"items must be 0 or more, got {spec.items}")
    if spec.seed < 0:
        raise CaseSpecError(f"seed must be 0 or more, got {spec.seed}")
    if not (spec.object_names or spec.mesh_paths) and spec.object_set not in SET_NAMES:
        raise CaseSpecError(f"unknown object set {spec.object_set!r}; choose one of {', '.join(SET_NAMES)}")
    if spec.mesh_paths and not spec.mesh_scale > 0:
        raise CaseSpecError(f"mesh_scale must be positive (1 for metres, 0.001 for mm), got {spec.mesh_scale}")
    if any(not name for name in spec.object_names) or any(not path for path in spec.mesh_paths):
        raise CaseSpecError("object_names and mesh_paths must not hold empty strings")


def _named_models(
    config: SceneConfig, names: Sequence[str], workers: int, progress: bool
) -> tuple[list[ObjectModel], list[UnusableObject]]:
    """The pool models of `names`, in their order (repeats kept), and why any named one is unusable."""
    distinct = list(dict.fromkeys(names))
    try:
        pool = load_pool(config, workers=workers, progress=progress, names=distinct)
    except KeyError as err:
        raise CaseSpecError(err.args[0]) from err
    by_name = {model.name: model for model in pool.models}
    errors = [
        UnusableObject(name, next((e for e in pool.errors if name in e), (
            f"{name} left out: its mesh is unusable or its largest side is under "
            f"pool.min_largest_side={config.pool.min_largest_side} m")))
        for name in distinct
        if name not in by_name
    ]
    if not by_name:
        raise CaseSpecError(f"none of the named objects is usable: {'; '.join(map(str, errors))}")
    return [by_name[name] for name in names if name in by_name], errors


def _mesh_file_models(
    config: SceneConfig, paths: Sequence[str], mesh_scale: float
) -> tuple[list[ObjectModel], list[UnusableObject]]:
    """Models of the mesh files, in their order (repeats kept), and each unusable file with the reason."""
    distinct = list(dict.fromkeys(str(Path(path).expanduser()) for path in paths))
    names = _user_model_names(distinct)
    cache = cache_dir()
    models: dict[str, ObjectModel] = {}
    errors: list[UnusableObject] = []
    for path in distinct:
        source = MeshSource(names[path], path, float(mesh_scale), False)
        try:
            check_mesh_file(path, config.limits)
            models[path] = analyse_mesh(source, config.pool, config.box, cache, config.limits.max_mesh_faces)
        except MeshError as err:
            errors.append(UnusableObject(path, str(err)))
    if not models:
        raise CaseSpecError(f"none of the {len(distinct)} mesh files is usable: {'; '.join(map(str, errors))}")
    ordered = [models[key] for key in (str(Path(path).expanduser()) for path in paths) if key in models]
    return ordered, errors


def check_mesh_file(path: str, limits: LimitsConfig) -> None:
    """MeshError unless `path` is a regular file with a mesh suffix within limits.max_mesh_file_mb."""
    suffix = Path(path).suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise MeshError(path, f"is not a mesh file: expected one of {', '.join(MESH_SUFFIXES)}, "
                              f"got {repr(suffix) if suffix else 'no file extension'}")
    try:
        info = os.stat(path)
    except OSError as err:
        raise MeshError(path, f"cannot read the file ({err.strerror or err})") from err
    if not stat.S_ISREG(info.st_mode):
        raise MeshError(path, "is not a regular file")
    megabytes = info.st_size / 1e6
    if megabytes > limits.max_mesh_file_mb:
        raise MeshError(path, f"is {megabytes:.0f} MB; mesh files are limited to {limits.max_mesh_file_mb:g} MB "
                              "(limits.max_mesh_file_mb)")


def _user_model_names(paths: Sequence[str]) -> dict[str, str]:
    """"user/<file stem>" per path; the whole path (without suffix) where two files share a stem."""
    stems = [Path(path).stem for path in paths]
    return {
        path: f"user/{stem}" if stems.count(stem) == 1 else f"user/{Path(path).with_suffix('').as_posix().lstrip('/')}"
        for path, stem in zip(paths, stems)
    }
