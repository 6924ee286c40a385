"""The bestfit sequence teacher and the manager's fit maps, against hand-computed scenes."""
import numpy as np
import pytest
import trimesh

from packing_sim.object_model import ObjectInstance
from packing_sim.object_views import square_principal_views

from packing_planner.geometry.object_heightmaps import instance_heightmaps
from packing_planner.learning.manager_inputs import (CHANNELS, FIT_CLIP, candidate_planes, fit_map, fit_shapes,
                                                     state_planes)
from packing_planner.policies.sequence_teachers import TIE_BONUS, BestFitSequence, added_volume, tied_scores
from packing_planner.policies.state import PackingState
from packing_planner.settings import HeuristicConfig, PackingConfig

CONFIG = PackingConfig(heuristics=HeuristicConfig(bestfit_candidates=2))


def cube_instance(model_factory, instance_id, size):
    return ObjectInstance(instance_id, model_factory(trimesh.creation.box(extents=size), f"box{instance_id}"), 1.0)


@pytest.fixture
def model_factory(tmp_path):
    from conftest import box_models

    def make(mesh, name):
        folder = tmp_path / name
        folder.mkdir()
        return box_models(folder, CONFIG, (tuple(mesh.extents),))[0]

    return make


def hole_box(size_px, depth):
    """A box filled to `depth` everywhere but a square hole of size_px at the corner."""
    heightmap = np.full(CONFIG.box.shape, depth, np.float32)
    heightmap[:size_px, :size_px] = 0.0
    return heightmap


def test_a_cube_that_fills_the_hole_adds_its_own_volume_and_is_packed_first(model_factory):
    cube = cube_instance(model_factory, 0, (0.1, 0.1, 0.1))  # 50 px, fits the hole exactly
    plate = cube_instance(model_factory, 1, (0.2, 0.2, 0.02))  # larger bounding box: bbox order packs it first
    heightmap = hole_box(50, 0.1)
    teacher = BestFitSequence(CONFIG)
    ranked = teacher.rank(PackingState(heightmap, (cube, plate), 0.0))
    assert [obj.instance_id for obj in ranked] == [0, 1]
    assert teacher.fit_ratio(heightmap, cube) == pytest.approx(1.0, rel=0.03)
    assert -teacher.scores[0] == pytest.approx(1.0, rel=0.03) and -teacher.scores[1] > 1.0


def test_added_volume_is_the_heightmap_sum_difference(model_factory):
    from packing_planner.policies.placement import HeightmapMinimization

    plate = cube_instance(model_factory, 1, (0.2, 0.2, 0.02))
    heightmap = hole_box(50, 0.1)
    choice = HeightmapMinimization(CONFIG.box, CONFIG.heuristics).choose(heightmap, instance_heightmaps(plate, CONFIG))
    top = choice.z + choice.heightmaps.top.max()
    corner = choice.row - choice.heightmaps.top.shape[0] // 2, choice.col - choice.heightmaps.top.shape[1] // 2
    after = heightmap.copy()
    rows, cols = choice.heightmaps.top.shape
    window = after[corner[0]:corner[0] + rows, corner[1]:corner[1] + cols]
    window[...] = np.maximum(window, top)  # a cuboid: flat top over its whole footprint
    expected = float(after.sum() - heightmap.sum()) * CONFIG.box.pixel_size**2
    assert added_volume(heightmap, choice, CONFIG.box.pixel_size) == pytest.approx(expected, rel=1e-5)


def test_only_the_largest_candidates_are_scored_and_the_rest_follow_in_bbox_order(model_factory):
    objects = [cube_instance(model_factory, i, (0.08 + 0.02 * i,) * 3) for i in range(4)]
    teacher = BestFitSequence(CONFIG)
    ranked = teacher.rank(PackingState(np.zeros(CONFIG.box.shape, np.float32), tuple(objects), 0.0))
    assert sorted(teacher.scores) == [2, 3]  # bestfit_candidates = 2: the two largest
    assert [obj.instance_id for obj in ranked[2:]] == [1, 0]


def test_the_late_candidate_count_applies_once_the_box_is_filled_far_enough(model_factory):
    objects = [cube_instance(model_factory, i, (0.08 + 0.02 * i,) * 3) for i in range(4)]
    config = PackingConfig(heuristics=HeuristicConfig(bestfit_candidates=2, bestfit_late_candidates=3,
                                                      bestfit_late_fill=0.25))
    teacher = BestFitSequence(config)
    low = np.full(config.box.shape, 0.2 * config.box.height, np.float32)
    teacher.rank(PackingState(low, tuple(objects), 0.0))
    assert sorted(teacher.scores) == [2, 3]  # below a quarter full: the two largest
    high = np.full(config.box.shape, 0.3 * config.box.height, np.float32)
    teacher.rank(PackingState(high, tuple(objects), 0.0))
    assert sorted(teacher.scores) == [1, 2, 3]  # over a quarter full: the three largest
    with pytest.raises(ValueError, match="bestfit_late_fill"):
        BestFitSequence(PackingConfig(heuristics=HeuristicConfig(bestfit_late_fill=1.5)))


def test_the_volume_exponent_moves_the_choice_from_the_larger_to_the_smaller_object(model_factory):
    small = cube_instance(model_factory, 0, (0.08, 0.08, 0.08))
    large = cube_instance(model_factory, 1, (0.16, 0.16, 0.16))
    pins = np.zeros(CONFIG.box.shape, np.float32)
    pins[::10, ::10] = 0.01  # 1 cm pins every 2 cm: every object stands on them over a 1 cm void
    state = PackingState(pins, (small, large), 0.0)
    by_ratio = BestFitSequence(CONFIG)  # voids per unit of volume: 1 cm under 8 cm vs under 16 cm
    assert [obj.instance_id for obj in by_ratio.rank(state)] == [1, 0]
    assert by_ratio.fit_ratio(pins, small) == pytest.approx(1.125, rel=0.05)
    absolute = BestFitSequence(PackingConfig(heuristics=HeuristicConfig(bestfit_candidates=2,
                                                                        bestfit_volume_exponent=0.0)))
    assert [obj.instance_id for obj in absolute.rank(state)] == [0, 1]  # absolute voids: 64 vs 256 cm^3
    assert absolute.fit_ratio(pins, small) == pytest.approx(1.0 + 0.01 * 0.08**2 / 1e-3, rel=0.05)
    with pytest.raises(ValueError, match="bestfit_volume_exponent"):
        BestFitSequence(PackingConfig(heuristics=HeuristicConfig(bestfit_volume_exponent=1.5)))


def test_ratios_within_the_tolerance_tie_and_the_largest_volume_goes_first():
    ratios = {0: 1.00, 1: 1.08, 2: 1.30, 3: float("inf")}
    volumes = {0: 0.001, 1: 0.004, 2: 0.010, 3: 0.020}
    assert tied_scores(ratios, volumes, 0.0) == {key: -ratio for key, ratio in ratios.items()}
    scores = tied_scores(ratios, volumes, 0.1)  # 1.08 is within 10 % of 1.00: tied, and the larger one
    assert sorted(scores, key=lambda key: -scores[key]) == [1, 0, 2, 3]
    assert scores[1] == pytest.approx(-1.1 + TIE_BONUS) and scores[0] == pytest.approx(-1.1 + TIE_BONUS / 4)
    assert scores[2] == -1.30 and scores[3] == -float("inf")
    no_room = {0: float("inf"), 1: float("inf")}
    assert tied_scores(no_room, {0: 1.0, 1: 2.0}, 0.1) == {0: -float("inf"), 1: -float("inf")}


def test_rescoring_labels_applies_the_tolerance_to_the_stored_ratios():
    import importlib.util
    from types import SimpleNamespace

    from conftest import ROOT

    spec = importlib.util.spec_from_file_location("rescore", ROOT / "scripts" / "rescore_sequence_labels.py")
    rescore = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rescore)
    arrays = {
        "score": np.array([[-1.00, -1.08, -1.30, -np.inf]], np.float32),  # the last slot was not scored
        "object_name": np.array([["a", "b", "a", ""]]),
        "scale": np.array([[1.0, 1.0, 2.0, 1.0]]),
    }
    models = {name: SimpleNamespace(volume=volume) for name, volume in (("a", 0.001), ("b", 0.002))}
    scores = rescore.rescored(arrays, models, 0.1)
    assert np.argmax(scores[0]) == 1  # b ties with a within 10 % and has twice the volume
    assert scores[0, 2] == pytest.approx(-1.30) and scores[0, 3] == -np.inf
    absolute = rescore.rescored(arrays, models, 0.0, exponent=0.0, candidates=2)  # absolute voids, 2 slots
    assert absolute[0, 0] == pytest.approx(-1.0) and absolute[0, 1] == pytest.approx(-(1 + 0.08 * 2))
    assert np.all(absolute[0, 2:] == -np.inf)  # outside the first 2 slots: not scored


def test_a_negative_tolerance_is_refused():
    with pytest.raises(ValueError, match="bestfit_tolerance"):
        BestFitSequence(PackingConfig(heuristics=HeuristicConfig(bestfit_tolerance=-0.1)))


def test_the_fit_map_reads_one_for_a_cuboid_on_the_floor_and_more_over_a_hole(model_factory):
    cube = cube_instance(model_factory, 0, (0.08, 0.08, 0.08))
    views = square_principal_views(cube.scaled_mesh(), CONFIG.box.pixel_size)
    empty = np.zeros(CONFIG.box.shape, np.float32)
    planes = candidate_planes(empty, views, CONFIG.box, 4)
    assert planes.shape == (len(CHANNELS), 50, 50) and 0.0 <= planes.min() <= planes.max() <= 1.0
    fits = planes[CHANNELS.index("fit")]
    legal = fits < 1.0
    assert legal[25, 25] and not legal[0, 0]  # the footprint centre cannot sit on the wall
    assert np.allclose(fits[legal] * FIT_CLIP, 1.0, atol=0.02)
    step = np.zeros(CONFIG.box.shape, np.float32)
    step[:, 100:] = 0.05  # half the box raised: a cube straddling the step closes a void under it
    straddle = fit_map(step, *_surfaces(views), CONFIG.box, 4)
    # centred on the step: a void 5 cm deep under half of the 8 cm cube's footprint
    assert straddle[25, 25] * FIT_CLIP == pytest.approx(1 + 0.5 * 0.05 / 0.08, rel=0.01)
    absolute = fit_map(step, *_surfaces(views), CONFIG.box, 4, exponent=0.0)  # the teacher's weighted_ratio
    voids = 0.5 * 0.05 / 0.08 * 0.08**3 / 1e-3  # the same void per unit of 1 L
    assert absolute[25, 25] * FIT_CLIP == pytest.approx(1 + voids, rel=0.02)
    assert np.allclose(fit_map(empty, *_surfaces(views), CONFIG.box, 4, exponent=0.0)[legal] * FIT_CLIP, 1.0,
                       atol=0.02)

    # the episode computes the object's fit shapes once: the planes they give are the same
    brick = cube_instance(model_factory, 1, (0.06, 0.14, 0.05))
    brick_views = square_principal_views(brick.scaled_mesh(), CONFIG.box.pixel_size)
    for box_heightmap in (empty, step):
        assert np.array_equal(state_planes(box_heightmap, brick_views, CONFIG.box, 4, 0.5,
                                           shapes=fit_shapes(brick_views, 4)),
                              state_planes(box_heightmap, brick_views, CONFIG.box, 4, 0.5))


def _surfaces(views):
    from packing_planner.learning.manager_inputs import _stable_pose_surfaces

    return _stable_pose_surfaces(views)


class ScriptedTrials:
    """PlacementTrials whose verdict is scripted per object; records the objects tried."""

    def __init__(self, stable_ids):
        self.stable_ids, self.tried = set(stable_ids), []

    def try_place(self, instance, position, quaternion):
        from packing_sim.simulator import PlacementOutcome

        self.tried.append(instance.instance_id)
        stable = instance.instance_id in self.stable_ids
        return PlacementOutcome(np.asarray(position), np.asarray(quaternion), 0.0, 0.0, stable, True, 0.0), None


def hm_placer(state, config=CONFIG):
    """The episode's HM placer over the state's objects (what an episode gives rank_with_trials)."""
    from packing_planner.evaluation.episode import PolicyPlacer, case_heightmaps
    from packing_planner.policies.placement import HeightmapMinimization

    maps, _ = case_heightmaps(state.remaining, config)
    return PolicyPlacer(HeightmapMinimization(config.box, config.heuristics), maps, config.box.pixel_size)


def three_cubes(model_factory):
    cube = cube_instance(model_factory, 0, (0.1, 0.1, 0.1))  # fits the hole: bestfit's first
    plate = cube_instance(model_factory, 1, (0.2, 0.2, 0.02))
    bar = cube_instance(model_factory, 2, (0.3, 0.05, 0.05))
    return (cube, plate, bar)


def checked_teacher(checks):
    from packing_planner.policies.methods import SEQUENCES

    config = PackingConfig(heuristics=HeuristicConfig(bestfit_candidates=3, bestfit_checks=checks))
    return SEQUENCES["bestfit-check"].build(config, 0, None)


def test_bestfit_check_packs_first_the_best_fit_that_settles_stable(model_factory):
    from packing_planner.policies.sequence_teachers import UNSTABLE_PENALTY

    objects, state = three_cubes(model_factory), None
    state = PackingState(hole_box(50, 0.1), objects, 0.0)
    plain = BestFitSequence(PackingConfig(heuristics=HeuristicConfig(bestfit_candidates=3)))
    order = [obj.instance_id for obj in plain.rank(state)]
    assert order[0] == 0
    teacher, trials = checked_teacher(3), ScriptedTrials(stable_ids={order[2]})
    ranked = [obj.instance_id for obj in teacher.rank_with_trials(state, trials, hm_placer(state))]
    assert trials.tried == order  # best score first, until one settles stable
    assert ranked == [order[2], order[0], order[1]]  # the stable one first, the unstable ones after in score order
    for key in order[:2]:
        assert teacher.scores[key] == pytest.approx(plain.scores[key] - UNSTABLE_PENALTY)
    assert max(teacher.scores, key=teacher.scores.get) == order[2]  # the labels' best is what was packed


def test_bestfit_check_tries_at_most_its_checks_and_keeps_bestfit_when_none_is_stable(model_factory):
    objects = three_cubes(model_factory)
    state = PackingState(hole_box(50, 0.1), objects, 0.0)
    plain = BestFitSequence(PackingConfig(heuristics=HeuristicConfig(bestfit_candidates=3)))
    order = [obj.instance_id for obj in plain.rank(state)]
    teacher, trials = checked_teacher(2), ScriptedTrials(stable_ids={order[2]})
    ranked = [obj.instance_id for obj in teacher.rank_with_trials(state, trials, hm_placer(state))]
    assert trials.tried == order[:2] and ranked == order and teacher.scores == plain.scores
    with pytest.raises(TypeError, match="rank_with_trials"):
        teacher.rank(state)
    with pytest.raises(ValueError, match="bestfit_checks"):
        checked_teacher(0)


def test_an_episode_gives_a_physics_sequence_teacher_its_simulator_and_a_remote_one_a_clear_error(model_factory):
    from packing_msgs_py.plan import PackingPlan

    from packing_planner.evaluation.episode import PolicyPlacer, case_heightmaps, run_episode
    from packing_planner.policies.placement import HeightmapMinimization

    config = PackingConfig(heuristics=HeuristicConfig(bestfit_candidates=3))
    objects = three_cubes(model_factory)
    placement = HeightmapMinimization(config.box, config.heuristics)

    class Remote:  # an EpisodeSimulator without try_place (a ROS client of sim_node)
        def place(self, instance, position, quaternion):
            raise AssertionError("not reached")

        def scan_heightmap(self):
            return np.zeros(config.box.shape, np.float32)

    placer = PolicyPlacer(placement, case_heightmaps(objects, config)[0], config.box.pixel_size)
    with pytest.raises(ValueError, match="in-process simulator"):
        run_episode(objects, checked_teacher(3), placer, Remote(), config, PackingPlan("bestfit-check+hm", "", 0, 3))


def test_any_order_can_be_checked_and_sp_check_wraps_the_learned_manager(model_factory):
    from packing_planner.policies.methods import SEQUENCES, node_sequences, policy_factory
    from packing_planner.policies.sequence import BoundingBoxSequence
    from packing_planner.policies.sequence_teachers import CheckedSequence

    objects = three_cubes(model_factory)  # bounding boxes: cube 1.0 L, plate 0.8 L, bar 0.75 L
    state = PackingState(hole_box(50, 0.1), objects, 0.0)
    order = [obj.instance_id for obj in BoundingBoxSequence().rank(state)]
    assert order == [0, 1, 2]
    for checks, tried, ranked in ((2, [0, 1], [0, 1, 2]), (3, [0, 1, 2], [2, 0, 1])):
        config = PackingConfig(heuristics=HeuristicConfig(bestfit_checks=checks))
        trials = ScriptedTrials(stable_ids={2})
        checked = CheckedSequence(BoundingBoxSequence(), config, "bbox-check")
        assert [obj.instance_id for obj in checked.rank_with_trials(state, trials, hm_placer(state))] == ranked
        assert trials.tried == tried and checked.scores == {}  # the bbox order keeps no scores
    assert "sp-check" in SEQUENCES and "sp-check" not in node_sequences()
    pytest.importorskip("torch")  # the engine tests run without it
    learned = policy_factory("sequence", SEQUENCES, "sp-check")(CONFIG, 0)  # the shipped manager, checked
    assert learned.name == "sp-check" and type(learned.inner).__name__ == "LearnedSequence"


def test_a_checked_order_tries_the_placement_the_episode_then_makes(model_factory):
    """With a random placement policy a second decision would differ: each object is decided once per step."""
    from packing_msgs_py.plan import PackingPlan
    from packing_sim.simulator import PlacementOutcome

    from packing_planner.evaluation.episode import PolicyPlacer, case_heightmaps, run_episode
    from packing_planner.policies.placement import RandomLegalPlacement
    from packing_planner.policies.sequence import BoundingBoxSequence
    from packing_planner.policies.sequence_teachers import CheckedSequence

    config = PackingConfig(heuristics=HeuristicConfig(bestfit_checks=3))
    objects = three_cubes(model_factory)

    class Scene:  # tries and places without physics; object 2 alone settles stable when tried
        def __init__(self):
            self.tried, self.placed = [], []

        def try_place(self, instance, position, quaternion):
            self.tried.append((instance.instance_id, tuple(position)))
            return PlacementOutcome(np.asarray(position), np.asarray(quaternion), 0.0, 0.0,
                                    instance.instance_id == 2, True, 0.0), None

        def place(self, instance, position, quaternion):
            self.placed.append((instance.instance_id, tuple(position)))
            return PlacementOutcome(np.asarray(position), np.asarray(quaternion), 0.0, 0.0, True, True, 0.0)

        def scan_heightmap(self):
            return np.zeros(config.box.shape, np.float32)

    class Counting(PolicyPlacer):
        calls = 0

        def decide(self, box_heightmap, instance):
            Counting.calls += 1
            return super().decide(box_heightmap, instance)

    scene = Scene()
    placer = Counting(RandomLegalPlacement(config.box, 1), case_heightmaps(objects, config)[0], config.box.pixel_size)
    checked = CheckedSequence(BoundingBoxSequence(), config, "bbox-check")
    run_episode(objects, checked, placer, scene, config, PackingPlan("bbox-check+random-legal", "", 0, 3))
    assert [key for key, _ in scene.tried] == [0, 1, 2, 0, 1, 1]  # step by step, in the bbox order
    assert scene.placed == [scene.tried[2], scene.tried[3], scene.tried[5]]  # the tried poses, not new draws
    assert Counting.calls == len(scene.tried)


def _count_searches(placement):
    """Wraps HM's search on this instance; the list of box heightmaps it searched."""
    searched, search = [], placement._search

    def counted(box_heightmap, heightmaps):
        searched.append(box_heightmap)
        return search(box_heightmap, heightmaps)

    placement._search = counted
    return searched


def test_hm_keeps_its_choices_on_the_current_box_and_searches_a_new_box_again(model_factory):
    from packing_planner.policies.placement import HeightmapMinimization

    cube = cube_instance(model_factory, 0, (0.1, 0.1, 0.1))
    maps, box = instance_heightmaps(cube, CONFIG), hole_box(50, 0.1)
    hm = HeightmapMinimization(CONFIG.box, CONFIG.heuristics)
    searched = _count_searches(hm)
    first = hm.choose(box, maps)
    assert hm.choose(box, maps) is first and len(searched) == 1
    again = hm.choose(box.copy(), maps)  # an equal box is another box: no stale answer for a changed array
    assert len(searched) == 2 and (again.row, again.col, again.z) == (first.row, first.col, first.z)
    full = np.full(CONFIG.box.shape, CONFIG.box.height, np.float32)
    assert hm.choose(full, maps) is None and hm.choose(full, maps) is None and len(searched) == 3


def test_bestfit_uses_the_episodes_heightmaps_and_shares_hm_with_the_placement(model_factory, monkeypatch):
    from packing_planner.evaluation.episode import case_heightmaps
    from packing_planner.policies import sequence_teachers
    from packing_planner.policies.methods import make_method

    objects = three_cubes(model_factory)
    config = PackingConfig(heuristics=HeuristicConfig(bestfit_candidates=3))
    maps, _ = case_heightmaps(objects, config)
    sequence, placement = make_method("bestfit+hm", config)
    searched = _count_searches(placement)

    def no_heightmaps(*args):
        raise AssertionError("the state holds the heightmaps: none are computed")

    monkeypatch.setattr(sequence_teachers, "instance_heightmaps", no_heightmaps)
    state = PackingState(hole_box(50, 0.1), objects, 0.0, heightmaps=maps)
    first = sequence.rank(state)[0]
    assert len(searched) == 3  # one HM search per scored object
    choice = placement.choose(state.box_heightmap, maps[first.instance_id])  # the episode's placement of it
    assert len(searched) == 3 and choice is sequence.choices[first.instance_id]


def test_an_object_whose_trial_fails_in_the_engine_counts_as_unstable(model_factory):
    from packing_sim.simulator import SimulationError

    from packing_planner.policies.sequence import BoundingBoxSequence
    from packing_planner.policies.sequence_teachers import CheckedSequence

    class FailingFirst(ScriptedTrials):
        def try_place(self, instance, position, quaternion):
            if instance.instance_id == 0:
                self.tried.append(0)
                raise SimulationError("sim_node: broken mesh")
            return super().try_place(instance, position, quaternion)

    state = PackingState(hole_box(50, 0.1), three_cubes(model_factory), 0.0)
    trials = FailingFirst(stable_ids={1, 2})
    checked = CheckedSequence(BoundingBoxSequence(), PackingConfig(heuristics=HeuristicConfig(bestfit_checks=3)),
                              "bbox-check")
    assert [obj.instance_id for obj in checked.rank_with_trials(state, trials, hm_placer(state))] == [1, 2, 0]
    assert trials.tried == [0, 1]
