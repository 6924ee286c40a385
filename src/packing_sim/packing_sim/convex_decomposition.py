"""Collision shapes for physics: convex parts of a canonical mesh, cached on disk.

The collision file is an OBJ with one `o` group per convex part, in the
canonical frame, metres. `pybullet.createCollisionShape(GEOM_MESH, fileName=...)`
turns such a file into a compound of convex hulls (one child shape per group;
measured, see test_object_library), while a single-group concave OBJ would
become its convex hull. Rules:
- models whose canonical mesh is already split into convex parts (pybullet
  random_urdfs, teddy) use that file as it is;
- models with convexity >= pool.convex_enough use their convex hull alone;
- the others are decomposed by V-HACD (vhacdx) in a separate process with a
  timeout, since the native code can crash or hang; on failure the convex hull
  is used, a warning is logged, and the hull is cached in place of the parts
  (delete the cache entry to retry).
"""
from __future__ import annotations

import logging
import multiprocessing
from multiprocessing.context import BaseContext
from pathlib import Path

import numpy as np
import vhacdx

from packing_sim.config import PoolConfig
from packing_sim.mesh_cache import bytes_digest, cache_key, write_obj_parts
from packing_sim.mesh_sources import MeshSource
from packing_sim.object_model import MeshError, ObjectModel

LOG = logging.getLogger(__name__)

DECOMPOSITION_VERSION = 1  # bump when the decomposition below changes its results
DECOMPOSITION_TIMEOUT = 120.0  # seconds of wall time for one V-HACD run (1-5 s per YCB mesh)
MAX_VERTICES_PER_HULL = 32
WORKER_MODULES = ["packing_sim.mesh_preprocess", "packing_sim.convex_decomposition"]


def process_context() -> BaseContext:
    """Start method for worker processes: a fork server with the mesh modules preloaded.

    Forking from a clean server process is safe even when the caller runs
    threads (ROS executors, tqdm) and avoids re-importing trimesh per process.
    """
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(WORKER_MODULES)
    return context


def collision_file(model: ObjectModel, source: MeshSource | None, pool: PoolConfig, cache: Path) -> str:
    """Path of the model's convex-part collision OBJ, computed once and cached.

    With `source=None` a canonical mesh of several `o` groups is taken to be
    convex parts already (only convex-part sources are written that way).
    """
    try:
        mesh_bytes = Path(model.mesh_path).read_bytes()
    except OSError as err:
        raise MeshError(
            model.mesh_path, f"canonical mesh of {model.name} is unreadable ({err.strerror}); run load_pool again"
        ) from err
    already_parts = source.convex_parts if source is not None else _object_groups(mesh_bytes) > 1
    if already_parts:
        return model.mesh_path
    method = "hull" if _convexity(model) >= pool.convex_enough else "vhacd"
    params: dict[str, object] = {"method": method, "version": DECOMPOSITION_VERSION}
    if method == "vhacd":
        params.update(
            max_hulls=pool.decomposition_max_hulls,
            resolution=pool.decomposition_resolution,
            max_vertices=MAX_VERTICES_PER_HULL,
        )
    path = Path(cache) / "collision" / f"{cache_key(bytes_digest(mesh_bytes), params)}.obj"
    if path.exists():
        return str(path)
    if method == "vhacd" and _decompose_in_subprocess(model, pool, path):
        return str(path)
    hull = model.mesh.convex_hull
    write_obj_parts(path, [(hull.vertices, hull.faces)])
    return str(path)


def _convexity(model: ObjectModel) -> float:
    """volume / convex-hull volume: the pool's value, or from the mesh for a model that lacks it (a catalog entry
    over ROS), so that every node decomposes an object as the pool did."""
    if np.isfinite(model.convexity):
        return model.convexity
    return min(1.0, model.volume / model.mesh.convex_hull.volume)


def _object_groups(obj_bytes: bytes) -> int:
    return obj_bytes.count(b"\no ") + obj_bytes.startswith(b"o ")


def _decompose_in_subprocess(model: ObjectModel, pool: PoolConfig, path: Path) -> bool:
    """Run V-HACD in a child process that writes `path`; False (and a warning) on failure."""
    mesh = model.mesh
    process = process_context().Process(
        target=_decompose,
        args=(
            np.asarray(mesh.vertices, dtype=np.float64),
            np.asarray(mesh.faces, dtype=np.uint32),
            pool.decomposition_max_hulls,
            pool.decomposition_resolution,
            str(path),
        ),
        daemon=True,
    )
    process.start()
    process.join(DECOMPOSITION_TIMEOUT)
    if process.is_alive():
        process.kill()
        process.join()
        problem = f"timed out after {DECOMPOSITION_TIMEOUT:.0f} s"
    elif process.exitcode != 0:
        problem = f"failed (exit code {process.exitcode})"
    elif not path.exists():
        problem = "gave no convex part"
    else:
        return True
    LOG.warning("convex decomposition of %s %s; using its convex hull for physics", model.name, problem)
    return False


def _decompose(vertices: np.ndarray, faces: np.ndarray, max_hulls: int, resolution: int, path: str) -> None:
    """Child process body: V-HACD, then write the hulls as a multi-part OBJ."""
    hulls = vhacdx.compute_vhacd(
        vertices,
        faces,
        maxConvexHulls=max_hulls,
        resolution=resolution,
        maxNumVerticesPerCH=MAX_VERTICES_PER_HULL,
    )
    parts = [(hull_vertices, hull_faces) for hull_vertices, hull_faces in hulls if len(hull_faces) >= 4]
    if parts:
        write_obj_parts(Path(path), parts)
