"""PackingSimulator: settling, stability verdicts, leaving the box, and the depth scan."""
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from packing_sim.config import BoxSpec, SimConfig
from packing_sim.object_model import MeshError, ObjectInstance, ObjectModel
from packing_sim.simulator import PackingSimulator, SimulationError

BOX = BoxSpec()
UPRIGHT = (0.0, 0.0, 0.0, 1.0)
# Resting contacts sit about 0.5 mm above the plan per collision margin (COLLISION_MARGIN).
REST_TOLERANCE = 0.002


def _cuboid(extents, offset=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    """Cuboid with its bottom face at z = offset[2], centred at (offset[0], offset[1])."""
    mesh = trimesh.creation.box(extents)
    mesh.apply_translation([offset[0], offset[1], offset[2] + extents[2] / 2])
    return mesh


def _model(tmp_path: Path, name: str, mesh: trimesh.Trimesh, parts=None) -> ObjectModel:
    """An easy ObjectModel whose mesh and collision OBJ are `mesh` (or its convex `parts`)."""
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


def _footprint(x_range, y_range) -> tuple[slice, slice]:
    """Pixel rows and columns whose centres lie inside the x and y ranges (metres)."""
    px = BOX.pixel_size
    rows = slice(math.ceil(x_range[0] / px - 0.5), math.floor(x_range[1] / px - 0.5) + 1)
    cols = slice(math.ceil(y_range[0] / px - 0.5), math.floor(y_range[1] / px - 0.5) + 1)
    return rows, cols


@pytest.fixture
def simulator():
    with PackingSimulator(BOX, SimConfig()) as sim:
        yield sim


@pytest.fixture
def cuboid_model(tmp_path):
    # 6 cm along x, 10 cm along y, 5 cm tall: the scan tells the axes apart.
    return _model(tmp_path, "cuboid", _cuboid((0.06, 0.10, 0.05)))


def test_cuboid_on_floor_rests_at_its_plan(simulator, cuboid_model):
    outcome = simulator.place(ObjectInstance(0, cuboid_model, 1.0), np.array([0.08, 0.25, 0.0]), UPRIGHT)

    assert outcome.stable and outcome.inside_box
    assert 0.0 <= outcome.settled_position[2] <= REST_TOLERANCE
    assert outcome.position_error <= REST_TOLERANCE
    assert outcome.angle_error <= 0.01
    assert SimConfig().min_settle_time <= outcome.settle_time < SimConfig().max_settle_time
    assert simulator.placed_count == 1


def test_scan_shows_cuboid_top_over_its_footprint(simulator, cuboid_model):
    # Off-centre on purpose: x in [0.05, 0.11] -> rows 25..54, y in [0.20, 0.30] -> columns 100..149.
    outcome = simulator.place(ObjectInstance(0, cuboid_model, 1.0), np.array([0.08, 0.25, 0.0]), UPRIGHT)
    heightmap = simulator.scan_heightmap()

    assert heightmap.dtype == np.float32 and heightmap.shape == BOX.shape
    rows, cols = _footprint((0.05, 0.11), (0.20, 0.30))
    assert (rows.start, rows.stop, cols.start, cols.stop) == (25, 55, 100, 150)
    # The cuboid's edges lie on pixel borders, half a pixel (1 mm) from the nearest pixel
    # centres, so while it drifts less than 1 mm sideways when settling the scanned
    # footprint must be exact: every footprint pixel reads the top face within 2 mm
    # (it rests about 0.5 mm high), every other pixel reads the floor.
    assert np.linalg.norm(outcome.settled_position[:2] - [0.08, 0.25]) < 0.001
    footprint = np.zeros(BOX.shape, dtype=bool)
    footprint[rows, cols] = True
    assert np.all(np.abs(heightmap[footprint] - 0.05) <= 0.002)
    assert np.all(heightmap[~footprint] == 0.0)


def test_scan_of_empty_box_is_floor(simulator):
    assert np.all(simulator.scan_heightmap() == 0.0)


def test_cuboid_stacks_on_another(simulator, cuboid_model):
    simulator.place(ObjectInstance(0, cuboid_model, 1.0), np.array([0.20, 0.20, 0.0]), UPRIGHT)
    upper = simulator.place(ObjectInstance(1, cuboid_model, 0.8), np.array([0.21, 0.20, 0.051]), UPRIGHT)

    assert upper.stable and upper.inside_box
    assert upper.settled_position[2] == pytest.approx(0.05, abs=REST_TOLERANCE)
    rows, cols = _footprint((0.21 - 0.024, 0.21 + 0.024), (0.16, 0.24))
    assert np.all(np.abs(simulator.scan_heightmap()[rows, cols][1:-1, 1:-1] - 0.09) <= 0.003)
    assert simulator.placed_count == 2


def test_tall_cylinder_half_over_a_ledge_falls(simulator, tmp_path):
    ledge = _model(tmp_path, "ledge", _cuboid((0.10, 0.10, 0.04)))
    cylinder = trimesh.creation.cylinder(radius=0.015, height=0.15, sections=32)
    cylinder.apply_translation([0.0, 0.0, 0.075])
    tall = _model(tmp_path, "tall_cylinder", cylinder)
    simulator.place(ObjectInstance(0, ledge, 1.0), np.array([0.20, 0.20, 0.0]), UPRIGHT)
    # The ledge ends at x = 0.25; the cylinder's axis stands 5 mm beyond it.
    outcome = simulator.place(ObjectInstance(1, tall, 1.0), np.array([0.255, 0.20, 0.04]), UPRIGHT)

    assert outcome.inside_box
    assert not outcome.stable
    assert outcome.angle_error > math.pi / 4


def test_upright_tall_cylinder_on_floor_is_stable(simulator, tmp_path):
    cylinder = trimesh.creation.cylinder(radius=0.015, height=0.15, sections=32)
    cylinder.apply_translation([0.0, 0.0, 0.075])
    tall = _model(tmp_path, "tall_cylinder", cylinder)
    outcome = simulator.place(ObjectInstance(0, tall, 1.0), np.array([0.30, 0.10, 0.0]), UPRIGHT)
    assert outcome.stable and outcome.angle_error < 0.05


def test_object_planned_outside_the_walls_falls_away_and_is_removed(simulator, cuboid_model):
    outcome = simulator.place(ObjectInstance(0, cuboid_model, 1.0), np.array([0.45, 0.20, 0.0]), UPRIGHT)

    assert not outcome.inside_box and not outcome.stable
    assert outcome.settled_position[2] < 0.0
    assert outcome.settle_time < SimConfig().max_settle_time  # stepping stops once it has fallen
    assert simulator.placed_count == 0
    assert np.all(simulator.scan_heightmap() == 0.0)


def test_object_left_on_the_rim_is_outside_and_removed(simulator, tmp_path):
    cube = _model(tmp_path, "cube", _cuboid((0.06, 0.06, 0.05)))
    # Centred on the 1 cm thick wall at x in [0.40, 0.41]: it balances on the rim,
    # with its bounding-box centre above the box.
    outcome = simulator.place(ObjectInstance(0, cube, 1.0), np.array([0.405, 0.20, BOX.height]), UPRIGHT)

    assert outcome.settled_position[2] == pytest.approx(BOX.height, abs=REST_TOLERANCE)
    assert not outcome.inside_box and not outcome.stable
    assert simulator.placed_count == 0


def test_object_overhanging_the_rim_inwards_tips_into_the_box(simulator, tmp_path):
    cube = _model(tmp_path, "cube", _cuboid((0.06, 0.06, 0.05)))
    # Resting on the rim with its centre of mass 2 cm inside: it tips in and the walls keep it.
    outcome = simulator.place(ObjectInstance(0, cube, 1.0), np.array([0.38, 0.20, BOX.height]), UPRIGHT)

    assert outcome.inside_box and not outcome.stable
    assert outcome.settled_position[2] < BOX.height / 2
    assert simulator.placed_count == 1
    assert 0.0 < simulator.scan_heightmap().max() < 0.1


def test_multi_part_collision_keeps_a_concave_gap(simulator, tmp_path):
    # A U: 1 cm base plate with two 5 cm posts; its convex hull would be a solid block.
    parts = [
        _cuboid((0.10, 0.04, 0.01)),
        _cuboid((0.01, 0.04, 0.05), (-0.045, 0.0, 0.01)),
        _cuboid((0.01, 0.04, 0.05), (0.045, 0.0, 0.01)),
    ]
    u_shape = _model(tmp_path, "u_shape", trimesh.util.concatenate(parts), parts)
    small = _model(tmp_path, "small_cube", _cuboid((0.03, 0.03, 0.03)))
    simulator.place(ObjectInstance(0, u_shape, 1.0), np.array([0.20, 0.20, 0.0]), UPRIGHT)
    inner = simulator.place(ObjectInstance(1, small, 1.0), np.array([0.20, 0.20, 0.01]), UPRIGHT)

    assert inner.stable
    assert inner.settled_position[2] == pytest.approx(0.01, abs=REST_TOLERANCE)  # on the plate, not on a lid


def test_centre_of_mass_off_the_canonical_origin_is_converted(simulator, tmp_path):
    # An L-shaped body: its centre of mass is far from the canonical origin, so a
    # confusion of PyBullet's inertial frame with the canonical frame would show as error.
    parts = [_cuboid((0.12, 0.04, 0.02), (0.0, 0.0, 0.0)), _cuboid((0.02, 0.04, 0.06), (0.05, 0.0, 0.02))]
    l_shape = _model(tmp_path, "l_shape", trimesh.util.concatenate(parts), parts)
    quarter_turn_z = (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4))
    outcome = simulator.place(ObjectInstance(0, l_shape, 1.1), np.array([0.15, 0.25, 0.0]), quarter_turn_z)

    assert outcome.stable
    assert outcome.position_error <= REST_TOLERANCE
    np.testing.assert_allclose(outcome.settled_position[:2], [0.15, 0.25], atol=REST_TOLERANCE)
    # The post (canonical x = +0.05 .. +0.06, scaled 1.1) now stands along +y.
    heightmap = simulator.scan_heightmap()
    rows, cols = _footprint((0.15 - 0.015, 0.15 + 0.015), (0.25 + 0.06, 0.25 + 0.062))
    assert np.all(np.abs(heightmap[rows, cols] - 0.088) <= 0.003)


def test_real_centre_of_mass_holds_an_overhanging_l_on_a_ledge(simulator, tmp_path):
    # The L's centre of mass lies 1.7 cm from its bounding-box centre, towards the post.
    parts = [_cuboid((0.12, 0.04, 0.02)), _cuboid((0.02, 0.04, 0.06), (0.05, 0.0, 0.02))]
    l_shape = _model(tmp_path, "l_shape", trimesh.util.concatenate(parts), parts)
    ledge = _model(tmp_path, "ledge", _cuboid((0.10, 0.10, 0.04)))
    half_turn_z = (0.0, 0.0, 1.0, 0.0)  # post towards -x, i.e. over the ledge
    simulator.place(ObjectInstance(0, ledge, 1.0), np.array([0.20, 0.20, 0.0]), UPRIGHT)
    # Ledge ends at x = 0.25: the bounding-box centre (x = 0.26) hangs over the drop,
    # the centre of mass (x = 0.243) is still over the ledge, so the L must stay.
    held = simulator.place(ObjectInstance(1, l_shape, 1.0), np.array([0.26, 0.225, 0.04]), half_turn_z)
    # Beside it, the L turned the other way has its centre of mass beyond the edge and tips.
    tipped = simulator.place(ObjectInstance(2, l_shape, 1.0), np.array([0.24, 0.175, 0.04]), UPRIGHT)

    assert held.stable and held.angle_error < 0.05
    assert not tipped.stable and tipped.angle_error > math.pi / 6


def test_reset_empties_the_box(simulator, cuboid_model):
    simulator.place(ObjectInstance(0, cuboid_model, 1.0), np.array([0.2, 0.2, 0.0]), UPRIGHT)
    simulator.reset()
    assert simulator.placed_count == 0
    assert np.all(simulator.scan_heightmap() == 0.0)
    assert simulator.place(ObjectInstance(1, cuboid_model, 1.0), np.array([0.2, 0.2, 0.0]), UPRIGHT).stable


def test_simulators_are_independent(cuboid_model):
    with PackingSimulator(BOX, SimConfig()) as first, PackingSimulator(BOX, SimConfig()) as second:
        first.place(ObjectInstance(0, cuboid_model, 1.0), np.array([0.2, 0.2, 0.0]), UPRIGHT)
        assert first.placed_count == 1 and second.placed_count == 0
        assert first.scan_heightmap().max() > 0.04
        assert np.all(second.scan_heightmap() == 0.0)
        first.close()
        assert second.place(ObjectInstance(0, cuboid_model, 1.0), np.array([0.1, 0.1, 0.0]), UPRIGHT).stable


def test_without_freezing_objects_still_settle(cuboid_model):
    with PackingSimulator(BOX, SimConfig(freeze_settled=False)) as sim:
        sim.place(ObjectInstance(0, cuboid_model, 1.0), np.array([0.20, 0.20, 0.0]), UPRIGHT)
        upper = sim.place(ObjectInstance(1, cuboid_model, 1.0), np.array([0.20, 0.20, 0.051]), UPRIGHT)
        assert upper.stable
        assert sim.placed_count == 2


def test_render_image_shows_the_objects(simulator, cuboid_model):
    empty = simulator.render_image(160, 120)
    simulator.place(ObjectInstance(0, cuboid_model, 1.0), np.array([0.2, 0.2, 0.0]), UPRIGHT)
    with_object = simulator.render_image(160, 120)

    assert with_object.shape == (120, 160, 3) and with_object.dtype == np.uint8
    assert np.count_nonzero(np.any(empty != with_object, axis=2)) > 100


def test_closed_simulator_refuses_work(cuboid_model):
    sim = PackingSimulator(BOX, SimConfig())
    sim.close()
    sim.close()  # a second close is harmless
    with pytest.raises(SimulationError, match="closed"):
        sim.scan_heightmap()
    with pytest.raises(SimulationError, match="closed"):
        sim.place(ObjectInstance(0, cuboid_model, 1.0), np.array([0.2, 0.2, 0.0]), UPRIGHT)


def test_missing_collision_file_raises_mesh_error(simulator, cuboid_model, tmp_path):
    broken = ObjectModel(**{**cuboid_model.__dict__, "collision_path": str(tmp_path / "missing.obj")})
    with pytest.raises(MeshError, match="missing.obj"):
        simulator.place(ObjectInstance(0, broken, 1.0), np.array([0.2, 0.2, 0.0]), UPRIGHT)
