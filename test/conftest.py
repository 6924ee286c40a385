"""Shared test settings: a private object cache, loopback-only ROS discovery, small test objects."""
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
for package in ("packing_sim", "packing_planner", "packing_msgs_py"):
    sys.path.insert(0, str(ROOT / "src" / package))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("PACKING_FP32", "1")  # the learned policies run in fp32 in tests (bf16 can flip near-ties)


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


def as_hard(instance):
    """The same instance, its model marked hard-shaped (the pool's easy/hard rule)."""
    import dataclasses

    from packing_sim.object_model import ObjectInstance

    return ObjectInstance(instance.instance_id, dataclasses.replace(instance.model, difficulty="hard"), instance.scale)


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


@pytest.fixture
def slab_with_taller_collision(make_model):
    """A 2 cm slab whose collision shape is a 4 cm box of the same footprint: the geometries' heightmaps differ."""
    import dataclasses

    import trimesh

    slab = trimesh.creation.box(extents=(0.1, 0.06, 0.02))
    slab.apply_translation((0, 0, 0.01))
    tall = trimesh.creation.box(extents=(0.1, 0.06, 0.04))
    tall.apply_translation((0, 0, 0.02))
    parts = make_model("slab_parts", slab, parts=[tall])
    return dataclasses.replace(make_model("slab", slab), collision_path=parts.collision_path)


def _ell():
    import trimesh

    leg = trimesh.creation.box(extents=(0.03, 0.09, 0.08))
    leg.apply_translation((0.045, 0, 0.04))
    foot = trimesh.creation.box(extents=(0.12, 0.09, 0.02))
    foot.apply_translation((0, 0, 0.01))
    return trimesh.util.concatenate([leg, foot])


def _wedge():
    import numpy as np
    import trimesh

    corners = [(x, y, z) for y in (0.0, 0.09) for x, z in ((0.0, 0.0), (0.14, 0.0), (0.0, 0.07))]
    return trimesh.convex.convex_hull(np.array(corners))


def shape_case(folder, items: int = 14):
    """`items` instances of 8 shapes (boxes, a pole too long for the box, a can, an L, a wedge), meshes in
    `folder`, already in their canonical frame (bounding box centred in x and y, lowest point at z = 0)."""
    import numpy as np
    import trimesh

    from packing_sim.object_model import ObjectInstance, ObjectModel

    meshes = {
        "brick": lambda: trimesh.creation.box(extents=(0.12, 0.08, 0.06)),
        "tray": lambda: trimesh.creation.box(extents=(0.20, 0.10, 0.04)),
        "cube": lambda: trimesh.creation.box(extents=(0.07, 0.07, 0.07)),
        "slab": lambda: trimesh.creation.box(extents=(0.16, 0.12, 0.03)),
        "pole": lambda: trimesh.creation.box(extents=(0.45, 0.05, 0.05)),
        "can": lambda: trimesh.creation.cylinder(radius=0.04, height=0.10, sections=24),
        "ell": _ell,
        "wedge": _wedge,
    }
    models = []
    for name, make in meshes.items():
        mesh = make()
        low, high = mesh.bounds
        mesh.apply_translation((-(low[0] + high[0]) / 2, -(low[1] + high[1]) / 2, -low[2]))
        path = Path(folder) / f"{name}.stl"
        mesh.export(path)
        extents = tuple(float(v) for v in mesh.extents)
        volume = float(mesh.volume)
        models.append(ObjectModel(
            f"test/{name}", "", str(path), "", volume, extents, tuple(float(v) for v in mesh.center_mass),
            volume / float(np.prod(extents)), 1.0, min(extents) / max(extents), True, "easy",
        ))
    scales = (1.0, 1.1, 0.9, 1.2, 1.0, 0.8)
    return [ObjectInstance(i, models[i % len(models)], scales[i % len(scales)]) for i in range(items)]


class RecordingPolicy:
    """A placement policy that remembers its last choice (for AnalyticSimulator)."""

    def __init__(self, policy) -> None:
        self.policy, self.name, self.last = policy, policy.name, None

    def choose(self, box_heightmap, heightmaps):
        self.last = self.policy.choose(box_heightmap, heightmaps)
        return self.last


class AnalyticSimulator:
    """No physics: the recorded choice lands exactly as planned; every third object counts as unstable."""

    def __init__(self, recorder: RecordingPolicy, box_shape) -> None:
        import numpy as np

        self.recorder = recorder
        self.heightmap = np.zeros(box_shape, np.float32)

    def place(self, instance, position, quaternion):
        import numpy as np

        from packing_planner.geometry.box_heightmap import place_on_heightmap
        from packing_sim.simulator import PlacementOutcome

        c = self.recorder.last
        self.heightmap = place_on_heightmap(self.heightmap, c.heightmaps, c.row, c.col, c.z)
        stable = instance.instance_id % 3 != 0
        return PlacementOutcome(np.asarray(position), np.asarray(quaternion), 0.0, 0.0, stable, True, 0.0)

    def scan_heightmap(self):
        return self.heightmap


def box_models(folder, config, extents=((0.10, 0.08, 0.05), (0.06, 0.06, 0.06), (0.14, 0.07, 0.04))):
    """Pool models of cuboid STL files written to `folder`, one per extents (m)."""
    import trimesh

    from packing_planner.evaluation.cases import load_set

    for i, size in enumerate(extents):
        trimesh.creation.box(extents=size).export(folder / f"box{i}.stl")
    return load_set(config, "all", folder, progress=False)[1]


@pytest.fixture(scope="module")
def mesh_paths(tmp_path_factory) -> list[str]:
    """The ROS tests' small meshes (see ros_suite.SHAPES)."""
    from ros_suite import write_meshes

    return write_meshes(tmp_path_factory.mktemp("ros-meshes"))


@pytest.fixture(scope="module")
def suite(mesh_paths):
    """A node suite on its own ROS domain for one test module; its nodes must stop cleanly."""
    from ros_suite import NODE_PARAMETERS, domain_id, start_suite, stop_suite

    running = start_suite(domain_id(0), mesh_paths, NODE_PARAMETERS)
    yield running
    codes = stop_suite(running)
    assert codes == {"sim_node": 0, "worker_node": 0, "manager_node": 0}, running.logs()


def check_checkpoint_rules(monkeypatch, tmp_path, table: dict, policy: str, method: str, config, tiny: Path,
                           load, loaded_path, net_name: str) -> None:
    """What every learned policy's checkpoints must do: the shipped one is the default, bad files are refused.

    `table`/`policy` name its registry entry (SEQUENCES/"sp"), `method` a method that uses it, `tiny` a
    trained tiny checkpoint, `load` its loader, `loaded_path(policies)` the file the method's built
    policies loaded, and `net_name` the network its wrong-width error names.
    """
    from dataclasses import replace

    import torch

    from packing_planner.policies.methods import CheckpointError, make_method

    monkeypatch.setitem(table, policy, replace(table[policy], shipped=tmp_path / "none.pt"))
    with pytest.raises(CheckpointError, match="learned: give the checkpoint"):
        make_method(method, config)  # no checkpoint given and none shipped
    monkeypatch.setitem(table, policy, replace(table[policy], shipped=tiny))
    assert loaded_path(make_method(method, config)) == tiny  # the shipped one is the default
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="corrupt.pt cannot be read"):
        load(corrupt)
    saved = torch.load(tiny, weights_only=False)
    wrong = tmp_path / "wrong.pt"
    torch.save({**saved, "train_config": {**saved["train_config"], "width": 8}}, wrong)
    with pytest.raises(CheckpointError, match=f"wrong.pt does not fit {net_name} of width 8"):
        load(wrong)
