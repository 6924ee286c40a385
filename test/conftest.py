"""Shared test settings: a private object cache, loopback-only ROS discovery, small test objects."""
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
for package in ("packing_sim", "packing_planner", "packing_msgs_py"):
    sys.path.insert(0, str(ROOT / "src" / package))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture(scope="session", autouse=True)
def _object_cache(tmp_path_factory):
    """Tests never read or write the user's object cache."""
    if "PACKING_TEST_CACHE_DIR" in os.environ:
        os.environ["PACKING_CACHE_DIR"] = os.environ["PACKING_TEST_CACHE_DIR"]
    else:
        os.environ["PACKING_CACHE_DIR"] = str(tmp_path_factory.mktemp("packing-cache"))
    yield


@pytest.fixture
def tiny_instances():
    """Three instances whose bounding-box and mesh-volume orders differ."""
    from packing_sim.object_model import ObjectInstance, ObjectModel

    def model(name, extents, volume):
        bbox = float(extents[0] * extents[1] * extents[2])
        return ObjectModel(
            name=f"test/{name}", source_path="", mesh_path="", collision_path="", volume=volume,
            extents=extents, center_of_mass=(0.0, 0.0, extents[2] / 2), bbox_fill=volume / bbox,
            convexity=1.0, thinness=min(extents) / max(extents), watertight=True, difficulty="easy",
        )

    bowl = model("bowl", (0.16, 0.16, 0.05), 0.0003)  # large box, little volume
    brick = model("brick", (0.10, 0.08, 0.06), 0.00048)
    cube = model("cube", (0.05, 0.05, 0.05), 0.000125)
    return [ObjectInstance(0, cube, 1.0), ObjectInstance(1, bowl, 1.0), ObjectInstance(2, brick, 1.0)]


@pytest.fixture
def make_model(tmp_path):
    """Factory: an easy ObjectModel whose mesh and collision OBJ are `mesh` (or its convex `parts`)."""
    import numpy as np
    import trimesh

    from packing_sim.object_model import ObjectModel

    def make(name, mesh, parts=None):
        path = tmp_path / f"{name}.obj"
        if parts is None:
            mesh.export(path)
        else:  # one `o` group per convex part, as the preprocessing writes them
            scene = trimesh.Scene({f"part{i}": part for i, part in enumerate(parts)})
            path.write_text(trimesh.exchange.obj.export_obj(scene, include_normals=False))
        extents = mesh.extents
        return ObjectModel(
            name=name,
            source_path=str(path),
            mesh_path=str(path),
            collision_path=str(path),
            volume=float(mesh.volume),
            extents=tuple(float(v) for v in extents),
            center_of_mass=tuple(float(v) for v in mesh.center_mass),
            bbox_fill=float(mesh.volume / np.prod(extents)),
            convexity=float(mesh.volume / mesh.convex_hull.volume),
            thinness=float(extents.min() / extents.max()),
            watertight=bool(mesh.is_watertight),
            difficulty="easy",
        )

    return make
