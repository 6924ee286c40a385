"""Heuristic placement and sequence policies on scenes whose answers are known; the policy registry."""
import numpy as np
import pytest

from packing_planner.settings import HeuristicConfig, OrientationConfig, PackingConfig
from packing_planner.geometry.box_heightmap import place_on_heightmap
from packing_planner.geometry.landing import footprint_corner, landing_height_map
from packing_planner.policies.methods import (
    METHODS,
    PLACEMENTS,
    SEQUENCES,
    CheckpointError,
    NodePolicies,
    PolicyKind,
    UnknownMethodError,
    make_method,
    method_factories,
    method_parts,
)
from packing_planner.geometry.object_heightmaps import OrientedHeightmaps
from packing_planner.geometry.orientations import orientation_set
from packing_planner.policies.base import PackingState
from packing_planner.policies.placement import (
    ContactHM,
    HeightmapMinimization,
    ObjectiveGreedyHM,
    PackItPlacement,
    RandomLegalPlacement,
    RandomPlacement,
    StableHeightmapMinimization,
)
from packing_planner.policies.placement_search import hm_candidates, local_landing_height, refine_coarse
from packing_planner.policies.sequence import BoundingBoxSequence, VolumeSequence
from packing_planner.policies.state import candidate_count, top_k_by_bbox
import math

from packing_planner.policies.static_stability import is_statically_stable, tipping_angle
from packing_sim.config import BoxSpec
from packing_sim.object_model import ObjectInstance

BOX = BoxSpec()
WEIGHTS = PackingConfig().objective
PX = BOX.pixel_size
ORIENTATIONS = orientation_set(OrientationConfig())


def cuboid(rows: int, cols: int, height: float, index: int = 0) -> OrientedHeightmaps:
    """Heightmaps of an axis-aligned cuboid of rows x cols pixels."""
    return OrientedHeightmaps(
        orientation=ORIENTATIONS[index],
        top=np.full((rows, cols), height, np.float32),
        bottom=np.zeros((rows, cols), np.float32),
        origin_offset=np.array([rows * PX / 2, cols * PX / 2, 0.0]),
        com_offset=np.array([rows * PX / 2, cols * PX / 2, height / 2]),
    )


def empty_box() -> np.ndarray:
    return np.zeros(BOX.shape, np.float32)


@pytest.mark.parametrize("resolution", [50, 100, 200])
def test_hm_puts_a_cuboid_into_the_bottom_left_corner_of_an_empty_box(resolution):
    policy = HeightmapMinimization(BOX, HeuristicConfig(hm_resolution=resolution))
    choice = policy.choose(empty_box(), [cuboid(40, 24, 0.05)])
    assert choice is not None
    assert footprint_corner(choice.row, choice.col, (40, 24)) == (0, 0)
    assert choice.z == 0.0


def test_hm_never_leaves_hidden_space_under_a_cuboid_on_a_step():
    box = empty_box()
    box[:, :100] = 0.05  # left half raised
    policy = HeightmapMinimization(BOX, HeuristicConfig(hm_resolution=100))
    oriented = cuboid(30, 30, 0.04)
    choice = policy.choose(box, [oriented])
    after = place_on_heightmap(box, oriented, choice.row, choice.col, choice.z)
    added_volume = (after.sum() - box.sum()) * PX**2
    assert added_volume == pytest.approx(30 * 30 * PX**2 * 0.04, rel=1e-4)


def test_hm_prefers_the_orientation_that_fills_a_slot():
    box = np.full(BOX.shape, 0.10, np.float32)
    box[:20, :] = 0.0  # a 4 cm wide trench along y at x = 0
    long_side_along_x = cuboid(60, 20, 0.10, index=0)
    long_side_along_y = cuboid(20, 60, 0.10, index=1)
    choice = HeightmapMinimization(BOX, HeuristicConfig(hm_resolution=200)).choose(
        box, [long_side_along_x, long_side_along_y]
    )
    assert choice.heightmaps is long_side_along_y
    assert choice.z == 0.0


SMALL_BOX = BoxSpec(length=0.10, width=0.10, height=0.08, resolution=50)  # 50 x 50 px of 2 mm


def random_object(rng: np.random.Generator, index: int) -> OrientedHeightmaps:
    """An irregular object: stepped bottom, uneven top above it, corners cut off the footprint."""
    rows, cols = (int(n) for n in rng.integers(4, 13, size=2))
    bottom = rng.integers(0, 7, (rows, cols)) * 0.001
    bottom[0, 0] = bottom[-1, -1] = np.inf
    bottom -= bottom[np.isfinite(bottom)].min()
    top = np.where(np.isfinite(bottom), bottom + rng.integers(5, 30, (rows, cols)) * 0.001, 0.0)
    return OrientedHeightmaps(
        ORIENTATIONS[index], top.astype(np.float32), bottom.astype(np.float32), np.zeros(3), np.zeros(3)
    )


def random_blocks(rng: np.random.Generator, count: int, max_height: float) -> np.ndarray:
    """A SMALL_BOX heightmap of `count` random rectangular blocks up to max_height."""
    box_heightmap = np.zeros(SMALL_BOX.shape, np.float32)
    for _ in range(count):
        row, col = rng.integers(0, 45, size=2)
        height, width = rng.integers(3, 20, size=2)
        box_heightmap[row : row + height, col : col + width] = rng.uniform(0, max_height)
    return box_heightmap


def brute_force_hm_scores(box_heightmap, objects, box, tie_break):
    """HM's score of every legal (orientation, corner), each placement made pixel by pixel.

    Score: sum of the heightmap after placement + tie_break * (x + y + top) of the centre (m).
    """
    scores, heights = {}, {}
    for index, oriented in enumerate(objects):
        (h, w), footprint = oriented.bottom.shape, oriented.footprint
        for i in range(box_heightmap.shape[0] - h + 1):
            for j in range(box_heightmap.shape[1] - w + 1):
                under = box_heightmap[i : i + h, j : j + w][footprint].astype(np.float64)
                z = float(np.max(under - oriented.bottom[footprint]))
                if z + oriented.height > box.height + 1e-9:
                    continue
                new_heights = np.maximum(under, z + oriented.top[footprint])
                after_sum = float(box_heightmap.sum(dtype=np.float64) - under.sum() + new_heights.sum())
                x, y = (i + h // 2 + 0.5) * box.pixel_size, (j + w // 2 + 0.5) * box.pixel_size
                scores[index, i, j] = after_sum + tie_break * (x + y + z + oriented.height)
                heights[index, i, j] = z
    return scores, heights


@pytest.mark.parametrize("tie_break", [0.0, 0.01])
def test_hm_choice_minimises_the_brute_force_heightmap_sum(tie_break):
    rng = np.random.default_rng(42)
    policy = HeightmapMinimization(SMALL_BOX, HeuristicConfig(hm_resolution=50, hm_tie_break=tie_break))
    for _ in range(3):
        box_heightmap = random_blocks(rng, 6, 0.05)
        box_heightmap[rng.integers(0, 50, 20), rng.integers(0, 50, 20)] = 0.07  # pins nearly at the lid
        objects = [random_object(rng, index) for index in range(3)]
        scores, heights = brute_force_hm_scores(box_heightmap, objects, SMALL_BOX, tie_break)
        choice = policy.choose(box_heightmap, objects)
        index = next(k for k, oriented in enumerate(objects) if oriented is choice.heightmaps)
        key = (index, *footprint_corner(choice.row, choice.col, choice.heightmaps.bottom.shape))
        assert key in scores, "HM chose an illegal placement"
        assert scores[key] <= min(scores.values()) + 1e-4
        assert choice.z == pytest.approx(heights[key], abs=1e-7)


def test_hm_j_maximises_the_geometric_objective_after_placement_by_brute_force():
    """alpha C + beta P after placement, with C from the highest point and P from the heightmap sum."""
    rng = np.random.default_rng(3)
    weights = WEIGHTS
    policy = ObjectiveGreedyHM(SMALL_BOX, HeuristicConfig(hm_resolution=50, hm_tie_break=0.0), weights)
    hm = HeightmapMinimization(SMALL_BOX, HeuristicConfig(hm_resolution=50, hm_tie_break=0.0))
    area = SMALL_BOX.length * SMALL_BOX.width
    pixel_area = area / (SMALL_BOX.shape[0] * SMALL_BOX.shape[1])
    differs = 0
    for _ in range(4):
        box_heightmap = random_blocks(rng, 5, 0.015)
        objects = [random_object(rng, index) for index in range(3)]
        sums, heights = brute_force_hm_scores(box_heightmap, objects, SMALL_BOX, 0.0)
        top = float(box_heightmap.max())
        value = {key: weights.alpha / (area * max(top, heights[key] + objects[key[0]].height))
                 + weights.beta / (sums[key] * pixel_area) for key in sums}
        choice = policy.choose(box_heightmap, objects)
        index = next(k for k, oriented in enumerate(objects) if oriented is choice.heightmaps)
        key = (index, *footprint_corner(choice.row, choice.col, choice.heightmaps.bottom.shape))
        assert value[key] >= max(value.values()) - 1e-6
        plain = hm.choose(box_heightmap, objects)
        differs += (choice.row, choice.col, choice.heightmaps is plain.heightmaps) != (plain.row, plain.col, True)
    assert differs  # at least once it is not HM's choice


def test_hm_j_keeps_its_first_candidates_with_their_value_losses():
    """objective_candidates=n: its n best by value, best first (score 0), the others below; the same choice."""
    rng = np.random.default_rng(5)
    full = ObjectiveGreedyHM(SMALL_BOX, HeuristicConfig(hm_resolution=50), WEIGHTS)
    head = ObjectiveGreedyHM(SMALL_BOX, HeuristicConfig(hm_resolution=50, objective_candidates=6), WEIGHTS)
    for _ in range(3):
        box_heightmap = random_blocks(rng, 5, 0.015)
        objects = [random_object(rng, index) for index in range(3)]
        every, choice = full.choose(box_heightmap, objects), head.choose(box_heightmap, objects)
        ranked = choice.candidates
        assert len(ranked) == 6 < len(every.candidates)
        for name in ("orientation_index", "row", "col", "score"):
            np.testing.assert_array_equal(getattr(ranked, name), getattr(every.candidates, name)[:6])
        assert ranked.score[0] == 0.0 and np.all(np.diff(ranked.score) <= 0.0)
        assert (choice.heightmaps.orientation.index, choice.row, choice.col) == (
            ranked.orientation_index[0], ranked.row[0], ranked.col[0])
    with pytest.raises(ValueError, match="objective_candidates"):
        ObjectiveGreedyHM(SMALL_BOX, HeuristicConfig(objective_candidates=-1), WEIGHTS)


def test_hm_contact_with_hm_js_proposals_re_ranks_hm_js_best():
    """contact_proposer hm-j: the kept candidates are hm-j's first contact_candidates, in its order."""
    rng = np.random.default_rng(6)
    heuristics = HeuristicConfig(hm_resolution=50, contact_candidates=5, contact_proposer="hm-j")
    contact = ContactHM(SMALL_BOX, heuristics, WEIGHTS)
    objective = ObjectiveGreedyHM(SMALL_BOX, HeuristicConfig(hm_resolution=50), WEIGHTS)
    box_heightmap = random_blocks(rng, 5, 0.015)
    objects = [random_object(rng, index) for index in range(3)]
    kept, proposed = contact.choose(box_heightmap, objects).candidates, objective.choose(box_heightmap, objects).candidates
    for name in ("orientation_index", "row", "col"):
        np.testing.assert_array_equal(getattr(kept, name), getattr(proposed, name)[:5])
    with pytest.raises(ValueError, match="contact_proposer"):
        ContactHM(SMALL_BOX, HeuristicConfig(contact_proposer="packit"), WEIGHTS)


def test_hm_contact_prefers_a_slot_between_blocks_to_the_corner():
    """Two 10 cm blocks (rows 0-20, cols 80-90 and 100-110) leave a 10-pixel slot against the wall.

    Every floor placement of the 4 cm cube adds the same heightmap sum, so HM takes the
    corner (0, 0). Side contact (cells around the footprint, clipped to the cube's height):
    the corner touches two walls, 23 cells x 4 cm; the slot's end touches the wall and both
    blocks, 34 cells x 4 cm, which hm-contact takes.
    """
    box = empty_box()
    box[:20, 80:90] = 0.1
    box[:20, 100:110] = 0.1
    oriented = cuboid(10, 10, 0.04)
    heuristics = HeuristicConfig(hm_resolution=200, contact_candidates=100_000, contact_weight=0.5)
    plain = HeightmapMinimization(BOX, heuristics).choose(box, [oriented])
    contact = ContactHM(BOX, heuristics, WEIGHTS).choose(box, [oriented])
    assert footprint_corner(plain.row, plain.col, (10, 10)) == (0, 0)
    assert footprint_corner(contact.row, contact.col, (10, 10)) == (0, 90)
    assert contact.z == 0.0
    # its candidates: HM's first contact_candidates in HM's order, scored by the teacher (the choice the best)
    kept = contact.candidates
    assert (kept.row[0], kept.col[0]) == (plain.row, plain.col)
    best = int(np.argmax(kept.score))
    assert (kept.row[best], kept.col[best]) == (contact.row, contact.col)
    assert kept.score[best] > kept.score[0]
    unweighted = ContactHM(BOX, HeuristicConfig(hm_resolution=200, contact_candidates=100_000, contact_weight=0.0), WEIGHTS)
    same = unweighted.choose(box, [oriented])
    assert footprint_corner(same.row, same.col, (10, 10)) == (0, 0)
    with pytest.raises(ValueError, match="contact_weight"):
        ContactHM(BOX, HeuristicConfig(contact_weight=-1.0), WEIGHTS)


def test_hm_breaks_ties_by_low_top_then_bottom_left():
    """Every hole-free placement of a cuboid adds the same sum; the tie-break picks among them.

    A 5 cm block covers x 0-2 cm, y 0-6 cm. Tie-break terms (x + y + top of the centre, m):
    on the block at corner (0, 0): 0.011 + 0.011 + 0.09 = 0.112; on the floor at corner
    (10, 0): 0.031 + 0.011 + 0.04 = 0.082 (the best); on the floor at (0, 30): 0.122.
    """
    box = empty_box()
    box[:10, :30] = 0.05
    oriented = cuboid(10, 10, 0.04)
    choice = HeightmapMinimization(BOX, HeuristicConfig(hm_resolution=200)).choose(box, [oriented])
    assert footprint_corner(choice.row, choice.col, (10, 10)) == (10, 0)
    assert choice.z == 0.0


@pytest.mark.parametrize("resolution", [200, 100, 50])
def test_hm_tie_break_weighs_distance_and_height_in_metres_at_every_resolution(resolution):
    """A 3 cm shelf over x 0-4 cm; both placements add the same sum. Tie-break x + y + top (m):
    on the shelf at corner (0, 0) 0.022 + 0.07 at 200 px (0.020 + 0.07 at 100, 0.024 + 0.07 at 50),
    on the floor at corner (20, 0) 0.062 + 0.04 (0.060 + 0.04, 0.064 + 0.04): the shelf wins.
    """
    box = empty_box()
    box[:20, :] = 0.03
    policy = HeightmapMinimization(BOX, HeuristicConfig(hm_resolution=resolution))
    choice = policy.choose(box, [cuboid(10, 10, 0.04)])
    assert footprint_corner(choice.row, choice.col, (10, 10)) == (0, 0)
    assert choice.z == pytest.approx(0.03)


def test_no_legal_placement_when_the_object_is_taller_than_the_free_height():
    box = np.full(BOX.shape, 0.25, np.float32)
    tall = cuboid(20, 20, 0.06)
    for policy in (
        HeightmapMinimization(BOX, HeuristicConfig()),
        StableHeightmapMinimization(BOX, HeuristicConfig()),
        PackItPlacement(BOX),
        RandomLegalPlacement(BOX, seed=1),
    ):
        assert policy.choose(box, [tall]) is None
    # Random does not check the lid; it finds nothing only for objects the empty box cannot hold
    random = RandomPlacement(BOX, seed=1)
    assert random.choose(box, [tall]).z == pytest.approx(0.25)
    assert random.choose(box, [cuboid(20, 20, BOX.height + 0.01), cuboid(20, 201, 0.05)]) is None


@pytest.mark.parametrize("height", [0.25, 0.30])  # 0.25 m is exact in float32; 0.30 m is not
def test_an_object_exactly_as_tall_as_the_box_fits_an_empty_box(height):
    box = BoxSpec(height=height)
    exact_fit = cuboid(20, 20, height)
    for policy in (
        HeightmapMinimization(box, HeuristicConfig()),
        StableHeightmapMinimization(box, HeuristicConfig()),
        PackItPlacement(box),
        RandomLegalPlacement(box, seed=1),
        RandomPlacement(box, seed=1),
    ):
        choice = policy.choose(empty_box(), [exact_fit])
        assert choice is not None and choice.z == 0.0, policy.name


def test_random_legal_placements_are_always_legal():
    rng = np.random.default_rng(3)
    box = rng.uniform(0, 0.2, BOX.shape).astype(np.float32)
    oriented = cuboid(25, 35, 0.08)
    policy = RandomLegalPlacement(BOX, seed=7)
    for _ in range(20):
        choice = policy.choose(box, [oriented])
        corner = footprint_corner(choice.row, choice.col, oriented.bottom.shape)
        assert min(corner) >= 0 and corner[0] + 25 <= BOX.shape[0] and corner[1] + 35 <= BOX.shape[1]
        assert choice.z == pytest.approx(local_landing_height(box, oriented.bottom, corner))
        assert choice.z + oriented.height <= BOX.height + 1e-9


def test_random_placements_stay_inside_the_walls_but_ignore_the_lid():
    box = np.full(BOX.shape, 0.25, np.float32)
    box[:100] = 0.0  # half the box is empty, half is filled to 25 cm
    oriented = [cuboid(25, 35, 0.08, 0), cuboid(35, 25, 0.08, 1)]
    policy = RandomPlacement(BOX, seed=7)
    chosen, over_lid = set(), 0
    for _ in range(200):
        choice = policy.choose(box, oriented)
        h, w = choice.heightmaps.bottom.shape
        corner = footprint_corner(choice.row, choice.col, (h, w))
        assert min(corner) >= 0 and corner[0] + h <= BOX.shape[0] and corner[1] + w <= BOX.shape[1]
        assert choice.z == pytest.approx(local_landing_height(box, choice.heightmaps.bottom, corner))
        chosen.add(choice.heightmaps.orientation.index)
        over_lid += choice.z + choice.heightmaps.height > BOX.height
    assert chosen == {0, 1}
    assert 60 < over_lid < 160  # about 3/5 of the footprints touch the 25 cm half


def test_coarse_hm_landing_bounds_the_exact_one_from_above():
    rng = np.random.default_rng(0)
    box = rng.uniform(0, 0.1, BOX.shape).astype(np.float32)
    bottom = np.floor(rng.uniform(0, 0.02, (23, 17)) / 0.001).astype(np.float32) * 0.001
    bottom[0, :5] = np.inf
    oriented = OrientedHeightmaps(
        ORIENTATIONS[0], np.where(np.isfinite(bottom), 0.03, 0).astype(np.float32), bottom,
        np.zeros(3), np.zeros(3),
    )
    candidates, pooled = hm_candidates(box, [oriented], 4, BOX.height, 0.01, PX)
    assert candidates.score.size > 0
    assert np.all(np.diff(candidates.score) >= 0)
    for k in range(0, candidates.score.size, 97):
        row, col, z = refine_coarse(box, oriented, pooled[0].bottom, candidates.row[k], candidates.col[k], 4)
        assert z <= candidates.z[k] + 1e-6
        assert z == pytest.approx(float(landing_height_map(box, bottom)[row, col]), abs=1e-6)


def test_support_polygon_test_on_a_pillar():
    box = empty_box()
    box[90:110, 90:110] = 0.10  # a 4 x 4 cm pillar
    plate = cuboid(40, 40, 0.01)
    centred = (80, 80)  # plate centre over the pillar centre
    off = (55, 55)  # plate centre (75, 75): outside the pillar's top
    assert is_statically_stable(box, plate, centred, 0.10, PX, 0.003, 3)
    assert not is_statically_stable(box, plate, off, 0.10, PX, 0.003, 3)
    # margin 19 mm (pillar half-width 20 mm minus half a pixel) at a centre of mass 5 mm up
    angle = tipping_angle(box, plate, centred, 0.10, PX, 0.003, 3)
    assert angle == pytest.approx(math.atan2(0.019, 0.005), abs=1e-6)
    assert not is_statically_stable(box, plate, centred, 0.10, PX, 0.003, 3, min_tilt=1.4)


def test_three_contact_pixels_are_a_support_polygon_when_three_are_required():
    box = empty_box()
    box[5, 5] = box[5, 35] = box[35, 20] = 0.05  # three pins under a 40 x 40 px plate at corner (0, 0)
    plate = cuboid(40, 40, 0.01)
    # the centre of mass (20, 20) px is nearest the edge from pin (5.5, 5.5) to pin (35.5, 20.5)
    margin = (30 * 14.5 - 15 * 14.5) / math.hypot(30, 15) * PX
    angle = tipping_angle(box, plate, (0, 0), 0.05, PX, 0.002, 3)
    assert angle == pytest.approx(math.atan2(margin, 0.005), abs=1e-6)
    assert tipping_angle(box, plate, (0, 0), 0.05, PX, 0.002, 4) == -math.inf


def test_tilt_is_measured_from_the_contacts_not_from_the_lowest_point():
    """A plate 5 cm above its lowest point (a thin fin at one end) rests on a block; the fin hangs free."""
    top = np.full((100, 40), 0.06, np.float32)
    bottom = np.full((100, 40), 0.05, np.float32)
    bottom[:5] = 0.0  # the fin
    plate = OrientedHeightmaps(ORIENTATIONS[0], top, bottom, np.zeros(3), np.array([0.1, 0.04, 0.055]))
    box = empty_box()
    box[5:105, :40] = 0.08  # the block under the plate, not under the fin
    z = float(np.float32(0.08) - np.float32(0.05))
    # contacts: plate rows 5-99, centres x 11-199 mm, y 1-79 mm; the centre of mass (100, 40) mm is
    # 39 mm inside and 5 mm above them
    angle = tipping_angle(box, plate, (0, 0), z, PX, 0.002, 3)
    assert angle == pytest.approx(math.atan2(0.039, 0.005), abs=1e-6)


def t_shaped_plate() -> OrientedHeightmaps:
    """A 20 x 8 cm plate, 1 cm thick, 5 cm above the ground on a 2 cm leg at its x=0 end."""
    top = np.full((100, 40), 0.06, np.float32)
    bottom = np.full((100, 40), 0.05, np.float32)
    bottom[:10] = 0.0
    com_row = (40 * 50 + 20 * 5) / 60  # plate (mass 40) and leg (mass 20)
    return OrientedHeightmaps(
        ORIENTATIONS[0], top, bottom, np.array([0.1, 0.04, 0.0]), np.array([com_row * PX, 0.04, 0.04])
    )


def test_stable_hm_falls_back_to_hm_when_nothing_is_stable():
    plate = t_shaped_plate()
    hm = HeightmapMinimization(BOX, HeuristicConfig(hm_resolution=200)).choose(empty_box(), [plate])
    stable = StableHeightmapMinimization(BOX, HeuristicConfig(hm_resolution=200)).choose(empty_box(), [plate])
    corner = footprint_corner(hm.row, hm.col, (100, 40))
    assert not is_statically_stable(empty_box(), plate, corner, hm.z, PX, 0.003, 3)  # it tips over its leg
    assert (stable.row, stable.col, stable.z) == (hm.row, hm.col, hm.z)


def test_stable_hm_rests_the_plate_on_a_block():
    box = empty_box()
    box[150:, 150:] = 0.05  # a block to rest the plate's far end on
    plate = t_shaped_plate()
    stable = StableHeightmapMinimization(BOX, HeuristicConfig(hm_resolution=200)).choose(box, [plate])
    corner = footprint_corner(stable.row, stable.col, (100, 40))
    assert stable.z == pytest.approx(0.0)
    assert is_statically_stable(box, plate, corner, stable.z, PX, 0.003, 3)
    assert corner[0] + 99 >= 150 and corner[1] + 39 >= 150  # the plate reaches over the block


def test_stable_hm_skips_a_placement_that_tips_before_the_minimum_tilt():
    """A 2 x 2 x 10 cm stick: standing in a 2 x 2 cm pit fills it (HM's choice) but tips at
    atan(9 mm / 5 cm) = 0.18 rad < 0.2 rad; lying on the 10 cm fill beside it tips at 0.73 rad.
    """
    box = np.full(BOX.shape, 0.10, np.float32)
    box[:10, :10] = 0.0
    standing, lying = cuboid(10, 10, 0.10, index=0), cuboid(50, 10, 0.02, index=1)
    heuristics = HeuristicConfig(hm_resolution=200, stable_min_tilt=0.2)
    hm = HeightmapMinimization(BOX, heuristics).choose(box, [standing, lying])
    assert hm.heightmaps is standing and footprint_corner(hm.row, hm.col, (10, 10)) == (0, 0)
    stable = StableHeightmapMinimization(BOX, heuristics).choose(box, [standing, lying])
    assert stable.heightmaps is lying
    assert stable.z == pytest.approx(0.10)
    assert footprint_corner(stable.row, stable.col, (50, 10)) in {(0, 10), (10, 0)}  # beside the pit


def test_packit_fills_lowest_first_then_back_then_left():
    box = empty_box()
    box[:50, :50] = 0.05  # a block in the back-left corner
    choice = PackItPlacement(BOX).choose(box, [cuboid(20, 20, 0.05)])
    assert footprint_corner(choice.row, choice.col, (20, 20)) == (0, 50)  # floor, smallest x, then y
    assert choice.z == 0.0


def test_packit_puts_the_longest_side_along_x_among_equally_flat_orientations():
    along_y, along_x = cuboid(20, 30, 0.05, index=0), cuboid(30, 20, 0.05, index=1)
    assert PackItPlacement(BOX).choose(empty_box(), [along_y, along_x]).heightmaps is along_x


def test_packit_lays_a_box_flat_with_its_long_side_along_x_at_the_corner():
    standing = cuboid(20, 10, 0.30, index=0)
    flat_y = cuboid(10, 30, 0.20, index=1)
    flat_x = cuboid(30, 20, 0.10, index=2)
    choice = PackItPlacement(BOX).choose(empty_box(), [standing, flat_y, flat_x])
    assert choice.heightmaps is flat_x
    assert footprint_corner(choice.row, choice.col, (30, 20)) == (0, 0)


def test_sequences_order_by_volume_and_bounding_box(tiny_instances):
    state = PackingState(empty_box(), tiny_instances, 0.0)
    by_bbox = [o.instance_id for o in BoundingBoxSequence().rank(state)]
    by_volume = [o.instance_id for o in VolumeSequence().rank(state)]
    assert by_bbox == sorted(by_bbox, key=lambda i: -tiny_instances[i].bbox_volume)
    assert by_volume == sorted(by_volume, key=lambda i: -tiny_instances[i].volume)


def test_sequences_rank_equal_volumes_by_instance_id(tiny_instances):
    cube = tiny_instances[0].model
    twins = [ObjectInstance(instance_id, cube, 1.0) for instance_id in (5, 3, 4)]
    state = PackingState(empty_box(), twins, 0.0)
    assert [o.instance_id for o in BoundingBoxSequence().rank(state)] == [3, 4, 5]
    assert [o.instance_id for o in VolumeSequence().rank(state)] == [3, 4, 5]


def test_method_names():
    assert METHODS["bbox-hm"] == ("bbox", "hm")
    assert method_parts("volume+stable-hm") == ("volume", "stable-hm")
    sequence, placement = make_method("packit", PackingConfig())
    assert (sequence.name, placement.name) == ("volume", "packit")
    assert method_parts("bbox-pp") == ("bbox", "pp")
    for bad in ("bbox-sp", "bbox+teleport", ""):
        with pytest.raises(UnknownMethodError, match="unknown method"):
            method_parts(bad)


# --- actions and candidates ---------------------------------------------------------------------------


def stepped_box() -> np.ndarray:
    box = empty_box()
    box[:, :100] = 0.05  # left half raised
    box[120:, 150:] = 0.12
    return box


@pytest.mark.parametrize("hm_resolution", [100, 200])
def test_hm_keeps_its_whole_ranking_as_candidates_at_box_resolution(hm_resolution):
    oriented = [cuboid(30, 20, 0.04, index=0), cuboid(20, 30, 0.04, index=1), cuboid(30, 15, 0.06, index=4)]
    policy = HeightmapMinimization(BOX, HeuristicConfig(hm_resolution=hm_resolution))
    box = stepped_box()
    choice = policy.choose(box, oriented)
    ranked = choice.candidates
    coarse, pooled = hm_candidates(box, oriented, 200 // hm_resolution, BOX.height, 0.01, PX)
    assert len(ranked) == coarse.score.size > 100
    assert choice.action.candidates is ranked
    assert (ranked.orientation_index[0], ranked.row[0], ranked.col[0]) == (
        choice.action.orientation_index, choice.row, choice.col)
    assert ranked.score[0] == choice.score and np.all(np.diff(ranked.score) <= 0)
    assert set(ranked.orientation_index.tolist()) == {0, 1, 4}  # orientation indices, not list positions
    for k in range(0, coarse.score.size, 211):
        index = int(coarse.orientation[k])
        row, col, _ = refine_coarse(box, oriented[index], pooled[index].bottom, coarse.row[k], coarse.col[k],
                                    200 // hm_resolution)
        assert (ranked.row[k], ranked.col[k]) == (row, col)


def test_stable_hm_keeps_the_candidates_it_walked(monkeypatch):
    import packing_planner.policies.placement as placement

    config = HeuristicConfig(hm_resolution=200, stable_max_candidates=40)
    plate = t_shaped_plate()
    fallback = StableHeightmapMinimization(BOX, config).choose(empty_box(), [plate])
    assert len(fallback.candidates) == 40  # nothing stable: all walked, HM's first choice taken
    assert (fallback.candidates.row[0], fallback.candidates.col[0]) == (fallback.row, fallback.col)
    checks = []
    monkeypatch.setattr(placement, "is_statically_stable", lambda *args: checks.append(1) or len(checks) == 3)
    third = StableHeightmapMinimization(BOX, config).choose(empty_box(), [plate])
    walked = third.candidates
    assert len(walked) == 3 and (walked.row[-1], walked.col[-1]) == (third.row, third.col)
    assert list(walked.row[:2]) + list(walked.col[:2]) == list(fallback.candidates.row[:2]) + list(
        fallback.candidates.col[:2])
    assert walked.score[-1] == third.score and np.all(np.diff(walked.score) <= 0)


def test_policies_without_a_ranking_keep_no_candidates():
    oriented = [cuboid(30, 20, 0.04, index=3)]
    for policy in (RandomPlacement(BOX, 1), RandomLegalPlacement(BOX, 1), PackItPlacement(BOX)):
        choice = policy.choose(empty_box(), oriented)
        action = choice.action
        assert action.candidates is None
        assert (action.orientation_index, action.row, action.col) == (3, choice.row, choice.col)


def test_top_k_by_bounding_box_breaks_ties_by_instance_id(tiny_instances):
    from packing_sim.object_model import ObjectInstance

    twins = [ObjectInstance(5, tiny_instances[2].model, 1.0), *tiny_instances]
    assert [o.instance_id for o in top_k_by_bbox(twins, 3)] == [1, 2, 5]
    assert [o.instance_id for o in top_k_by_bbox(twins, None)] == [1, 2, 5, 0]
    state = PackingState(empty_box(), twins, 0.0, top_k=2)
    assert [c.instance.instance_id for c in state.candidates] == [1, 2]
    with pytest.raises(ValueError, match="no view cache"):
        state.candidates[0].views


def test_the_candidate_count_widens_while_most_remaining_objects_are_hard(tiny_instances):
    from conftest import as_hard as hard

    cube, bowl, brick = tiny_instances
    assert candidate_count(tiny_instances, 1, 2) == 1  # all easy
    assert candidate_count([hard(cube), bowl, brick], 1, 2) == 1  # one of three hard
    assert candidate_count([hard(cube), hard(bowl), brick], 1, 2) == 2  # most are hard
    assert candidate_count([hard(cube), bowl], 1, 2) == 1  # half is not most
    assert candidate_count([hard(cube), hard(bowl)], 1, 0) == 1  # 0: off
    assert candidate_count([hard(cube)], None, 2) is None  # every object
    state = PackingState(empty_box(), [hard(cube), hard(bowl), brick], 0.0, top_k=1, top_k_irregular=2)
    assert [c.instance.instance_id for c in state.candidates] == [1, 2]


# --- factories and checkpoints ---------------------------------------------------------------------


class FakeLearned:
    """A learned placement policy stand-in: counts checkpoint loads; its model is the file's text."""

    loads = 0

    @classmethod
    def load(cls, path):
        cls.loads += 1
        return path.read_text()

    def __init__(self, model, seed):
        self.name, self.model, self.seed = "fake", model, seed


@pytest.fixture
def fake_learned(monkeypatch, tmp_path):
    FakeLearned.loads = 0
    monkeypatch.setitem(PLACEMENTS, "fake", PolicyKind(lambda config, seed, model: FakeLearned(model, seed),
                                                       FakeLearned.load))
    checkpoint = tmp_path / "fake.ckpt"
    checkpoint.write_text("weights")
    return checkpoint


def test_a_heuristic_given_a_checkpoint_is_a_clear_error(tmp_path):
    with pytest.raises(CheckpointError, match="'hm' is a heuristic and takes no checkpoint"):
        make_method("bbox-hm", PackingConfig(), placement_checkpoint=tmp_path / "w.ckpt")
    with pytest.raises(CheckpointError, match="sequence policy 'bbox' is a heuristic"):
        method_factories("stable-hm", sequence_checkpoint="m.ckpt")
    with pytest.raises(CheckpointError, match="placement policy 'hm' is a heuristic"):
        NodePolicies("placement", PLACEMENTS, "hm", "w.ckpt")


def test_a_learned_policy_reads_its_checkpoint_once_and_builds_one_policy_per_episode(fake_learned):
    with pytest.raises(CheckpointError, match="'fake' is learned: give the checkpoint"):
        method_factories("bbox+fake")
    with pytest.raises(CheckpointError, match="not found"):
        make_method("bbox+fake", PackingConfig(), placement_checkpoint=fake_learned.with_name("missing.ckpt"))
    _sequence, placement = method_factories("bbox+fake", placement_checkpoint=fake_learned)
    assert FakeLearned.loads == 0  # lazily: nothing read until a policy is built
    policies = [placement(PackingConfig(), seed) for seed in range(3)]
    assert FakeLearned.loads == 1 and [p.seed for p in policies] == [0, 1, 2]
    assert {p.model for p in policies} == {"weights"} and len({id(p) for p in policies}) == 3


def test_a_node_reads_its_policys_checkpoint_at_start_and_only_that_one(fake_learned):
    node = NodePolicies("placement", PLACEMENTS, "fake", str(fake_learned))
    assert FakeLearned.loads == 1
    for episode in range(3):
        node.factory("fake")(PackingConfig(), episode)
        node.factory("hm")(PackingConfig(), episode)
    assert FakeLearned.loads == 1
    other = NodePolicies("placement", PLACEMENTS, "hm", "")
    with pytest.raises(CheckpointError, match="loads a checkpoint only for 'hm'"):
        other.factory("fake")
    with pytest.raises(UnknownMethodError, match="unknown sequence policy 'teleport'"):
        NodePolicies("sequence", SEQUENCES, "teleport", None)


def test_hm_keeps_planned_tops_the_lid_margin_below_the_lid():
    tall = cuboid(20, 20, BOX.height - 0.004)  # fits the empty box with 4 mm to spare
    assert HeightmapMinimization(BOX, HeuristicConfig()).choose(empty_box(), [tall]) is not None
    assert HeightmapMinimization(BOX, HeuristicConfig(hm_lid_margin=0.005)).choose(empty_box(), [tall]) is None
    lower = cuboid(20, 20, BOX.height - 0.006)
    choice = HeightmapMinimization(BOX, HeuristicConfig(hm_lid_margin=0.005)).choose(empty_box(), [lower])
    assert choice is not None and choice.z + lower.height <= BOX.height - 0.005
    with pytest.raises(ValueError, match="hm_lid_margin"):
        HeightmapMinimization(BOX, HeuristicConfig(hm_lid_margin=-0.001))
