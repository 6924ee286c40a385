"""packing_sim.case_spec: a request's way of naming objects -> physics-ready instances, or a clear error."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from packing_sim.case_spec import CaseSpec, CaseSpecError, build_case, check_case_spec, physics_ready
from packing_sim.config import CaseConfig, LimitsConfig, PoolConfig
from packing_planner.settings import PackingConfig

CONFIG = PackingConfig()


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("PACKING_CACHE_DIR", str(tmp_path / "cache"))


@pytest.fixture
def mesh_files(tmp_path) -> list[str]:
    """A cuboid, a cylinder and a smaller cuboid in three formats (metres)."""
    folder = tmp_path / "meshes"
    folder.mkdir()
    meshes = {
        "brick.stl": trimesh.creation.box(extents=(0.10, 0.08, 0.05)),
        "can.obj": trimesh.creation.cylinder(radius=0.035, height=0.11, sections=24),
        "cube.ply": trimesh.creation.box(extents=(0.08, 0.08, 0.08)),
    }
    for name, mesh in meshes.items():
        mesh.export(folder / name)
    return [str(folder / name) for name in meshes]


def test_mesh_paths_give_one_instance_per_path_in_order_ready_for_physics(mesh_files):
    instances, errors = build_case(CONFIG, CaseSpec(mesh_paths=tuple(mesh_files)))
    assert errors == []
    assert [i.instance_id for i in instances] == [0, 1, 2]
    assert [i.model.name for i in instances] == ["user/brick", "user/can", "user/cube"]
    assert all(i.scale == 1.0 for i in instances)
    assert all(Path(i.model.collision_path).is_file() for i in instances)
    assert sorted(instances[0].extents) == pytest.approx([0.05, 0.08, 0.10], abs=1e-6)
    assert instances[1].volume == pytest.approx(np.pi * 0.035**2 * 0.11, rel=0.03)


def test_mesh_scale_turns_millimetre_files_into_metres(tmp_path):
    path = tmp_path / "brick_mm.stl"
    trimesh.creation.box(extents=(100.0, 80.0, 50.0)).export(path)
    (instance,), _ = build_case(CONFIG, CaseSpec(mesh_paths=(str(path),), mesh_scale=0.001))
    assert sorted(instance.extents) == pytest.approx([0.05, 0.08, 0.10], abs=1e-6)


def test_a_missing_or_broken_file_is_reported_by_name_and_the_rest_go_on(mesh_files, tmp_path):
    broken = tmp_path / "broken.obj"
    broken.write_text("v 0 0 0\nf 1 2 3\nthis is not a mesh\n")
    missing = tmp_path / "nowhere.stl"
    instances, errors = build_case(CONFIG, CaseSpec(mesh_paths=(mesh_files[0], str(missing), str(broken))))
    assert [i.model.name for i in instances] == ["user/brick"]
    assert [error.name for error in errors] == [str(missing), str(broken)]
    assert "cannot read the file" in str(errors[0]) and str(missing) in str(errors[0])
    assert str(broken) in str(errors[1])


def test_oversized_specs_and_files_are_refused_with_the_limit_named(mesh_files, tmp_path):
    limits = LimitsConfig(max_items=10, max_mesh_file_mb=0.0001)
    config = PackingConfig(limits=limits)
    for spec in (CaseSpec(items=11), CaseSpec(mesh_paths=tuple(mesh_files) * 4)):
        with pytest.raises(CaseSpecError, match="the limit is 10 .limits.max_items."):
            build_case(config, spec)
    with pytest.raises(CaseSpecError, match="limited to 0.0001 MB .limits.max_mesh_file_mb."):
        build_case(config, CaseSpec(mesh_paths=(mesh_files[0],)))
    with pytest.raises(CaseSpecError, match="triangles; the limit is 4 .limits.max_mesh_faces."):
        build_case(PackingConfig(limits=LimitsConfig(max_mesh_faces=4)), CaseSpec(mesh_paths=(mesh_files[0],)))
    text = tmp_path / "notes.txt"
    text.write_text("v 0 0 0\n")
    with pytest.raises(CaseSpecError, match="is not a mesh file: expected one of .obj, .stl"):
        build_case(CONFIG, CaseSpec(mesh_paths=(str(text),)))


def test_no_usable_mesh_file_raises_naming_them(tmp_path):
    missing = tmp_path / "nowhere.stl"
    with pytest.raises(CaseSpecError, match="none of the 1 mesh files is usable.*nowhere.stl"):
        build_case(CONFIG, CaseSpec(mesh_paths=(str(missing),)))


def test_items_draws_that_many_from_the_named_meshes_with_the_seed(mesh_files):
    cases = CaseConfig(scale_min=0.9, scale_max=1.1)
    config = PackingConfig(cases=cases)
    first, _ = build_case(config, CaseSpec(mesh_paths=tuple(mesh_files), items=7, seed=4))
    again, _ = build_case(config, CaseSpec(mesh_paths=tuple(mesh_files), items=7, seed=4))
    other, _ = build_case(config, CaseSpec(mesh_paths=tuple(mesh_files), items=7, seed=5))
    assert [i.instance_id for i in first] == list(range(7))
    assert [(i.model.name, i.scale) for i in first] == [(i.model.name, i.scale) for i in again]
    assert [(i.model.name, i.scale) for i in first] != [(i.model.name, i.scale) for i in other]
    assert all(0.9 <= i.scale <= 1.1 for i in first)
    assert {i.model.name for i in first} <= {"user/brick", "user/can", "user/cube"}


def test_files_sharing_a_stem_get_distinct_names(tmp_path):
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        trimesh.creation.box(extents=(0.05, 0.05, 0.05)).export(tmp_path / folder / "box.stl")
    instances, _ = build_case(CONFIG, CaseSpec(mesh_paths=(str(tmp_path / "a/box.stl"), str(tmp_path / "b/box.stl"))))
    names = [i.model.name for i in instances]
    assert len(set(names)) == 2 and all(name.startswith("user/") and name.endswith("/box") for name in names)


def test_pool_names_give_one_instance_per_listed_name():
    instances, errors = build_case(CONFIG, CaseSpec(object_names=("ycb/003_cracker_box", "ycb/003_cracker_box")))
    assert errors == []
    assert [(i.instance_id, i.model.name, i.scale) for i in instances] == [
        (0, "ycb/003_cracker_box", 1.0), (1, "ycb/003_cracker_box", 1.0)]
    assert Path(instances[0].model.collision_path).is_file()


def test_unknown_pool_name_raises_naming_it():
    with pytest.raises(CaseSpecError, match="ycb/999_teapot"):
        build_case(CONFIG, CaseSpec(object_names=("ycb/999_teapot",)))


def test_an_empty_object_set_raises_naming_the_set():
    only_hard = PackingConfig(pool=PoolConfig(sources=("pybullet",), pybullet_random_urdfs=0, easy_min_bbox_fill=2.0))
    with pytest.raises(CaseSpecError, match="'easy' object set is empty"):
        build_case(only_hard, CaseSpec(object_set="easy", items=3))


@pytest.mark.parametrize(
    ("spec", "problem"),
    [
        (CaseSpec(object_names=("ycb/003_cracker_box",), mesh_paths=("a.stl",)), "one way only"),
        (CaseSpec(items=-1), "items must be 0 or more"),
        (CaseSpec(seed=-3), "seed must be 0 or more"),
        (CaseSpec(object_set="medium"), "unknown object set 'medium'"),
        (CaseSpec(mesh_paths=("a.stl",), mesh_scale=0.0), "mesh_scale must be positive"),
        (CaseSpec(object_names=("",)), "empty strings"),
    ],
)
def test_malformed_specs_are_rejected_before_any_mesh_is_read(spec, problem):
    with pytest.raises(CaseSpecError, match=problem):
        check_case_spec(spec)
    with pytest.raises(CaseSpecError, match=problem):
        build_case(CONFIG, spec)


def test_physics_ready_keeps_ids_and_scales_and_shares_one_decomposition_per_model(mesh_files):
    instances, _ = build_case(CONFIG, CaseSpec(mesh_paths=(mesh_files[1],), items=3, seed=0))
    again = physics_ready(instances, CONFIG)
    assert [(i.instance_id, i.scale) for i in again] == [(i.instance_id, i.scale) for i in instances]
    assert len({i.model.collision_path for i in again}) == 1
