"""PackingSimulator: settling, stability verdicts, inside the box or sticking out, leaving it, the scan."""
import math

import numpy as np
import pytest
import trimesh

from packing_sim.config import BoxSpec, SimConfig
from packing_sim.object_model import MeshError, ObjectInstance, ObjectModel
from packing_sim.simulator import PackingSimulator, SimulationError, points_inside_box

BOX = BoxSpec()
UPRIGHT = (0.0, 0.0, 0.0, 1.0)
# Resting contacts sit about 0.5 mm above the plan per collision margin (COLLISION_MARGIN).
REST_TOLERANCE = 0.002
INSIDE_TOLERANCE = SimConfig().inside_tolerance


def _cuboid(extents, offset=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    """Cuboid with its bottom face at z = offset[2], centred at (offset[0], offset[1])."""
    mesh = trimesh.creation.box(extents)
    mesh.apply_translation([offset[0], offset[1], offset[2] + extents[2] / 2])
    return mesh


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
def cuboid_model(make_model):
    # 6 cm along x, 10 cm along y, 5 cm tall: the scan tells the axes apart.
    return make_model("cuboid", _cuboid((0.06, 0.10, 0.05)))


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


def test_tall_cylinder_half_over_a_ledge_falls(simulator, make_model):
    ledge = make_model("ledge", _cuboid((0.10, 0.10, 0.04)))
    cylinder = trimesh.creation.cylinder(radius=0.015, height=0.15, sections=32)
    cylinder.apply_translation([0.0, 0.0, 0.075])
    tall = make_model("tall_cylinder", cylinder)
    simulator.place(ObjectInstance(0, ledge, 1.0), np.array([0.20, 0.20, 0.0]), UPRIGHT)
    # The ledge ends at x = 0.25; the cylinder's axis stands 5 mm beyond it.
    outcome = simulator.place(ObjectInstance(1, tall, 1.0), np.array([0.255, 0.20, 0.04]), UPRIGHT)

    assert outcome.inside_box
    assert not outcome.stable
    assert outcome.angle_error > math.pi / 4


def test_upright_tall_cylinder_on_floor_is_stable(simulator, make_model):
    cylinder = trimesh.creation.cylinder(radius=0.015, height=0.15, sections=32)
    cylinder.apply_translation([0.0, 0.0, 0.075])
    tall = make_model("tall_cylinder", cylinder)
    outcome = simulator.place(ObjectInstance(0, tall, 1.0), np.array([0.30, 0.10, 0.0]), UPRIGHT)
    assert outcome.stable and outcome.angle_error < 0.05


def test_object_planned_outside_the_walls_falls_away_and_is_removed(simulator, cuboid_model):
    outcome = simulator.place(ObjectInstance(0, cuboid_model, 1.0), np.array([0.45, 0.20, 0.0]), UPRIGHT)

    assert not outcome.inside_box and not outcome.stable
    assert outcome.settled_position[2] < 0.0
    assert outcome.settle_time < SimConfig().max_settle_time  # stepping stops once it has fallen
    assert simulator.placed_count == 0
    assert np.all(simulator.scan_heightmap() == 0.0)


def test_object_left_on_the_rim_is_outside_and_removed(simulator, make_model):
    cube = make_model("cube", _cuboid((0.06, 0.06, 0.05)))
    # Centred on the 1 cm thick wall at x in [0.40, 0.41]: it balances on the rim,
    # with its bounding-box centre above the box.
    outcome = simulator.place(ObjectInstance(0, cube, 1.0), np.array([0.405, 0.20, BOX.height]), UPRIGHT)

    assert outcome.settled_position[2] == pytest.approx(BOX.height, abs=REST_TOLERANCE)
    assert not outcome.inside_box and not outcome.stable
    assert simulator.placed_count == 0


def _cuboid_corners(low, high) -> np.ndarray:
    """The 8 corners of the axis-aligned cuboid [low, high] (box frame, metres)."""
    return trimesh.creation.box(bounds=[low, high]).vertices


def _settled_vertices(model: ObjectModel, scale: float, outcome) -> np.ndarray:
    """Box-frame vertices of the model's mesh at the outcome's settled pose."""
    x, y, z, w = outcome.settled_quaternion
    rotation = trimesh.transformations.quaternion_matrix([w, x, y, z])[:3, :3]
    return scale * model.mesh.vertices @ rotation.T + outcome.settled_position


L, W, H = BOX.length, BOX.width, BOX.height
OVER = INSIDE_TOLERANCE + 0.0005  # just beyond the tolerance
UNDER = INSIDE_TOLERANCE - 0.0005  # just within it


@pytest.mark.parametrize(
    ("low", "high", "inside"),
    [
        ((0.10, 0.10, 0.0), (0.20, 0.20, 0.10), True),
        ((0.0, 0.0, 0.0), (L, W, H), True),  # fills the box exactly
        ((0.10, 0.10, 0.25), (0.20, 0.20, H + UNDER), True),  # pokes above the lid within the tolerance
        ((0.10, 0.10, 0.25), (0.20, 0.20, H + OVER), False),  # above the lid
        ((0.10, 0.10, 0.25), (0.20, 0.20, H + 0.048), False),
        ((0.10, 0.10, -OVER), (0.20, 0.20, 0.05), False),  # through the floor
        ((0.10, 0.10, -UNDER), (0.20, 0.20, 0.05), True),
        # Plates lying level with the lid and reaching over one wall top.
        ((0.35, 0.10, H - 0.002), (L + OVER, 0.20, H), False),
        ((0.35, 0.10, H - 0.002), (L + UNDER, 0.20, H), True),
        ((-OVER, 0.10, H - 0.002), (0.05, 0.20, H), False),
        ((0.10, 0.35, H - 0.002), (0.20, W + OVER, H), False),
        ((0.10, -OVER, H - 0.002), (0.20, 0.05, H), False),
        ((0.10, -0.04, H - 0.002), (0.20, 0.05, H), False),
    ],
)
def test_points_inside_box_checks_floor_walls_and_lid_within_the_tolerance(low, high, inside):
    assert points_inside_box(_cuboid_corners(low, high), BOX, INSIDE_TOLERANCE) is inside


def test_points_inside_box_sees_a_tilted_corner_above_the_lid():
    # A 10 cm cube turned 45 degrees about x: its top edge rises 5 (sqrt 2 - 1) cm = 20.7 mm
    # above where its top face would be unturned, 12 mm under the lid: 8.7 mm above the lid.
    cube = trimesh.creation.box((0.10, 0.10, 0.10))
    cube.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 4, [1, 0, 0]))
    cube.apply_translation([0.20, 0.20, H - 0.012 - 0.05])
    assert cube.vertices[:, 2].max() == pytest.approx(H - 0.012 + 0.05 * (math.sqrt(2) - 1))
    assert not points_inside_box(cube.vertices, BOX, INSIDE_TOLERANCE)


def test_tall_object_sticking_out_over_the_lid_stays_in_the_scene_but_is_not_packed(simulator, make_model):
    tall = make_model("tall", _cuboid((0.06, 0.06, H + 0.05)))
    outcome = simulator.place(ObjectInstance(0, tall, 1.0), np.array([0.10, 0.10, 0.0]), UPRIGHT)

    assert outcome.angle_error < 0.01 and outcome.position_error <= REST_TOLERANCE  # it stands as planned
    assert not outcome.inside_box and not outcome.stable
    assert simulator.placed_count == 1  # still there, and the scan sees it up to the lid
    rows, cols = _footprint((0.07, 0.13), (0.07, 0.13))
    assert np.all(simulator.scan_heightmap()[rows, cols] == pytest.approx(H))
    # It is frozen where it stands: a cube dropped beside it lands on the floor, packed.
    beside = simulator.place(ObjectInstance(1, make_model("cube", _cuboid((0.05, 0.05, 0.05))), 1.0),
                             np.array([0.20, 0.10, 0.0]), UPRIGHT)
    assert beside.inside_box and beside.stable


def test_object_poking_above_the_lid_within_the_tolerance_is_packed(simulator, make_model):
    model = make_model("lid_high", _cuboid((0.06, 0.06, H + 0.001)))
    outcome = simulator.place(ObjectInstance(0, model, 1.0), np.array([0.10, 0.10, 0.0]), UPRIGHT)

    assert H < _settled_vertices(model, 1.0, outcome)[:, 2].max() <= H + INSIDE_TOLERANCE
    assert outcome.inside_box and outcome.stable


def test_plate_overhanging_a_wall_top_stays_in_the_scene_but_is_not_packed(simulator, make_model):
    # A 1 mm plate lies on a block standing against the +x wall and on that wall's rim,
    # reaching 4 cm beyond it; level with the lid within the tolerance, so only the wall fails it.
    block = make_model("block", _cuboid((0.10, 0.10, H - 0.002)))
    plate = make_model("plate", _cuboid((0.12, 0.06, 0.001)))
    assert simulator.place(ObjectInstance(0, block, 1.0), np.array([L - 0.05, 0.20, 0.0]), UPRIGHT).inside_box
    outcome = simulator.place(ObjectInstance(1, plate, 1.0), np.array([L + 0.04 - 0.06, 0.20, H]), UPRIGHT)

    vertices = _settled_vertices(plate, 1.0, outcome)
    assert vertices[:, 2].max() <= H + INSIDE_TOLERANCE
    assert vertices[:, 0].max() > L + 0.03
    assert not outcome.inside_box and not outcome.stable
    assert simulator.placed_count == 2


def test_object_overhanging_the_rim_inwards_tips_into_the_box(simulator, make_model):
    cube = make_model("cube", _cuboid((0.06, 0.06, 0.05)))
    # Resting on the rim with its centre of mass 2 cm inside: it tips in and the walls keep it.
    outcome = simulator.place(ObjectInstance(0, cube, 1.0), np.array([0.38, 0.20, BOX.height]), UPRIGHT)

    assert outcome.inside_box and not outcome.stable
    assert outcome.settled_position[2] < BOX.height / 2
    assert simulator.placed_count == 1
    assert 0.0 < simulator.scan_heightmap().max() < 0.1


def test_multi_part_collision_keeps_a_concave_gap(simulator, make_model):
    # A U: 1 cm base plate with two 5 cm posts; its convex hull would be a solid block.
    parts = [
        _cuboid((0.10, 0.04, 0.01)),
        _cuboid((0.01, 0.04, 0.05), (-0.045, 0.0, 0.01)),
        _cuboid((0.01, 0.04, 0.05), (0.045, 0.0, 0.01)),
    ]
    u_shape = make_model("u_shape", trimesh.util.concatenate(parts), parts)
    small = make_model("small_cube", _cuboid((0.03, 0.03, 0.03)))
    simulator.place(ObjectInstance(0, u_shape, 1.0), np.array([0.20, 0.20, 0.0]), UPRIGHT)
    inner = simulator.place(ObjectInstance(1, small, 1.0), np.array([0.20, 0.20, 0.01]), UPRIGHT)

    assert inner.stable
    assert inner.settled_position[2] == pytest.approx(0.01, abs=REST_TOLERANCE)  # on the plate, not on a lid


def test_centre_of_mass_off_the_canonical_origin_is_converted(simulator, make_model):
    # An L-shaped body: its centre of mass is far from the canonical origin, so a
    # confusion of PyBullet's inertial frame with the canonical frame would show as error.
    parts = [_cuboid((0.12, 0.04, 0.02), (0.0, 0.0, 0.0)), _cuboid((0.02, 0.04, 0.06), (0.05, 0.0, 0.02))]
    l_shape = make_model("l_shape", trimesh.util.concatenate(parts), parts)
    quarter_turn_z = (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4))
    outcome = simulator.place(ObjectInstance(0, l_shape, 1.1), np.array([0.15, 0.25, 0.0]), quarter_turn_z)

    assert outcome.stable
    assert outcome.position_error <= REST_TOLERANCE
    np.testing.assert_allclose(outcome.settled_position[:2], [0.15, 0.25], atol=REST_TOLERANCE)
    # The post (canonical x = +0.05 .. +0.06, scaled 1.1) now stands along +y.
    heightmap = simulator.scan_heightmap()
    rows, cols = _footprint((0.15 - 0.015, 0.15 + 0.015), (0.25 + 0.06, 0.25 + 0.062))
    assert np.all(np.abs(heightmap[rows, cols] - 0.088) <= 0.003)


def test_real_centre_of_mass_holds_an_overhanging_l_on_a_ledge(simulator, make_model):
    # The L's centre of mass lies 1.7 cm from its bounding-box centre, towards the post.
    parts = [_cuboid((0.12, 0.04, 0.02)), _cuboid((0.02, 0.04, 0.06), (0.05, 0.0, 0.02))]
    l_shape = make_model("l_shape", trimesh.util.concatenate(parts), parts)
    ledge = make_model("ledge", _cuboid((0.10, 0.10, 0.04)))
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


@pytest.mark.parametrize("freeze", [True, False])
def test_try_place_reports_the_outcome_and_leaves_the_scene_as_it_was(cuboid_model, make_model, freeze):
    cylinder = trimesh.creation.cylinder(radius=0.015, height=0.15, sections=32)
    cylinder.apply_translation([0.0, 0.0, 0.075])
    tall = make_model("tall_cylinder", cylinder)
    with PackingSimulator(BOX, SimConfig(freeze_settled=freeze)) as sim:
        ledge = sim.place(ObjectInstance(0, cuboid_model, 1.0), np.array([0.20, 0.20, 0.0]), UPRIGHT)
        before = sim.scan_heightmap()
        # half over the ledge's edge (x = 0.23): it topples; the trial's heightmap shows it, the scene does not
        tipping, after = sim.try_place(ObjectInstance(1, tall, 1.0), np.array([0.235, 0.20, 0.05]), UPRIGHT)
        assert not tipping.stable and tipping.angle_error > math.pi / 4
        assert np.count_nonzero(after != before) > 50
        assert sim.placed_count == 1
        assert np.array_equal(sim.scan_heightmap(), before)
        standing, after = sim.try_place(ObjectInstance(1, tall, 1.0), np.array([0.32, 0.10, 0.0]), UPRIGHT)
        assert standing.stable and after.max() == pytest.approx(0.15, abs=0.003)
        # the real placement afterwards behaves as the trial said, and the ledge never moved
        placed = sim.place(ObjectInstance(1, tall, 1.0), np.array([0.32, 0.10, 0.0]), UPRIGHT)
        assert placed.stable and sim.placed_count == 2
        assert np.allclose(sim.scan_heightmap()[before > 0], before[before > 0], atol=1e-6)
        assert ledge.stable


@pytest.fixture
def u_with_solid_hull(make_model, tmp_path):
    """A U whose collision shape is its convex hull (a solid block): visual and physical tops differ."""
    import dataclasses

    parts = [
        _cuboid((0.10, 0.04, 0.01)),
        _cuboid((0.01, 0.04, 0.05), (-0.045, 0.0, 0.01)),
        _cuboid((0.01, 0.04, 0.05), (0.045, 0.0, 0.01)),
    ]
    visual = make_model("u_visual", trimesh.util.concatenate(parts), parts)
    hull_path = tmp_path / "u_hull.obj"
    trimesh.util.concatenate(parts).convex_hull.export(hull_path)
    return dataclasses.replace(visual, collision_path=str(hull_path))


@pytest.mark.parametrize("geometry, cavity_height", [("visual", 0.01), ("collision", 0.06)])
def test_the_scan_shows_the_visual_mesh_or_what_physics_collides(u_with_solid_hull, geometry, cavity_height):
    with PackingSimulator(BOX, SimConfig(scan_geometry=geometry)) as sim:
        sim.place(ObjectInstance(0, u_with_solid_hull, 1.0), np.array([0.20, 0.20, 0.0]), UPRIGHT)
        heightmap = sim.scan_heightmap()
    rows, cols = _footprint((0.18, 0.22), (0.19, 0.21))  # over the cavity between the posts
    assert np.allclose(heightmap[rows, cols], cavity_height, atol=REST_TOLERANCE)


def test_an_unknown_scan_geometry_is_refused():
    with pytest.raises(ValueError, match="scan_geometry"):
        SimConfig(scan_geometry="hull")
