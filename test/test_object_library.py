"""Object library: mesh sources, preprocessing and its cache, easy/hard sets, cases, collision files."""
from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np
import pybullet
import pybullet_data
import pytest
import trimesh

from packing_sim import convex_decomposition, mesh_preprocess
from packing_sim.config import CaseConfig, PoolConfig
from packing_planner.settings import PackingConfig
from packing_sim.mesh_cache import read_obj_parts, write_obj_parts
from packing_sim.mesh_preprocess import analyse_mesh
from packing_sim.mesh_sources import (
    MeshSource,
    ObjectSourceError,
    pybullet_sources,
    urdf_mesh_scale,
    user_sources,
    ycb_sources,
)
from packing_sim.object_model import ObjectModel
from packing_sim.object_sets import cache_dir, draw_case, load_pool, pool_table, with_collision

CONFIG = PackingConfig()
PYBULLET_NAMED = tuple(s.name for s in pybullet_sources(0))


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    """Every test starts from an empty preprocessing cache."""
    monkeypatch.setenv("PACKING_CACHE_DIR", str(tmp_path / "cache"))


def box_mesh(extents, rotation_seed: int | None = None, offset=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    mesh = trimesh.creation.box(extents=extents)
    if rotation_seed is not None:
        angles = np.random.default_rng(rotation_seed).random(3)
        mesh.apply_transform(trimesh.transformations.random_rotation_matrix(angles))
    mesh.apply_translation(offset)
    return mesh


def u_shape() -> trimesh.Trimesh:
    """A 10 cm U: a 2 cm base and two 2 cm pillars (three closed boxes touching face to face)."""
    base = box_mesh((0.10, 0.10, 0.02), offset=(0, 0, 0.01))
    pillars = [box_mesh((0.02, 0.10, 0.08), offset=(x, 0, 0.06)) for x in (-0.04, 0.04)]
    return trimesh.util.concatenate([base, *pillars])


def write_meshes(folder: Path, meshes: dict[str, trimesh.Trimesh]) -> Path:
    for relative, mesh in meshes.items():
        (folder / relative).parent.mkdir(parents=True, exist_ok=True)
        mesh.export(folder / relative)
    return folder


def analysed(mesh: trimesh.Trimesh, tmp_path: Path, name: str = "object.stl", scale: float = 1.0) -> ObjectModel:
    path = tmp_path / "meshes" / name
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh.export(path)
    source = MeshSource(f"user/{Path(name).stem}", str(path), scale, False)
    return analyse_mesh(source, CONFIG.pool, CONFIG.box, cache_dir())


# --- sources -------------------------------------------------------------------------------------


def test_user_sources_are_found_recursively_with_names_and_scale(tmp_path):
    box = box_mesh((0.05, 0.04, 0.03))
    folder = write_meshes(tmp_path / "objects", {"a.obj": box, "sub/b.STL": box, "sub/deeper/c.ply": box,
                                                 "dup.obj": box, "dup.stl": box})
    (folder / "notes.txt").write_text("not a mesh")
    sources = user_sources(folder, mesh_scale=0.001)
    assert [s.name for s in sources] == ["user/a", "user/dup.obj", "user/dup.stl", "user/sub/b", "user/sub/deeper/c"]
    assert all(s.scale == 0.001 and not s.convex_parts and Path(s.path).is_file() for s in sources)


def test_missing_or_empty_objects_folder_raises_naming_the_folder(tmp_path):
    missing = tmp_path / "nowhere"
    with pytest.raises(ObjectSourceError, match=str(missing)):
        load_pool(CONFIG, objects_dir=missing)
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "readme.md").write_text("no meshes here")
    with pytest.raises(ObjectSourceError, match=str(empty)):
        load_pool(CONFIG, objects_dir=empty)
    with pytest.raises(ObjectSourceError, match="mesh_scale"):
        user_sources(tmp_path, mesh_scale=0.0)


def test_ycb_sources_list_the_78_meshes():
    sources = ycb_sources()
    assert len(sources) == 78
    assert all(s.name == f"ycb/{Path(s.path).stem}" and Path(s.path).is_file() and s.scale == 1.0 for s in sources)


def test_pybullet_sources_take_the_urdf_scale():
    sources = {s.name: s for s in pybullet_sources(3)}
    assert set(sources) == set(PYBULLET_NAMED) | {f"pybullet/random_urdfs/00{i}" for i in range(3)}
    assert sources["pybullet/duck"].scale == pytest.approx(0.05)
    assert sources["pybullet/teddy"].convex_parts and sources["pybullet/teddy"].scale == pytest.approx(0.1)
    random_urdf = sources["pybullet/random_urdfs/002"]
    assert random_urdf.convex_parts and random_urdf.scale == pytest.approx(0.015)
    assert all(Path(s.path).is_file() for s in sources.values())


def test_non_uniform_urdf_scale_is_rejected(tmp_path):
    jenga = Path(pybullet_data.getDataPath()) / "jenga" / "jenga.urdf"
    with pytest.raises(ObjectSourceError, match="non-uniformly"):
        urdf_mesh_scale(jenga, "jenga.obj")
    urdf = tmp_path / "thing.urdf"
    urdf.write_text('<robot name="r"><link name="l"><visual><geometry><mesh filename="thing.obj" scale="2 2 2"/>'
                    "</geometry></visual></link></robot>")
    assert urdf_mesh_scale(urdf, "thing.obj") == 2.0
    with pytest.raises(ObjectSourceError, match="other.obj"):
        urdf_mesh_scale(urdf, "other.obj")


# --- preprocessing -------------------------------------------------------------------------------


def test_tilted_box_in_millimetres_lands_in_its_canonical_frame(tmp_path):
    tilted = box_mesh((100.0, 60.0, 30.0), rotation_seed=3, offset=(500.0, -200.0, 40.0))
    model = analysed(tilted, tmp_path, scale=0.001)
    assert model.extents == pytest.approx((0.10, 0.06, 0.03), abs=1e-6)  # flat on its largest face, long side on x
    assert model.volume == pytest.approx(0.10 * 0.06 * 0.03, rel=1e-6)
    assert model.center_of_mass == pytest.approx((0.0, 0.0, 0.015), abs=1e-6)
    assert (model.bbox_fill, model.convexity) == pytest.approx((1.0, 1.0), abs=1e-6)
    assert model.thinness == pytest.approx(0.3)
    assert model.watertight and model.difficulty == "easy" and model.collision_path == ""
    canonical = model.mesh
    assert model.mesh_path.endswith(".obj")
    assert canonical.bounds == pytest.approx(np.array([[-0.05, -0.03, 0.0], [0.05, 0.03, 0.03]]), abs=1e-6)


def test_puck_rests_flat_and_pencil_rests_on_its_side(tmp_path):
    puck = analysed(trimesh.creation.cylinder(radius=0.05, height=0.05, sections=32), tmp_path, "puck.stl")
    assert puck.extents[2] == pytest.approx(0.05, abs=1e-4)
    assert min(puck.extents[:2]) > 0.09
    pencil = analysed(trimesh.creation.cylinder(radius=0.01, height=0.15, sections=32), tmp_path, "pencil.stl")
    assert pencil.extents[0] == pytest.approx(0.15, abs=1e-4)
    assert pencil.extents[2] < 0.021


def test_ycb_bowl_scan_is_repaired_and_rests_upright():
    model = load_pool(CONFIG, names=["ycb/024_bowl"]).by_name("ycb/024_bowl")
    assert not model.watertight  # the scan has pinched, non-manifold flaps
    mesh = model.mesh
    assert mesh.is_watertight  # the canonical mesh is the repaired one, decimated
    assert len(mesh.faces) <= CONFIG.pool.max_faces * 1.05
    assert model.volume == pytest.approx(mesh.volume, rel=0.05)  # volume is from the full mesh
    assert 0 < model.volume < 0.1 * mesh.convex_hull.volume  # a thin shell, not a filled dome
    hits, _, _ = mesh.ray.intersects_location([[0.0, 0.0, 1.0]], [[0.0, 0.0, -1.0]])
    assert hits[:, 2].max() < 0.2 * model.extents[2]  # looking down into the bowl: it is upright


def test_mesh_with_a_hole_is_closed_and_keeps_its_volume(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    around_first_vertex = np.flatnonzero((sphere.faces == 0).any(axis=1))
    holed = trimesh.Trimesh(sphere.vertices, np.delete(sphere.faces, around_first_vertex, axis=0), process=False)
    assert len(around_first_vertex) >= 5 and not holed.is_watertight
    model = analysed(holed, tmp_path, "holed.ply")
    assert not model.watertight
    assert model.volume == pytest.approx(sphere.volume, rel=0.01)
    assert model.mesh.is_watertight


def test_back_to_back_flap_cancels_out(tmp_path):
    box = box_mesh((0.08, 0.06, 0.04))
    flap = np.array([[0, 1, 2], [0, 2, 1]]) + len(box.vertices)
    vertices = np.vstack([box.vertices, [[0.0, 0.0, 0.02], [0.03, 0.0, 0.05], [0.0, 0.02, 0.05]]])
    flapped = trimesh.Trimesh(vertices, np.vstack([box.faces, flap]), process=False)
    model = analysed(flapped, tmp_path, "flapped.stl")
    assert model.volume == pytest.approx(box.volume, rel=1e-6)  # STL stores float32
    assert model.extents == pytest.approx((0.08, 0.06, 0.04), abs=1e-7)  # the flap is gone


def test_overlapping_shells_take_the_union_volume_from_voxels(tmp_path):
    side = 0.06
    cube, shifted = box_mesh((side, side, side)), box_mesh((side, side, side), offset=(side / 2, 0, 0))
    pair = trimesh.util.concatenate([cube, shifted])
    model = analysed(pair, tmp_path, "pair.stl")
    assert model.volume == pytest.approx(1.5 * side**3, rel=0.02)
    assert model.center_of_mass[:2] == pytest.approx((0.0, 0.0), abs=side / 100)


def test_random_urdf_parts_move_to_the_canonical_frame():
    source = pybullet_sources(1)[-1]
    model = analyse_mesh(source, CONFIG.pool, CONFIG.box, cache_dir())
    raw_parts = read_obj_parts(source.path)
    canonical_parts = read_obj_parts(model.mesh_path)
    assert len(canonical_parts) == len(raw_parts) > 1
    bounds = model.mesh.bounds
    assert bounds[0][2] == pytest.approx(0.0, abs=1e-9)
    assert (bounds[0][:2] + bounds[1][:2]) == pytest.approx((0.0, 0.0), abs=1e-9)
    raw_hull = trimesh.convex.convex_hull(np.vstack([v for v, _ in raw_parts]) * source.scale)
    assert model.mesh.convex_hull.volume == pytest.approx(raw_hull.volume, rel=1e-6)  # rigid motion only
    assert model.volume <= raw_hull.volume and model.convexity < 1.0


def test_bad_meshes_are_reported_per_file_and_the_pool_keeps_going(tmp_path):
    folder = write_meshes(tmp_path / "objects", {
        "good.stl": box_mesh((0.10, 0.05, 0.04)),
        "long_but_fits.stl": box_mesh((0.38, 0.05, 0.05)),
        "huge.stl": box_mesh((0.50, 0.45, 0.10)),
        "tiny.stl": box_mesh((0.01, 0.01, 0.01)),
    })
    (folder / "garbage.stl").write_bytes(b"\x00\x01 definitely not an STL file" * 7)
    (folder / "empty.obj").write_text("")
    square = trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]], [[0, 1, 2], [0, 2, 3]])
    square.apply_transform(trimesh.transformations.rotation_matrix(0.7, [1, 2, 3]))  # flat, but not axis-aligned
    square.export(folder / "flat.obj")
    (folder / "nan.obj").write_text("v 0 0 0\nv 0.1 0 0\nv nan 0.1 0\nv 0 0 0.1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
    pool = load_pool(CONFIG, objects_dir=folder)
    assert [m.name for m in pool.models] == ["user/good", "user/long_but_fits"]  # tiny: under min_largest_side
    problems = {Path(error.split(": ")[0]).name: error for error in pool.errors}
    assert set(problems) == {"garbage.stl", "empty.obj", "flat.obj", "nan.obj", "huge.stl"}
    assert "no triangles" in problems["garbage.stl"] and "no triangles" in problems["empty.obj"]
    assert "flat" in problems["flat.obj"]
    assert "non-finite" in problems["nan.obj"]
    assert "too large" in problems["huge.stl"]


def test_warm_cache_skips_the_analysis_and_new_bytes_invalidate_it(tmp_path, monkeypatch):
    path = tmp_path / "objects" / "box.stl"
    path.parent.mkdir()
    box_mesh((0.10, 0.05, 0.04)).export(path)
    first = load_pool(CONFIG, objects_dir=path.parent).models[0]

    def no_analysis(*args):
        raise AssertionError("a warm cache must not analyse again")

    monkeypatch.setattr(mesh_preprocess, "_canonicalise", no_analysis)
    assert load_pool(CONFIG, objects_dir=path.parent).models[0] == first
    monkeypatch.undo()
    box_mesh((0.12, 0.05, 0.04)).export(path)
    second = load_pool(CONFIG, objects_dir=path.parent).models[0]
    assert second.mesh_path != first.mesh_path
    assert second.extents[0] == pytest.approx(0.12)


def test_parallel_workers_give_the_serial_result(tmp_path, monkeypatch):
    folder = write_meshes(tmp_path / "objects", {
        "box.stl": box_mesh((0.10, 0.05, 0.04), rotation_seed=1),
        "puck.stl": trimesh.creation.cylinder(radius=0.04, height=0.03),
        "u.stl": u_shape(),
    })
    serial = load_pool(CONFIG, objects_dir=folder, workers=1)
    monkeypatch.setenv("PACKING_CACHE_DIR", str(tmp_path / "other_cache"))
    parallel = load_pool(CONFIG, objects_dir=folder, workers=2, progress=True)
    assert [m.name for m in parallel.models] == [m.name for m in serial.models]
    for a, b in zip(serial.models, parallel.models):
        assert (a.volume, a.extents, a.difficulty) == (b.volume, b.extents, b.difficulty)


# --- pool, sets, cases ---------------------------------------------------------------------------


def test_easy_and_hard_sets_follow_shape_regularity():
    easy = ["ycb/003_cracker_box", "ycb/005_tomato_soup_can", "ycb/013_apple"]
    hard = ["ycb/024_bowl", "ycb/025_mug", "ycb/035_power_drill", "ycb/037_scissors", "ycb/048_hammer"]
    pool = load_pool(CONFIG, names=easy + hard)
    assert [m.name for m in pool.subset("easy")] == easy
    assert [m.name for m in pool.subset("hard")] == sorted(hard)
    assert len(pool.subset("all")) == len(easy) + len(hard)
    strict = load_pool(CONFIG.replace(pool=PoolConfig(easy_min_convexity=0.995)), names=easy)
    assert strict.subset("easy") == []  # the label follows the thresholds without a new analysis



def test_easy_set_leaves_out_easy_shapes_under_the_volume_floor():
    names = ["ycb/003_cracker_box", "ycb/009_gelatin_box", "ycb/026_sponge", "ycb/025_mug"]
    pool = load_pool(CONFIG, names=names)
    volumes = {m.name: m.volume for m in pool.models}
    assert volumes["ycb/026_sponge"] < CONFIG.pool.easy_min_volume < volumes["ycb/003_cracker_box"]
    assert [m.name for m in pool.subset("easy")] == ["ycb/003_cracker_box"]  # gelatin box and sponge are too small
    assert [m.name for m in pool.subset("hard")] == ["ycb/025_mug"]  # small easy shapes do not become hard
    assert len(pool.subset("all")) == 4
    unfiltered = load_pool(CONFIG.replace(pool=PoolConfig(easy_min_volume=0.0)), names=names)
    assert [m.name for m in unfiltered.subset("easy")] == ["ycb/003_cracker_box", "ycb/009_gelatin_box", "ycb/026_sponge"]

def test_pool_lookups_explain_unknown_names():
    pool = load_pool(CONFIG, names=["ycb/013_apple"])
    with pytest.raises(ValueError, match="easy, hard, all"):
        pool.subset("medium")
    with pytest.raises(KeyError, match="ycb/013_apple"):
        pool.by_name("ycb/013_aple")
    with pytest.raises(KeyError, match="ycb/013_apple"):
        load_pool(CONFIG, names=["ycb/013_appel"])


def test_random_urdfs_are_the_first_that_pass_the_filters():
    excluded = (*PYBULLET_NAMED, "pybullet/random_urdfs/001")
    pool_config = PoolConfig(sources=("pybullet",), pybullet_random_urdfs=3, min_largest_side=0.10, excluded=excluded)
    expected = []
    for source in pybullet_sources(12, pool_config.random_urdf_scale)[len(PYBULLET_NAMED):]:
        model = analyse_mesh(source, pool_config, CONFIG.box, cache_dir())
        if source.name not in excluded and max(model.extents) >= 0.10 and len(expected) < 3:
            expected.append(source.name)
    assert len(expected) == 3
    pool = load_pool(CONFIG.replace(pool=pool_config))
    assert [m.name for m in pool.models] == expected


def test_included_keeps_those_models_alone_and_names_a_typo():
    pool_config = PoolConfig(sources=("pybullet",), included=("pybullet/duck", "pybullet/random_urdfs/003"))
    pool = load_pool(CONFIG.replace(pool=pool_config))
    assert [m.name for m in pool.models] == ["pybullet/duck", "pybullet/random_urdfs/003"]
    typo = PoolConfig(sources=("pybullet",), included=("pybullet/duk",))
    with pytest.raises(ObjectSourceError, match="pool.included.*pybullet/duck"):
        load_pool(CONFIG.replace(pool=typo))


def test_held_out_blobs_skip_the_first_random_urdfs_and_leave_out_the_toys():
    pool_config = PoolConfig(sources=("random_urdfs",), pybullet_random_urdfs=2, random_urdfs_skip=5)
    pool = load_pool(CONFIG.replace(pool=pool_config))
    assert [m.name for m in pool.models] == ["pybullet/random_urdfs/005", "pybullet/random_urdfs/006"]
    both = PoolConfig(sources=("pybullet", "random_urdfs"))
    with pytest.raises(ObjectSourceError, match="both"):
        load_pool(CONFIG.replace(pool=both))


def fake_models(count: int) -> list[ObjectModel]:
    return [
        ObjectModel(f"test/m{i}", "", "", "", 1e-4, (0.1, 0.05, 0.02), (0, 0, 0.01), 1, 1, 0.2, True, "easy")
        for i in range(count)
    ]


def test_cases_are_seeded_scaled_and_train_test_disjoint():
    models, cases = fake_models(7), CaseConfig(scale_min=0.8, scale_max=1.2)
    case = draw_case(models, 50, seed=4, cases=cases)
    assert [i.instance_id for i in case] == list(range(50))
    assert case == draw_case(models, 50, seed=4, cases=cases)
    assert case != draw_case(models, 50, seed=5, cases=cases)
    assert all(0.8 <= i.scale <= 1.2 for i in case)
    assert len({i.model.name for i in case}) == 7  # with replacement, from the whole set

    def signature(instances):
        return tuple((i.model.name, round(i.scale, 12)) for i in instances)

    train = {signature(draw_case(models, 10, seed, cases, split="train")) for seed in range(300)}
    test = {signature(draw_case(models, 10, seed, cases, split="test")) for seed in range(300)}
    assert len(train) == len(test) == 300 and not train & test
    with pytest.raises(ValueError, match="split"):
        draw_case(models, 10, 0, cases, split="validation")
    with pytest.raises(ValueError, match="empty"):
        draw_case([], 10, 0, cases)


def test_pool_table_has_one_aligned_row_per_model():
    models = fake_models(3)
    lines = pool_table(models).splitlines()
    assert len(lines) == 4 and lines[0].split()[:2] == ["name", "set"]
    assert len({len(line) for line in lines}) == 1
    assert "10.0 x 5.0 x 2.0" in lines[1] and "0.100" in lines[1] and lines[1].startswith("test/m0")


def test_obj_parts_round_trip_and_polygon_faces(tmp_path):
    parts = [(box_mesh((1, 1, 1)).vertices, box_mesh((1, 1, 1)).faces), (np.eye(3) * 2, np.array([[0, 1, 2]]))]
    write_obj_parts(tmp_path / "parts.obj", parts)
    for (vertices, faces), (read_vertices, read_faces) in zip(parts, read_obj_parts(tmp_path / "parts.obj")):
        assert read_vertices[read_faces] == pytest.approx(vertices[faces])
    (tmp_path / "quad.obj").write_text("o a\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1/1 2/2/2 3/3/3 -1/4/4\n")
    (vertices, faces), = read_obj_parts(tmp_path / "quad.obj")
    assert faces.tolist() == [[0, 1, 2], [0, 2, 3]]


# --- collision files -----------------------------------------------------------------------------


def test_concave_model_gets_convex_parts_that_pybullet_loads_as_a_compound(tmp_path):
    folder = write_meshes(tmp_path / "objects", {"u.stl": u_shape(), "box.stl": box_mesh((0.1, 0.05, 0.04))})
    box_model, u_model = load_pool(CONFIG, objects_dir=folder).models
    assert u_model.convexity < CONFIG.pool.convex_enough <= box_model.convexity
    box_ready, u_ready = with_collision([box_model, u_model], CONFIG, workers=2)
    assert len(read_obj_parts(box_ready.collision_path)) == 1  # convex enough: the hull alone
    u_parts = read_obj_parts(u_ready.collision_path)
    assert 2 <= len(u_parts) <= CONFIG.pool.decomposition_max_hulls
    mesh_hits, _, _ = u_model.mesh.ray.intersects_location([[0, 0, 1]], [[0, 0, -1]])
    assert mesh_hits[:, 2].max() == pytest.approx(0.02, abs=1e-6)  # the U rests on its base, gap up

    client = pybullet.connect(pybullet.DIRECT)
    try:
        shape = pybullet.createCollisionShape(pybullet.GEOM_MESH, fileName=u_ready.collision_path,
                                              physicsClientId=client)
        body = pybullet.createMultiBody(baseMass=0.1, baseCollisionShapeIndex=shape, physicsClientId=client)
        assert len(pybullet.getCollisionShapeData(body, -1, physicsClientId=client)) == len(u_parts)
        hit = pybullet.rayTest([0, 0, 1], [0, 0, -1], physicsClientId=client)[0]
        assert hit[0] == body and hit[3][2] < 0.04  # the ray enters the gap: not the convex hull's lid
    finally:
        pybullet.disconnect(client)
    assert with_collision([u_model], CONFIG)[0].collision_path == u_ready.collision_path  # cached


def test_convex_part_models_keep_their_parts_as_collision_file():
    model = load_pool(CONFIG, names=["pybullet/random_urdfs/000"]).models[0]
    (ready,) = with_collision([model], CONFIG)
    assert ready.collision_path == model.mesh_path
    assert dataclasses.replace(ready, collision_path="") == model


def test_failed_decomposition_falls_back_to_the_hull_with_a_warning(tmp_path, monkeypatch, caplog):
    folder = write_meshes(tmp_path / "objects", {"u.stl": u_shape()})
    (model,) = load_pool(CONFIG, objects_dir=folder).models
    monkeypatch.setattr(convex_decomposition, "DECOMPOSITION_TIMEOUT", 0.0)
    with caplog.at_level(logging.WARNING, logger="packing_sim.convex_decomposition"):
        (ready,) = with_collision([model], CONFIG)
    assert "timed out" in caplog.text and "user/u" in caplog.text
    (hull,) = read_obj_parts(ready.collision_path)
    assert trimesh.Trimesh(*hull).volume == pytest.approx(model.mesh.convex_hull.volume, rel=1e-6)

